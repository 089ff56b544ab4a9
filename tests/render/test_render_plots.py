"""The figures (matplotlib Agg), the products entry point without video, and `animata render`'s guards."""
from __future__ import annotations

import argparse
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from animata.errors import UserError
from animata.render.plots import SIZE_PX, spine_joints, write_plots
from animata.render.products import is_ok, render_products
from render_fixture import make_world

NAMES = ("fitness", "joint_angles", "cpg", "trajectory", "footfall")


@pytest.fixture(scope="module")
def world():
    return make_world(3.0)


def _history(path: Path, n: int = 25) -> Path:
    rng = np.random.default_rng(1)
    best = np.maximum.accumulate(rng.normal(1, 0.2, n)) + np.linspace(0, 2, n)
    rows = [f"{g},{best[g]:.4f},{best[g] - 0.8:.4f},{0.1 + 0.01 * g:.4f},{g * 3}" for g in range(n)]
    path.write_text("generation,best,mean,std,evaluations\n" + "\n".join(rows) + "\n")
    return path


def _not_blank(png: Path) -> np.ndarray:
    img = iio.imread(png)[..., :3].astype(float)
    assert img.shape[:2] == (SIZE_PX[1], SIZE_PX[0]), png
    assert img.std() > 10.0, png
    nonwhite = (img < 240).any(axis=-1).mean()
    assert 0.03 < nonwhite < 0.97, (png, nonwhite)
    return img


@pytest.mark.slow
def test_every_plot_is_written_at_its_size_and_not_blank(world, tmp_path):
    model, traj = world
    res = write_plots(model, traj, tmp_path / "plots", _history(tmp_path / "history.csv"))
    assert set(res) == set(NAMES)
    for name in NAMES:
        assert res[name] == str(tmp_path / "plots" / f"{name}.png")
        _not_blank(Path(res[name]))


def test_spine_joints_run_head_to_tail_without_limbs(world):
    model, _ = world
    assert [model.joint(j).name for j in spine_joints(model, 0)] == [f"c0/spine_{i}" for i in range(4)]


def test_trajectory_plot_draws_lights_in_their_colours(world, tmp_path):
    model, traj = world
    res = write_plots(model, traj, tmp_path, None)
    img = iio.imread(res["trajectory"])[..., :3].astype(int)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    assert ((r > 200) & (g < 80) & (b < 80)).sum() > 30  # red obstacle light (near: a star)
    assert ((g > 200) & (r < 150) & (b < 100)).sum() > 30  # green destination light (100 m: an arrow)


def test_missing_history_only_skips_the_fitness_plot(world, tmp_path):
    model, traj = world
    res = write_plots(model, traj, tmp_path, tmp_path / "nope.csv")
    assert res["fitness"].startswith("error: FileNotFoundError")
    assert all(is_ok(res[n]) for n in NAMES if n != "fitness")


def test_bad_history_columns_are_reported(world, tmp_path):
    model, traj = world
    bad = tmp_path / "history.csv"
    bad.write_text("gen,score\n0,1\n")
    res = write_plots(model, traj, tmp_path, bad)
    assert "missing column 'generation'" in res["fitness"]


@pytest.mark.slow
def test_render_products_writes_what_was_asked(world, tmp_path):
    model, traj = world
    res = render_products(model, traj, tmp_path, video=None, html="viewer.html", gltf="best.glb", plots="plots",
                          history_csv=_history(tmp_path / "history.csv"), progress=False)
    assert res["gltf"] == str(tmp_path / "best.glb") and (tmp_path / "best.glb").stat().st_size > 10_000
    assert res["html"] == str(tmp_path / "viewer.html")
    assert (tmp_path / "viewer.html").read_text().count("animata-data") == 2
    assert res["plots"] == str(tmp_path / "plots")
    assert sorted(p.name for p in (tmp_path / "plots").glob("*.png")) == sorted(f"{n}.png" for n in NAMES)
    assert "video" not in res
    only = render_products(model, traj, tmp_path / "x", video=None, html=None, gltf=None, plots="p",
                           history_csv=None, progress=False)
    assert only["plots/fitness"] == "skipped: no history.csv" and is_ok(only["plots"])
    assert not (tmp_path / "x" / "best.glb").exists()


def test_cli_render_refuses_to_overwrite_without_force(tmp_path):
    from animata.cli import render as cli

    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers()
    cli.add_parser(sub)
    (tmp_path / "best.glb").write_bytes(b"old")
    args = ap.parse_args(["render", str(tmp_path), "--no-video"])
    with pytest.raises(UserError, match="not an animata run directory"):  # checked first
        cli.run(args)
    assert (tmp_path / "best.glb").read_bytes() == b"old"
    with pytest.raises(UserError, match="not a run directory"):
        cli.run(ap.parse_args(["render", str(tmp_path / "missing")]))


@pytest.fixture()
def saved(monkeypatch):
    """The figures as matplotlib objects, captured where plots.py saves them."""
    from animata.render import plots
    figs = {}
    real = plots._save

    def keep(fig, path, numbers=None):
        figs[Path(path).stem] = fig
        return real(fig, path, numbers)
    monkeypatch.setattr(plots, "_save", keep)
    return figs


def test_fitness_plot_has_whole_generations_and_a_unit(world, tmp_path, saved):
    model, traj = world
    write_plots(model, traj, tmp_path / "plots", _history(tmp_path / "history.csv", n=3))
    ax = saved["fitness"].axes[0]
    ticks = [t for t in ax.get_xticks() if ax.get_xlim()[0] <= t <= ax.get_xlim()[1]]
    assert ticks and all(float(t).is_integer() for t in ticks), ticks
    # eq. 13 sums sensor speeds and light readings over every step: a score, not a speed
    assert "eq. 13" in ax.get_ylabel() and "no unit" in ax.get_ylabel() and "m/s" not in ax.get_ylabel()


def test_figures_say_what_they_show_in_readable_type(world, tmp_path, saved):
    """cpg: neurons named by the joint each drives, a colorbar saying what y is, both panels with a time
    axis; trajectory: the pattern and the path's point (the centre of mass, as the speed) named; the
    joint and footfall labels at 9 pt or more."""
    model, traj = world
    write_plots(model, traj, tmp_path / "plots", None)
    top, bottom, bar = saved["cpg"].axes[:3]
    from animata.render.plots import cpg_joints
    n = traj.cpg.shape[2]
    joints = cpg_joints(model, n)
    from animata.render import creature_bodies
    mine = set(creature_bodies(model, 0))
    drives = [model.joint(int(model.actuator_trnid[a, 0])).name.removeprefix("c0/")
              for a in range(model.nu) if model.jnt_bodyid[model.actuator_trnid[a, 0]] in mine]
    assert joints == drives[:n] and len(set(joints)) > 1
    labels = [t.get_text() for t in top.get_yticklabels()]
    assert labels and all(lab.split(" ", 1)[1] == joints[int(lab.split()[0])] for lab in labels), labels
    assert "y" in bar.get_ylabel() and bar.get_ylabel() != "y"
    assert top.get_xlabel() == "time (s)" and bottom.get_xlabel() == "time (s)"
    lanes = [ln.get_ydata() for ln in bottom.get_lines()]
    assert len(lanes) == min(4, n)
    for k, y in enumerate(lanes):  # each neuron in its own lane: no curve hides another
        assert k - 1e-9 <= y.min() and y.max() <= k + 0.9 + 1e-9
    title = saved["trajectory"].axes[0].get_title()
    assert "centre-of-mass path" in title and f"pattern {traj.meta['pattern']}" in title, title
    path = saved["trajectory"].axes[0].get_lines()[0].get_xydata()
    from animata.analysis.metrics import centre_of_mass
    b = creature_bodies(model, 0)
    assert np.allclose(path, centre_of_mass(traj.xpos[:, b], model.body_mass[b])[:, :2])
    assert min(t.get_fontsize() for t in saved["joint_angles"].axes[0].get_yticklabels()) >= 9
    startup = [t for t in saved["footfall"].axes[0].texts if "start-up" in t.get_text()]
    assert all(t.get_fontsize() >= 9 for t in startup)


@pytest.mark.slow
def test_joint_plot_title_says_spine_only_for_a_creature_with_one(world, tmp_path, saved):
    import mujoco
    model, traj = world
    write_plots(model, traj, tmp_path / "a", None)
    assert saved["joint_angles"].axes[0].get_title().startswith("Spine joint angles")
    # the box walker (a box and four legs) has no spine: its hips are not called one
    from animata.creature.loader import attach_creature, load_creature
    info = load_creature(str(Path(__file__).resolve().parents[2] / "examples" / "creatures" / "box_walker.xml"))
    spec = mujoco.MjSpec()
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[5, 5, 0.1])
    attach_creature(spec, info, "c0/")
    m = spec.compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    from animata.trajectory import Trajectory
    T = 30
    t = Trajectory(time=np.arange(T) / 60, qpos=np.tile(d.qpos, (T, 1)), xpos=np.tile(d.xpos, (T, 1, 1)),
                   xquat=np.tile(d.xquat, (T, 1, 1)), ctrl=np.zeros((T, m.nu)), cpg=np.zeros((T, 1, m.nu)),
                   joint_angle=np.zeros((T, 1, m.nu)), sensors=np.zeros((T, 1, 2, 3)),
                   contacts=np.ones((T, 1, 4)), lights=[], meta={"fps": 60.0})
    write_plots(m, t, tmp_path / "b", None)
    title = saved["joint_angles"].axes[0].get_title()
    assert "no spine" in title and not title.startswith("Spine")
