"""Static figures of a result (matplotlib, Agg, no pyplot state): PNG, 800x500 px each.

* ``fitness.png``: best and mean +- std fitness per generation, from ``history.csv``
  (columns ``generation,best,mean,std``, more columns ignored); eq. 13's f has no unit.
* ``joint_angles.png``: heat map of the spine joint angles (creature 0; hinge joints of bodies
  that are not limbs), rows head to tail (model tree order), over time.
* ``cpg.png``: CPG neuron outputs of creature 0, each labelled with the joint it drives (heat
  map, and four neurons spread along the body as lines, one lane each).
* ``trajectory.png``: top-down centre-of-mass path of every creature (creature 0 bold; the path
  the title's speed is measured on), the pattern named, with start and end,
  lights coloured by sign (green/yellow destination, red obstacle; a light outside the view is
  an arrow on the border pointing at it, labelled with its distance), obstacle footprints.
* ``footfall.png``: stance diagram (bars where a foot touches the ground) of creature 0's feet.
"""
from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon
from matplotlib.ticker import MaxNLocator

from animata.render import creature_bodies, creature_ids, facts, light_list, obstacle_bodies, quat_mul, quat_rotate

SIZE_PX = (800, 500)
DPI = 100
LIMB = re.compile(r"leg|limb|foot|arm|thigh|shin|shoulder|hip|knee|elbow|ankle|wrist|girdle", re.I)


def _figure(nrows: int = 1, **kw):
    fig = Figure(figsize=(SIZE_PX[0] / DPI, SIZE_PX[1] / DPI), dpi=DPI, layout="constrained")
    return fig, fig.subplots(nrows, 1, squeeze=False, **kw)[:, 0]


def _save(fig, path: Path, numbers: dict | None = None) -> Path:
    """Write the PNG; ``numbers`` (the figure's metrics) go into its text chunk "animata" as JSON.
    Rendered in memory, then written atomically: never half a PNG."""
    import io
    import json

    from animata.storage import atomic_write
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {"animata": json.dumps(numbers, default=float)} if numbers else None
    buf = io.BytesIO()
    fig.savefig(buf, format=path.suffix.lstrip(".") or "png", dpi=DPI, metadata=meta)
    atomic_write(path, buf.getvalue())
    return path


def read_numbers(path: str | Path) -> dict:
    """The metrics a figure stored in its PNG text chunk "animata" (see ``_save``)."""
    import json

    from PIL import Image
    with Image.open(path) as im:
        return json.loads(im.text["animata"])


def read_history(path: str | Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{path}: no rows")
    out = {}
    for col in ("generation", "best", "mean", "std"):
        if col not in rows[0]:
            raise ValueError(f"{path}: missing column {col!r} (has {', '.join(rows[0])})")
        out[col] = np.array([float(r[col]) for r in rows])
    return out


def plot_fitness(history_csv: str | Path, path: Path) -> Path:
    h = read_history(history_csv)
    fig, (ax,) = _figure()
    g = h["generation"]
    ax.fill_between(g, h["mean"] - h["std"], h["mean"] + h["std"], color="tab:blue", alpha=0.25, label="mean ± std")
    ax.plot(g, h["mean"], color="tab:blue", lw=1.5, label="mean")
    ax.plot(g, h["best"], color="tab:orange", lw=2, label="best")
    ax.set_xlabel("generation")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    # V_p sums sensor speeds over every control step and sensor, L_p light readings: f is a score of
    # no physical unit (its size grows with the episode), not a speed
    ax.set_ylabel("fitness f = Σ_p V_p L_p (eq. 13, no unit)")
    ax.set_title("Fitness per generation", pad=20)
    ax.text(0.5, 1.015, "V_p: sensor speeds, L_p: light readings, each summed over the steps and sensors of "
                        "pattern p (eqs. 11, 12)", transform=ax.transAxes, ha="center", va="bottom", fontsize=9,
            color="0.3")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    return _save(fig, path)


def spine_joints(model, k: int = 0) -> list[int]:
    """Hinge joints of creature k's spine bodies after the root, head to tail (tree order); the
    spine is found from the creature convention (:mod:`animata.analysis.anatomy`)."""
    from animata.analysis.anatomy import find_anatomy
    spine = find_anatomy(model, f"c{k}/").spine[1:]
    out = [j for b in spine for j in range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b])
           if int(model.jnt_type[j]) == 3]
    return sorted(out, key=lambda j: (int(model.jnt_bodyid[j]), j))


def plot_joint_heatmap(model, traj, path: Path) -> Path:
    fig, (ax,) = _figure()
    joints = spine_joints(model, 0)
    title, ylabel = "Spine joint angles along the body (creature 0)", "head → tail"
    if not joints:  # no spine: show every hinge joint of creature 0
        bodies = set(creature_bodies(model, 0))
        joints = [j for j in range(model.njnt) if model.jnt_bodyid[j] in bodies and int(model.jnt_type[j]) == 3]
        title, ylabel = "Joint angles (creature 0 has no spine: every hinge, in model order)", "joint"
    if joints:
        ang = np.degrees(traj.qpos[:, model.jnt_qposadr[joints]]).T
        lim = max(1e-6, float(np.abs(ang).max()))
        im = ax.imshow(ang, aspect="auto", cmap="RdBu_r", vmin=-lim, vmax=lim, interpolation="nearest",
                       extent=[traj.time[0], traj.time[-1], len(joints) - 0.5, -0.5])
        names = [(model.joint(j).name or f"joint{j}").removeprefix("c0/") for j in joints]
        every = max(1, int(np.ceil(len(joints) / 16)))  # at most 16 labels: 10 pt each fits the panel
        ax.set_yticks(range(0, len(joints), every), names[::every], fontsize=10)
        fig.colorbar(im, ax=ax, label="angle (deg)")
    else:
        ax.text(0.5, 0.5, "no hinge joints in creature 0", ha="center", transform=ax.transAxes)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    return _save(fig, path)


def cpg_joints(model, n: int, k: int = 0) -> list[str]:
    """The joint each of creature k's n CPG neurons drives: neuron i is the i-th motor's (the
    creature's actuators in model order, one neuron per driven DOF), without the c{k}/ prefix."""
    pre = f"c{k}/"
    bodies = set(creature_bodies(model, k))
    acts = [a for a in range(model.nu) if model.jnt_bodyid[model.actuator_trnid[a, 0]] in bodies] or list(range(model.nu))
    names = [model.joint(int(model.actuator_trnid[a, 0])).name.removeprefix(pre) for a in acts]
    return [names[i] if i < len(names) else f"neuron {i}" for i in range(n)]


def plot_cpg(traj, path: Path, model=None) -> Path:
    fig, (a1, a2) = _figure(2, sharex=True)
    y = np.asarray(traj.cpg)[:, 0, :] if np.ndim(traj.cpg) == 3 and traj.cpg.shape[1] else np.zeros((len(traj.time), 0))
    n = y.shape[1]
    joints = cpg_joints(model, n) if model is not None else [f"neuron {i}" for i in range(n)]
    if n:
        im = a1.imshow(y.T, aspect="auto", cmap="magma", interpolation="nearest",
                       extent=[traj.time[0], traj.time[-1], n - 0.5, -0.5])
        fig.colorbar(im, ax=a1, label="output y = max(0, x)")
        every = max(1, int(np.ceil(n / 8)))  # the panel holds about 8 readable labels
        a1.set_yticks(range(0, n, every), [f"{i} {joints[i]}" for i in range(0, n, every)], fontsize=8)
        # four neurons spread along the body, each in its own lane (on one axis their curves hide
        # each other), scaled alike: lane height = the largest output of the four
        pick = sorted(set(np.round(np.linspace(0, n - 1, min(4, n))).astype(int).tolist()))
        scale = max(1e-12, float(np.abs(y[:, pick]).max()))
        for lane, i in enumerate(pick):
            a2.plot(traj.time, lane + 0.9 * y[:, i] / scale, lw=1.2, color=f"C{lane}")
        a2.set_yticks(range(len(pick)), [f"{i} {joints[i]}" for i in pick], fontsize=8)
        a2.set_ylim(-0.15, len(pick) - 0.05)
        a2.set_ylabel(f"output y (a lane: 0 to {scale:.2g})")
    else:
        a1.text(0.5, 0.5, "no CPG outputs recorded", ha="center", transform=a1.transAxes)
        a2.set_ylabel("output")
    a1.set_ylabel("neuron (joint)")
    a1.set_title("CPG outputs of creature 0, one neuron per driven joint")
    a1.set_xlabel("time (s)")
    a1.tick_params(labelbottom=True)
    a2.set_xlabel("time (s)")
    a2.grid(alpha=0.3)
    return _save(fig, path)


def _footprint(model, traj, g: int, frame: int = 0):
    b = int(model.geom_bodyid[g])
    c = traj.xpos[frame, b] + quat_rotate(traj.xquat[frame, b], model.geom_pos[g])
    t, s = int(model.geom_type[g]), model.geom_size[g]
    if t == 6:  # box: rotate its 4 corners
        q = quat_mul(traj.xquat[frame, b], model.geom_quat[g])
        corners = [quat_rotate(q, [sx * s[0], sy * s[1], 0.0])[:2] + c[:2]
                   for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
        return Polygon(corners, closed=True)
    return Circle(c[:2], float(s[0]))


def plot_trajectory(model, traj, path: Path) -> Path:
    fig, (ax,) = _figure()
    from animata.analysis.metrics import centre_of_mass
    pts = []
    for k in creature_ids(model):  # the centre of mass: the path the speed in the title is measured on
        bodies = creature_bodies(model, k)
        p = centre_of_mass(traj.xpos[:, bodies], model.body_mass[bodies])[:, :2]
        pts.append(p)
        lw, col = (2.2, "tab:orange") if k == 0 else (1.0, "tab:blue")
        ax.plot(p[:, 0], p[:, 1], lw=lw, color=col, label=f"creature {k}" if k < 3 else None)
        ax.plot(*p[0], "o", color=col, ms=7 if k == 0 else 4, mec="k")
        ax.plot(*p[-1], ">", color=col, ms=7 if k == 0 else 4, mec="k")
    for b in obstacle_bodies(model):
        for g in range(model.ngeom):
            if model.geom_bodyid[g] == b:
                patch = _footprint(model, traj, g)
                patch.set(facecolor="0.5", edgecolor="k", alpha=0.6)
                ax.add_patch(patch)
                pts.append(np.atleast_2d(traj.xpos[0, b, :2]))
    lights = light_list(model, traj)
    start = pts[0][0] if pts else np.zeros(2)
    span = float(np.ptp(np.concatenate(pts), axis=0).max()) if pts else 1.0
    # lights near the action are drawn where they are (stars); far ones (a destination ~100 m off)
    # become arrows on the border of the view, pointing at them, labelled with their distance
    near_m = max(10.0, 3.0 * span)
    near = [L for L in lights if np.linalg.norm(L["pos"][:2] - start) <= near_m]
    allp = np.concatenate(pts + [np.atleast_2d(L["pos"][:2]) for L in near]) if pts or near else np.zeros((1, 2))
    lo, hi = allp.min(0), allp.max(0)
    pad = max(0.5, 0.1 * float((hi - lo).max()))
    lo, hi = lo - pad, hi + pad
    centre = (lo + hi) / 2
    half = (hi - lo) / 2
    for L in lights:
        xy = L["pos"][:2]
        if any(L is n for n in near):
            ax.plot(*xy, "*", ms=16, color=L["rgb"], mec="k", zorder=5)
            ax.annotate(f"{L['name']} ({L['brightness']:+.2f})", xy, textcoords="offset points", xytext=(6, 6),
                        fontsize=8)
        else:
            d = xy - centre
            s = 0.92 * float(min(half[0] / max(abs(d[0]), 1e-12), half[1] / max(abs(d[1]), 1e-12)))
            tip = centre + d * s
            tail = centre + d * s * 0.8
            ax.annotate("", tip, tail, arrowprops={"arrowstyle": "-|>", "color": L["rgb"], "lw": 2.5,
                                                   "mutation_scale": 18}, zorder=5)
            dist = float(np.linalg.norm(xy - start))
            # the label sits on the far side of the arrow from the path (above it when the arrow points
            # sideways), so it never hides under the path's end marker
            up = d[1] < 0 if abs(d[0]) > 0.3 * abs(d[1]) else None
            ax.annotate(f"{L['name']} ({L['brightness']:+.2f}) {dist:.0f} m →", tip, fontsize=8,
                        textcoords="offset points", xytext=(0, 10 if up in (True, None) else -14),
                        ha="right" if d[0] > 0.3 * abs(d[1]) else "left" if d[0] < -0.3 * abs(d[1]) else "center",
                        bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "none", "alpha": 0.8}, zorder=6)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    info = facts(model, traj)
    speed = f"; creature 0 at {info['speed_bl_s']:.3f} BL/s" if "speed_bl_s" in info else ""
    name = traj.meta.get("pattern_name")
    pat = f"pattern {traj.meta['pattern']}{f' ({name})' if name else ''}: " if "pattern" in traj.meta else ""
    ax.set_title(f"Top view, {pat}centre-of-mass path (o start, > end){speed}", fontsize=11)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return _save(fig, path, {k: info[k] for k in ("speed_bl_s", "distance_m", "body_length_m") if k in info})


def foot_names(model, k: int = 0) -> list[str]:
    return [model.geom(g).name for g in range(model.ngeom) if model.geom(g).name.startswith(f"c{k}/foot")]


def plot_footfall(model, traj, path: Path) -> Path:
    """Stance bars of creature 0's feet over the whole episode; the duty factor beside each foot is
    :mod:`animata.analysis.metrics`' (the frames from ``gait_from_s`` on; the part before is shaded)."""
    fig, (ax,) = _figure()
    c = np.asarray(traj.contacts)
    c = c[:, 0, :] if c.ndim == 3 and c.shape[1] else np.zeros((len(traj.time), 0))
    info = facts(model, traj)
    duty = info.get("duty_factor", {})
    names = list(duty) or [n.split("/", 1)[-1] for n in foot_names(model, 0)]
    n = c.shape[1]
    labels = [names[i] if i < len(names) else f"foot {i}" for i in range(n)]
    dt = 1.0 / traj.fps
    for i in range(n):
        on = c[:, i] > 0.5
        edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(int), [0]])))
        bars = [(traj.time[a], (b - a) * dt) for a, b in zip(edges[::2], edges[1::2])]
        ax.broken_barh(bars, (i - 0.4, 0.8), color="tab:green")
        if labels[i] in duty:
            labels[i] += f"  ({100 * duty[labels[i]]:.0f}%)"
    skip = float(info.get("duty_from_s", 0.0))
    if n:
        ax.set_yticks(range(n), labels)
        ax.set_ylim(n - 0.5, -0.5)
        if skip > 0:
            ax.axvspan(traj.time[0], traj.time[0] + skip, color="0.85", zorder=0)
            ax.text(traj.time[0] + skip / 2, n - 0.5, "start-up:\nnot counted", ha="center", va="bottom",
                    fontsize=10, color="0.2", bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "none",
                                                   "alpha": 0.85}, zorder=5)
    else:
        ax.text(0.5, 0.5, "no foot contacts recorded", ha="center", transform=ax.transAxes)
    ax.set_xlim(traj.time[0], traj.time[-1] + dt)
    ax.set_xlabel("time (s)")
    ax.set_title(f"Footfall: stance phases (duty factor from t = {skip:g} s)" if n else "Footfall")
    ax.grid(axis="x", alpha=0.3)
    return _save(fig, path, {"duty_factor": duty, "duty_from_s": skip} if duty else None)


def write_plots(model, traj, out_dir: str | Path, history_csv: str | Path | None = None) -> dict[str, str]:
    """All figures into ``out_dir``. Returns {name: path or 'error: ...'}; one failure spoils no other."""
    out_dir = Path(out_dir)
    def fitness(p: Path) -> Path:
        if not history_csv or not Path(history_csv).is_file():
            raise FileNotFoundError(f"no history.csv ({history_csv})")
        return plot_fitness(history_csv, p)

    jobs = {
        "fitness": fitness,
        "joint_angles": lambda p: plot_joint_heatmap(model, traj, p),
        "cpg": lambda p: plot_cpg(traj, p, model),
        "trajectory": lambda p: plot_trajectory(model, traj, p),
        "footfall": lambda p: plot_footfall(model, traj, p),
    }
    res = {}
    for name, job in jobs.items():
        try:
            res[name] = str(job(out_dir / f"{name}.png"))
        except Exception as e:  # noqa: BLE001 - reported per plot, the others are still written
            res[name] = f"error: {type(e).__name__}: {e}"
    return res


__all__ = ["write_plots", "plot_fitness", "plot_joint_heatmap", "plot_cpg", "plot_trajectory", "plot_footfall",
           "read_history", "spine_joints", "SIZE_PX"]
