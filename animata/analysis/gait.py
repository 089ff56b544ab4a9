"""Gait metrics of a replayed episode (docs/scenarios.md, "Analysis"): what emerged, in numbers.

Pure functions on arrays (tested against synthetic signals with known answers) plus
``analyze_trajectory``, which applies them to an :class:`animata.trajectory.Trajectory`.

Conventions
-----------
* Phases come from the complex amplitude ``Z_k = sum_t w(t) x_k(t) exp(-2 pi i f t)`` at the
  dominant frequency ``f`` (Hann window ``w``, mean removed). For ``x_k = cos(2 pi f t - phi_k)``
  the angle of ``Z_k`` is ``-phi_k``.
* ``phase_lags[k] = angle(Z_k) - angle(Z_{k+1})``, wrapped to (-pi, pi]: positive when joint
  ``k + 1`` (nearer the tail) lags joint ``k``, i.e. a wave running head to tail.
* Waves per body length: the slope of the unwrapped phase against the joint's position along
  the body (in body lengths), divided by 2 pi.
* Wave type: the collinearity ``c = |sum Z_k^2| / sum |Z_k|^2`` is 1 when every joint moves
  in phase or in anti-phase with the others (a standing wave) and near 0 for a wave whose
  phase advances evenly over half a wavelength or more. ``c >= 0.8``: "standing"; otherwise
  "travelling head-to-tail" or "travelling tail-to-head" by the sign of the mean lag.
"""
from __future__ import annotations

import math

import numpy as np

from animata.analysis import metrics

STANDING_COLLINEARITY = 0.8  # c at or above which a body wave is called standing


# -- spectra and phases --------------------------------------------------------------------
def dominant_frequency(signals: np.ndarray, fps: float, fmin: float = 0.2, fmax: float = 10.0,
                       pad: int = 8) -> tuple[float, np.ndarray]:
    """The FFT peak shared by several signals: the peak of their summed power spectrum.

    signals: (T,) or (T, n). Returns (frequency in Hz, per-signal peak frequencies in Hz).
    The peak is refined by parabolic interpolation of the log power on the zero-padded grid.
    """
    x = np.asarray(signals, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    T = x.shape[0]
    if T < 8:
        return math.nan, np.full(x.shape[1], math.nan)
    x = (x - x.mean(axis=0)) * np.hanning(T)[:, None]
    n = int(2 ** math.ceil(math.log2(T * pad)))
    spec = np.abs(np.fft.rfft(x, n=n, axis=0)) ** 2
    freqs = np.fft.rfftfreq(n, 1.0 / fps)
    band = (freqs >= fmin) & (freqs <= fmax)
    if not band.any():
        return math.nan, np.full(x.shape[1], math.nan)
    idx = np.flatnonzero(band)

    def peak(p: np.ndarray) -> float:
        i = idx[int(np.argmax(p[idx]))]
        if p[i] <= 0:
            return math.nan
        if 0 < i < len(p) - 1 and p[i - 1] > 0 and p[i + 1] > 0:
            a, b, c = np.log(p[i - 1]), np.log(p[i]), np.log(p[i + 1])
            den = a - 2 * b + c
            d = 0.5 * (a - c) / den if den != 0 else 0.0
            return float(freqs[i] + np.clip(d, -0.5, 0.5) * (freqs[1] - freqs[0]))
        return float(freqs[i])

    total = peak(spec.sum(axis=1))
    return total, np.array([peak(spec[:, k]) for k in range(x.shape[1])])


def complex_amplitudes(signals: np.ndarray, fps: float, freq: float) -> np.ndarray:
    """Z_k at one frequency (Hann window, mean removed). signals (T, n) -> (n,) complex."""
    x = np.asarray(signals, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    T = x.shape[0]
    t = np.arange(T) / fps
    w = np.hanning(T)
    e = np.exp(-2j * np.pi * freq * t) * w
    return ((x - x.mean(axis=0)) * e[:, None]).sum(axis=0) * 2.0 / w.sum()


def wrap(a):
    """Angles wrapped to (-pi, pi]."""
    return -((-np.asarray(a) + np.pi) % (2 * np.pi) - np.pi)


def phase_lags(Z: np.ndarray) -> np.ndarray:
    """Lag of each joint behind the one before it (rad, (-pi, pi]); positive = head-to-tail."""
    ph = np.angle(Z)
    return wrap(ph[:-1] - ph[1:])


def waves_per_body_length(Z: np.ndarray, positions_bl: np.ndarray) -> float:
    """Least-squares slope of the accumulated lag against position (body lengths), / 2 pi.

    The phase is unwrapped by accumulating the neighbour lags, so it is exact for lags below pi.
    Positive: the wave runs head to tail.
    """
    lag = phase_lags(Z)
    phi = np.concatenate([[0.0], np.cumsum(lag)])
    s = np.asarray(positions_bl, dtype=float)
    if len(s) < 2 or np.ptp(s) == 0:
        return math.nan
    slope = np.polyfit(s, phi, 1)[0]
    return float(slope / (2 * np.pi))


def collinearity(Z: np.ndarray) -> float:
    """|sum Z^2| / sum |Z|^2: 1 for a standing wave, ~0 for a wave over >= half a wavelength."""
    den = float(np.sum(np.abs(Z) ** 2))
    return float(abs(np.sum(Z ** 2)) / den) if den > 0 else math.nan


def classify_wave(Z: np.ndarray) -> str:
    c = collinearity(Z)
    if not math.isfinite(c):
        return "none"
    if c >= STANDING_COLLINEARITY:
        return "standing"
    mean_lag = float(np.angle(np.sum(Z[:-1] * np.conj(Z[1:]))))  # amplitude-weighted mean lag
    return "travelling head-to-tail" if mean_lag > 0 else "travelling tail-to-head"


def body_wave(signals: np.ndarray, fps: float, positions_bl: np.ndarray, fmin: float = 0.2,
              fmax: float = 10.0) -> dict:
    """Dominant frequency, neighbour lags, waves per body length and wave type of (T, n) joints
    ordered head to tail at ``positions_bl`` (body lengths from the head)."""
    x = np.asarray(signals, dtype=float)
    amp = x.std(axis=0)
    f, per = dominant_frequency(x, fps, fmin, fmax)
    out = {"frequency_hz": f, "amplitude_deg": [float(np.degrees(a * math.sqrt(2))) for a in amp]}
    if not math.isfinite(f) or amp.max() < 1e-4:
        out.update({"shared_by": 0.0, "phase_lag_deg": [], "mean_phase_lag_deg": math.nan,
                    "waves_per_body_length": math.nan, "collinearity": math.nan, "wave": "none"})
        return out
    df = fps / len(x)  # one FFT bin of the unpadded signal
    Z = complex_amplitudes(x, fps, f)
    lags = phase_lags(Z)
    w = np.abs(Z[:-1] * Z[1:])
    out.update({
        "shared_by": float(np.mean(np.abs(per - f) <= df)),
        "phase_lag_deg": [float(np.degrees(l)) for l in lags],
        "mean_phase_lag_deg": float(np.degrees(np.angle(np.sum(Z[:-1] * np.conj(Z[1:]))))) if w.sum() > 0 else math.nan,
        "waves_per_body_length": waves_per_body_length(Z, positions_bl),
        "collinearity": collinearity(Z),
        "wave": classify_wave(Z),
    })
    return out


# -- limbs -----------------------------------------------------------------------------------
def duty_factors(contacts: np.ndarray) -> np.ndarray:
    """Fraction of frames each foot is on the ground. contacts (T, n_feet) of 0/1
    (:func:`animata.analysis.metrics.duty_factors`, the one definition)."""
    return metrics.duty_factors(contacts)


def touchdowns(contacts: np.ndarray, min_gap: int = 3) -> np.ndarray:
    """Number of lift-off -> contact transitions per foot, contact flicker ignored: a lift-off
    shorter than ``min_gap`` frames (3 frames = 50 ms at 60 Hz) does not make a new step."""
    c = np.asarray(contacts, dtype=float) > 0.5
    if c.ndim == 1:
        c = c[:, None]
    out = np.zeros(c.shape[1], dtype=int)
    for j in range(c.shape[1]):
        runs = _segments(~c[:, j])
        # an airborne run that ends before the last frame is followed by a touchdown
        out[j] = sum(1 for a, b in runs if b < len(c) and a > 0 and b - a >= min_gap)
    return out


def events(counts: np.ndarray) -> int:
    """Onsets of contact: frames where a count goes from 0 to > 0 (a first-frame contact counts)."""
    c = np.asarray(counts) > 0
    if not len(c):
        return 0
    return int(c[0]) + int((c[1:] & ~c[:-1]).sum())


# -- paths -----------------------------------------------------------------------------------
def yaw_of_quat(q: np.ndarray) -> np.ndarray:
    """Heading (rad) of the body x axis projected on the ground, from quaternions (..., 4) w x y z."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def heading_errors(positions: np.ndarray, yaw: np.ndarray, target: np.ndarray, flee: bool = False) -> np.ndarray:
    """Angle (rad, [0, pi]) between the heading and the direction to the target at each frame
    (away from it when ``flee``). positions (T, 2 or 3), yaw (T,), target (2 or 3,)."""
    d = np.asarray(target)[:2] - np.asarray(positions)[:, :2]
    if flee:
        d = -d
    want = np.arctan2(d[:, 1], d[:, 0])
    return np.abs(wrap(np.asarray(yaw) - want))


def path_metrics(com: np.ndarray, fps: float, length_m: float, target: np.ndarray | None,
                 flee: bool = False) -> dict:
    """Speed, displacement toward the target, path length and straightness of a (T, 3) path."""
    xy = np.asarray(com)[:, :2]
    dur = metrics.duration_s(len(xy), fps)
    steps = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    path = float(steps.sum())
    net = metrics.net_displacement_m(xy)
    out = {"duration_s": dur, "path_length_m": path, "net_displacement_m": net,
           "speed_m_s": net / dur if dur > 0 else math.nan,
           "speed_bl_s": metrics.speed_bl_s(xy, fps, length_m),
           "straightness": net / path if path > 0 else math.nan}
    if target is not None:
        t = np.asarray(target)[:2]
        d0, d1 = float(np.linalg.norm(t - xy[0])), float(np.linalg.norm(t - xy[-1]))
        toward = (d1 - d0) if flee else (d0 - d1)
        dist = np.linalg.norm(t - xy, axis=1)
        near = dist <= length_m  # within one body length of the target
        out.update({"start_distance_m": d0, "final_distance_m": d1,
                    "min_distance_m": float(dist.min()),
                    "toward_m": toward, "toward_bl": toward / length_m,
                    # staying, not passing: time within 1 BL, and its share of the second half
                    "within_1bl_s": float(near.sum()) / fps,
                    "within_1bl_last_half": float(near[len(near) // 2:].mean())})
    return out


def cost_of_transport(torque: np.ndarray, omega: np.ndarray, dt: float, mass: float, g: float,
                      distance: float) -> float:
    """sum |tau . omega| dt / (m g distance): mechanical energy per weight and distance (J / (N m)).

    torque, omega: (T, n) motor torques (N m) and joint angular speeds (rad/s) over the same frames.
    """
    work = float(np.abs(np.asarray(torque) * np.asarray(omega)).sum() * dt)
    return work / (mass * g * distance) if distance > 0 else math.inf


# -- classification -----------------------------------------------------------------------------
STATIONARY_BL_S = 0.02  # below this speed a creature is "stationary"
SWIM_SUBMERGED = 0.5  # head under water (S_P = 1) in at least this fraction of frames ...
SWIM_MAX_DUTY = 0.25  # ... and the feet on the ground less than this fraction of the time
WALK_MIN_DUTY = 0.25  # walking: feet on the ground at least this fraction of the time ...
WALK_MIN_TOUCHDOWNS_HZ = 0.2  # ... and each foot steps (touchdowns per second, mean over feet)


def classify_gait(speed_bl_s: float, submerged_fraction: float, mean_duty: float,
                  touchdowns_hz: float) -> str:
    """The documented rule (docs/scenarios.md, "Gait classification")."""
    if not math.isfinite(speed_bl_s) or speed_bl_s < STATIONARY_BL_S:
        return "stationary"
    if submerged_fraction >= SWIM_SUBMERGED and mean_duty < SWIM_MAX_DUTY:
        return "swimming"
    if mean_duty >= WALK_MIN_DUTY and touchdowns_hz >= WALK_MIN_TOUCHDOWNS_HZ:
        return "walking"
    return "crawling" if mean_duty >= WALK_MIN_DUTY else "other"


# -- a whole trajectory ---------------------------------------------------------------------------
def _spine_lateral(dof_joints: list[str]) -> list[int]:
    """Indices of the salamander's lateral spine hinges spine<i>_z (docs/results figures only;
    the analysis finds any creature's spine with :mod:`animata.analysis.anatomy`)."""
    import re
    found = []
    for i, n in enumerate(dof_joints):
        m = re.fullmatch(r"spine(\d+)_z", n)
        if m:
            found.append((int(m.group(1)), i))
    return [i for _, i in sorted(found)]


class CreatureModel:
    """What the analysis needs from the MuJoCo model, per creature: body ids, masses, gears,
    the lateral spine hinges (indices into ``dof_joints``) and their positions along the body,
    found from the creature convention (:mod:`animata.analysis.anatomy`)."""

    def __init__(self, model, meta: dict):
        import mujoco

        from animata.analysis.anatomy import find_anatomy
        self.model = model
        n = int(meta.get("n_creatures", 1))
        dofs = list(meta["dof_joints"])
        self.dof_joints = dofs
        d = mujoco.MjData(model)
        mujoco.mj_forward(model, d)
        self.anatomy = find_anatomy(model, "c0/", d)
        self.wave_reason = self.anatomy.wave_reason
        self.spine = [dofs.index(nm) for nm in self.anatomy.lateral_names if nm in dofs] if not self.wave_reason else []
        J, B = mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_BODY
        self.bodies, self.root, self.gear, self.body_mass = [], [], [], []
        names = [mujoco.mj_id2name(model, B, i) or "" for i in range(model.nbody)]
        for k in range(n):
            pre = f"c{k}/"
            b = [i for i, nm in enumerate(names) if nm.startswith(pre)]
            self.bodies.append(np.array(b))
            self.root.append(b[0])
            self.body_mass.append(model.body_mass[b])
            jids = [mujoco.mj_name2id(model, J, pre + j) for j in dofs]
            act_of_joint = {int(model.actuator_trnid[a, 0]): a for a in range(model.nu)}
            acts = [act_of_joint.get(j, -1) for j in jids]
            self.gear.append((np.array(acts), np.array([model.actuator_gear[a, 0] if a >= 0 else 0.0
                                                        for a in acts])))
        # spine joint positions along the body, from the head, in the default pose of creature 0
        jids = [mujoco.mj_name2id(model, J, "c0/" + dofs[i]) for i in self.spine]
        anchors = d.xanchor[jids]
        head = d.xpos[self.root[0]]
        pts = np.vstack([head, anchors])
        self.spine_pos_m = np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))
        self.g = float(abs(model.opt.gravity[2])) or 9.81


def _target(lights: list) -> tuple[np.ndarray | None, bool]:
    """The destination: the brightest positive light; with none, flee from the darkest light."""
    if not lights:
        return None, False
    br = np.array([l["brightness"] for l in lights])
    if (br > 0).any():
        return np.array(lights[int(np.argmax(br))]["pos"]), False
    return np.array(lights[int(np.argmin(br))]["pos"]), True


def _segments(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) runs of True."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(int))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def out_of_water(body_z: np.ndarray, surface_z: float, fps: float) -> dict:
    """How far a creature has left the water: body_z (frames, bodies) of its body origins.

    bodies_above_surface_final: the bodies above the surface at the last frame, and of how many;
    head_above_surface_fraction: the share of frames with the head (body 0) above it;
    all_out_at_s: the first time every body is above it (None: never). Counted on the bodies'
    origins, not their geoms: a body whose origin is out may still trail in the water."""
    above = body_z > surface_z
    every = np.flatnonzero(above.all(axis=1))
    return {"bodies_above_surface_final": int(above[-1].sum()), "n_bodies": int(above.shape[1]),
            "head_above_surface_fraction": float(above[:, 0].mean()),
            "all_out_at_s": float(every[0] / fps) if len(every) else None}


def gait_window(traj, cm: CreatureModel, k: int, sl: slice, target, flee: bool) -> dict:
    """Gait metrics of creature k over the frames ``sl``."""
    fps = traj.fps
    L = float(traj.meta["creature_length_m"])
    mass = float(traj.meta.get("creature_mass_kg", cm.body_mass[k].sum()))
    xb = traj.xpos[sl][:, cm.bodies[k]]
    com = (xb * cm.body_mass[k][None, :, None]).sum(axis=1) / cm.body_mass[k].sum()
    out = path_metrics(com, fps, L, target, flee)
    yaw = yaw_of_quat(traj.xquat[sl][:, cm.root[k]])
    if target is not None:
        he = heading_errors(traj.xpos[sl][:, cm.root[k]], yaw, target, flee)
        last = max(1, int(round(fps)))
        out["heading_error_mean_deg"] = float(np.degrees(he.mean()))
        out["heading_error_final_deg"] = float(np.degrees(he[-last:].mean()))
    ang = traj.joint_angle[sl][:, k]
    if cm.spine:
        wave = body_wave(ang[:, cm.spine], fps, cm.spine_pos_m / L)
    else:
        wave = {"frequency_hz": math.nan, "phase_lag_deg": [], "mean_phase_lag_deg": math.nan,
                "waves_per_body_length": math.nan, "collinearity": math.nan, "wave": "none",
                "reason": cm.wave_reason or "no lateral spine hinges"}
    out["body_wave"] = wave
    f = wave.get("frequency_hz", math.nan)
    out["stride_bl_per_cycle"] = out["speed_bl_s"] / f if f and math.isfinite(f) else math.nan
    con = traj.contacts[sl][:, k]
    duty = metrics.duty_factors(con)
    td = touchdowns(con)
    dur = max(out["duration_s"], 1e-9)
    out["duty_factor"] = {n: float(v) for n, v in zip(traj.meta.get("feet", range(len(duty))), duty)}
    out["mean_duty_factor"] = float(duty.mean()) if len(duty) else 0.0
    out["touchdowns_hz"] = float(td.mean() / dur) if len(td) else 0.0
    out["submerged_fraction"] = float(in_water(traj, cm.bodies[k], k)[sl].mean())
    # cost of transport: torque = ctrl * gear applied over frame t -> t+1
    acts, gear = cm.gear[k]
    ctrl = traj.ctrl[sl][:, np.maximum(acts, 0)] * (acts >= 0)
    omega = np.diff(ang, axis=0) * fps
    out["cost_of_transport"] = cost_of_transport(ctrl[:-1] * gear, omega, 1.0 / fps, mass, cm.g,
                                                 out["path_length_m"])
    out["gait"] = classify_gait(out["speed_bl_s"], out["submerged_fraction"], out["mean_duty_factor"],
                                out["touchdowns_hz"])
    return out


def in_water(traj, bodies: np.ndarray, k: int = 0) -> np.ndarray:
    """(T,) bool: creature k is in water in each frame, as its controller's medium reads it: the
    head's sensors' mean S_P >= 0.5, or, where the phase synapses read the medium along the body
    (sensors.medium_sensing = body), at least half of its bodies deeper than eq. (3)'s threshold.
    It is the true medium: a replay with S_P zeroed for the controller records the same."""
    depth_m = traj.meta.get("medium_body_depth_m")
    if depth_m is None or traj.meta.get("water_surface_z") is None:
        return traj.sensors[:, k, :, 2].mean(axis=1) >= 0.5
    depth = np.clip(float(traj.meta["water_surface_z"]) - traj.xpos[:, bodies, 2], 0.0, None)
    return (depth > float(depth_m)).mean(axis=1) >= 0.5


def analyze_trajectory(traj, model, skip_s: float = metrics.GAIT_SKIP_S, min_medium_s: float = 2.0) -> dict:
    """Every metric of docs/scenarios.md ("Analysis") for each creature of a replayed episode.

    skip_s: seconds of start-up transient left out of the gait metrics (the path metrics use the
    whole episode). For scenarios with water, the gait is also measured in each medium, on the
    longest stretch of at least ``min_medium_s`` in water or on land (in_water).
    """
    meta = traj.meta
    cm = CreatureModel(model, meta)
    target, flee = _target(traj.lights)
    fps = traj.fps
    T = len(traj.time)
    skip = metrics.gait_start(T, fps, skip_s)
    L = float(meta["creature_length_m"])
    creatures = []
    for k in range(int(meta.get("n_creatures", 1))):
        whole = gait_window(traj, cm, k, slice(0, T), target, flee)
        gait = gait_window(traj, cm, k, slice(skip, T), target, flee)
        rec = {"creature": k}
        # path metrics over the whole episode; gait metrics without the transient
        for key in ("duration_s", "path_length_m", "net_displacement_m", "speed_m_s", "speed_bl_s",
                    "straightness", "start_distance_m", "final_distance_m", "min_distance_m", "toward_m",
                    "toward_bl", "within_1bl_s", "within_1bl_last_half", "heading_error_mean_deg",
                    "heading_error_final_deg", "cost_of_transport"):
            if key in whole:
                rec[key] = whole[key]
        for key in ("body_wave", "stride_bl_per_cycle", "duty_factor", "mean_duty_factor", "touchdowns_hz",
                    "submerged_fraction"):
            rec[key] = gait[key]
        rec["gait"] = classify_gait(rec["speed_bl_s"], rec["submerged_fraction"], rec["mean_duty_factor"],
                                    rec["touchdowns_hz"])
        obst = traj.obstacle_contacts[:, k] if traj.obstacle_contacts.size else np.zeros(T)
        crea = traj.creature_contacts[:, k] if traj.creature_contacts.size else np.zeros(T)
        rec["obstacle_contact_frames"] = int((obst > 0).sum())
        rec["obstacle_contact_events"] = events(obst)
        rec["creature_contact_frames"] = int((crea > 0).sum())
        rec["creature_contact_events"] = events(crea)
        if meta.get("water_surface_z") is not None:
            media = {}
            wet = in_water(traj, cm.bodies[k], k)
            for name, mask in (("land", ~wet), ("water", wet)):
                runs = [(a, b) for a, b in _segments(mask) if (b - a) >= min_medium_s * fps]
                frac = float(mask.mean())
                if not runs:
                    media[name] = {"fraction_of_time": frac, "analysed": False}
                    continue
                a, b = max(runs, key=lambda r: r[1] - r[0])
                g = gait_window(traj, cm, k, slice(a, b), target, flee)
                g.update({"fraction_of_time": frac, "analysed": True, "frames": [int(a), int(b)]})
                media[name] = g
            rec["media"] = media
            rec.update(out_of_water(traj.xpos[:, cm.bodies[k], 2], float(meta["water_surface_z"]), fps))
        creatures.append(rec)
    out = {"scenario": meta.get("scenario"), "pattern": meta.get("pattern"),
           "pattern_name": meta.get("pattern_name"), "generation": meta.get("generation"),
           "fitness": meta.get("fitness"), "pattern_fitness": meta.get("pattern_fitness"),
           "unstable": meta.get("unstable"), "body_length_m": L, "fps": fps, "gait_from_s": skip / fps,
           "definitions": dict(metrics.DEFINITIONS),
           "target": None if target is None else [float(v) for v in target], "flee": flee,
           "creatures": creatures}
    if len(creatures) > 1:
        out["swarm"] = {
            "creature_contact_frames_total": int(sum(c["creature_contact_frames"] for c in creatures)),
            "creature_contact_events_total": int(sum(c["creature_contact_events"] for c in creatures)),
            "obstacle_contact_events_total": int(sum(c["obstacle_contact_events"] for c in creatures)),
            "mean_toward_bl": float(np.mean([c.get("toward_bl", math.nan) for c in creatures])),
            # the least any creature gained: > 0 means every one ended closer than it started
            "min_toward_bl": float(np.min([c.get("toward_bl", math.nan) for c in creatures])),
            "creatures_closer": int(sum(c.get("toward_bl", math.nan) > 0 for c in creatures)),
            "mean_speed_bl_s": float(np.mean([c["speed_bl_s"] for c in creatures])),
            "gaits": [c["gait"] for c in creatures],
        }
    return out
