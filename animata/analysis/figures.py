"""Small result figures (matplotlib, Agg): top-view paths with the world, and the spine's joint angles."""
from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _draw_world(ax, model, traj, bounds):
    from matplotlib.patches import Rectangle
    for g in range(model.ngeom):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        if name.startswith("obstacle/") and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
            (x, y, _), (sx, sy, _) = model.geom_pos[g], model.geom_size[g]
            ax.add_patch(Rectangle((x - sx, y - sy), 2 * sx, 2 * sy, color="firebrick", alpha=0.7, lw=0))
    wz = traj.meta.get("water_surface_z")
    if wz is not None and str(traj.meta.get("scenario", "")).startswith("shore"):
        ax.axvspan(0.27, bounds[1] + 5, color="tab:blue", alpha=0.12, lw=0)  # shoreline of the shore scenario
        ax.text(0.3, 0.02, "water", transform=ax.get_xaxis_transform(), color="tab:blue", fontsize=8)
    x0, x1, y0, y1 = bounds
    far = []
    for l in traj.lights:
        c = "gold" if l["brightness"] > 0 else "red"
        x, y = l["pos"][0], l["pos"][1]
        if x0 - 3 <= x <= x1 + 3 and y0 - 3 <= y <= y1 + 3:
            ax.plot(x, y, "*", ms=14, color=c, mec="k", mew=0.5)
        else:  # a far light: named in the corner
            far.append(f"light Br={l['brightness']:+.0f} at ({x:.0f}, {y:.0f}) m, off the plot")
    _far_note(ax, far)


def _far_note(ax, far):
    if far:
        ax.text(0.99, 0.01, "\n".join(far), transform=ax.transAxes, ha="right", va="bottom", fontsize=8)


def paths_figure(entries: list[tuple[str, object, object]], path: Path, title: str = "",
                 xlim=None, ylim=None) -> Path:
    """Top view of each creature's head path for each (label, model, trajectory); one axis."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=100)
    styles = ["-", "--", ":", "-."]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    pts = []
    for _, model, traj in entries:
        for k in range(int(traj.meta.get("n_creatures", 1))):
            pts.append(traj.xpos[:, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"c{k}/head"), :2])
    pts = np.concatenate(pts)
    pad = 0.5
    bounds = (pts[:, 0].min() - pad, pts[:, 0].max() + pad, pts[:, 1].min() - pad, pts[:, 1].max() + pad)
    for i, (label, model, traj) in enumerate(entries):
        if i == 0:
            _draw_world(ax, model, traj, bounds)
        n = int(traj.meta.get("n_creatures", 1))
        for k in range(n):
            b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"c{k}/head")
            xy = traj.xpos[:, b, :2]
            ax.plot(xy[:, 0], xy[:, 1], styles[i % 4], color=colors[(k if n > 1 else i) % len(colors)], lw=1.4,
                    label=label if k == 0 else None)
            ax.plot(xy[0, 0], xy[0, 1], "o", color="k", ms=3)
            ax.plot(xy[-1, 0], xy[-1, 1], ">", color=colors[(k if n > 1 else i) % len(colors)], ms=5)
    ax.set_aspect("equal", adjustable="datalim")
    if xlim:
        ax.set_xlim(*xlim)
    if ylim:
        ax.set_ylim(*ylim)
    return _finish(plt, fig, ax, path, title, "y (m)")


def ground_profile(model, xs: np.ndarray, y: float) -> np.ndarray:
    """Height of the world's solid ground under each x at this y, by rays cast straight down (the
    drawn water surface and the creatures left out: only geoms that collide and are static)."""
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    gid = np.array([-1], dtype=np.int32)
    static = model.body_weldid[model.geom_bodyid] == 0
    hits = []
    for x in xs:
        z, start = np.nan, 5.0
        while True:  # walk down through the geoms that are not ground
            dist = mujoco.mj_ray(model, d, np.array([x, y, start]), np.array([0.0, 0.0, -1.0]), None, 1, -1, gid)
            if dist < 0:
                break
            g = int(gid[0])
            if static[g] and (model.geom_contype[g] or model.geom_conaffinity[g]):
                z = start - dist
                break
            start = start - dist - 1e-4
        hits.append(z)
    return np.array(hits)


def profile_figure(entries: list[tuple[str, object, object]], path: Path, title: str = "") -> Path:
    """Side view (x, z) of the head's path for each (label, model, trajectory), over the ground's
    profile along the first path's start line and the water surface: did it climb out?"""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 3.4), dpi=100)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    styles = ["-", "--", ":", "-."]
    xs_all = []
    for i, (label, model, traj) in enumerate(entries):
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "c0/head")
        xz = traj.xpos[:, b][:, [0, 2]]
        xs_all.append(xz[:, 0])
        ax.plot(xz[:, 0], xz[:, 1], styles[i % 4], color=colors[i % len(colors)], lw=1.4, label=label)
        ax.plot(xz[0, 0], xz[0, 1], "o", color="k", ms=3)
        ax.plot(xz[-1, 0], xz[-1, 1], ">", color=colors[i % len(colors)], ms=5)
    model, traj = entries[0][1], entries[0][2]
    lo, hi = float(np.min([x.min() for x in xs_all])) - 0.4, float(np.max([x.max() for x in xs_all])) + 0.4
    xs = np.linspace(lo, hi, 120)
    b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "c0/head")
    ground = ground_profile(model, xs, float(traj.xpos[0, b, 1]) + 3.0)  # beside the creature, same x
    ax.fill_between(xs, np.nanmin(ground) - 0.05, ground, color=(0.5, 0.46, 0.38), alpha=0.6, lw=0)
    wz = traj.meta.get("water_surface_z")
    if wz is not None:
        ax.fill_between(xs, ground, np.maximum(ground, float(wz)), color=(0.2, 0.45, 0.8), alpha=0.3, lw=0,
                        label="water")
    return _finish(plt, fig, ax, path, title, "head height z (m)")


def _finish(plt, fig, ax, path, title: str, ylabel: str) -> Path:
    """x against `ylabel`, the title, a light grid and the legend; then saved."""
    ax.set_xlabel("x (m)")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return _save(plt, fig, path)


def _save(plt, fig, path) -> Path:
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def spine_figure(traj, path: Path, title: str = "", seconds: float = 4.0, skip_s: float = 1.0) -> Path:
    """The lateral spine hinges spine*_z of creature 0, head (top) to tail, over a few seconds."""
    from animata.analysis.gait import _spine_lateral
    plt = _plt()
    idx = _spine_lateral(list(traj.meta["dof_joints"]))
    fps = traj.fps
    a, b = int(skip_s * fps), int((skip_s + seconds) * fps)
    ang = np.degrees(traj.joint_angle[a:b, 0][:, idx])
    t = traj.time[a:b]
    fig, ax = plt.subplots(figsize=(6.4, 3.0), dpi=100)
    span = max(float(np.abs(ang).max()) * 2.2, 1.0)
    for j in range(ang.shape[1]):
        ax.plot(t, ang[:, j] - j * span, lw=1.2)
        ax.text(t[0], -j * span, f"spine{j + 1}", fontsize=7, ha="right", va="center")
    ax.set_yticks([])
    ax.set_xlabel("time (s)")
    ax.set_title(title or "lateral spine angles, head (top) to tail", fontsize=10)
    return _save(plt, fig, path)


def medium_wave_figure(entries: list[tuple[str, object]], path: Path, title: str = "", zoom_s: float = 2.0) -> Path:
    """The body wave through the media: per entry (label, trajectory) one row. On the left, creature 0's
    lateral spine hinges, head (top) to tail, over the whole episode, each about its 1-s running
    mean, as colour, with its true medium as a band above it (blue under water, tan on land: the
    head's S_P, or the body's share where the mix reads it, gait.in_water). On the right, `zoom_s` seconds from the middle of the longest stretch on land and in
    water: a travelling wave is a set of slanted stripes, a standing wave vertical ones."""
    from matplotlib.colors import ListedColormap
    from animata.analysis.gait import _segments, _spine_lateral, in_water
    plt = _plt()
    fig, axes = plt.subplots(len(entries), 3, figsize=(10.0, 1.0 + 2.0 * len(entries)), dpi=100, squeeze=False,
                             gridspec_kw={"width_ratios": [4, 1.2, 1.2]})
    medium_cmap = ListedColormap(["tan", "tab:blue"])
    for row, (label, traj) in zip(axes, entries):
        idx = _spine_lateral(list(traj.meta["dof_joints"]))
        ang = np.degrees(traj.joint_angle[:, 0][:, idx]).T  # (joints, T)
        # each joint about its 1-s running mean: the posture offsets (a held bend) would hide the wave
        k = max(int(round(traj.fps)), 1)
        pad = np.pad(ang, ((0, 0), (k // 2, k - 1 - k // 2)), mode="edge")
        ang = ang - np.stack([np.convolve(r, np.ones(k) / k, mode="valid") for r in pad])
        t = np.asarray(traj.time, dtype=float)
        lim = max(float(np.percentile(np.abs(ang), 99)), 1.0)
        n = ang.shape[0]
        names = list(traj.meta.get("body_names", []))
        wet = in_water(traj, np.array([i for i, nm in enumerate(names) if nm.startswith("c0/")], dtype=int))
        ax = row[0]
        im = ax.imshow(ang, aspect="auto", cmap="coolwarm", vmin=-lim, vmax=lim, interpolation="nearest",
                       extent=(t[0], t[-1], n - 0.5, -0.5))
        ax.imshow(wet.astype(float)[None, :], aspect="auto", cmap=medium_cmap, vmin=0, vmax=1,
                  interpolation="nearest", extent=(t[0], t[-1], -0.5, -1.5))
        ax.set_xlim(t[0], t[-1])
        ax.set_ylim(n - 0.5, -1.5)
        ax.set_yticks([-1, 0, n - 1], ["medium", "spine1 (head)", f"spine{n}"], fontsize=7)
        ax.set_title(label, fontsize=9, loc="left")
        for zax, name, mask in ((row[1], "land", ~wet), (row[2], "water", wet)):
            st = max(_segments(mask), key=lambda ab: ab[1] - ab[0], default=None)  # the longest stretch
            zax.set_yticks([])
            if st is None or (st[1] - st[0]) < zoom_s * traj.fps:
                zax.text(0.5, 0.5, f"no {zoom_s:g} s on {name}" if name == "land" else f"no {zoom_s:g} s in water",
                         ha="center", va="center", fontsize=8, transform=zax.transAxes)
                zax.set_xticks([])
                continue
            mid, half = (st[0] + st[1]) // 2, int(zoom_s * traj.fps / 2)
            a, b = mid - half, mid + half
            zax.imshow(ang[:, a:b], aspect="auto", cmap="coolwarm", vmin=-lim, vmax=lim, interpolation="nearest",
                       extent=(t[a], t[b - 1], n - 0.5, -0.5))
            zax.set_title(f"{name}, {t[a]:.1f}-{t[b - 1]:.1f} s", fontsize=8)
        fig.colorbar(im, ax=row[2], pad=0.02, fraction=0.08).set_label("deg about 1-s mean", fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    if title:
        fig.suptitle(title, fontsize=10)
    return _save(plt, fig, path)
