"""The obstacle-course, shore and swarm figures of docs/results.md, from stored runs:

    python examples/result_figures.py --course runs/course50-s1 --course-tag 50 --shore runs/shore-base-s0 \
        --swarm runs/swarm-s1 --img docs/img

Held-out obstacle-course placements, seeing against the optical sensors zeroed; shore patterns A
and B, seeing S_P against S_P zeroed for the controller (paths, and the spine's wave through the
media); a run on a beach seen from the side (--beach), seeing against the optical sensors (or with
--beach-zero pressure, S_P) zeroed; the swarm at N = 4 and N = 8, seeing against
blind to the others. Each is replayed for --course-steps, --shore-steps or --swarm-steps control
steps (default 3000, 1200 and 3000)."""
import argparse
from pathlib import Path

from animata.analysis.figures import medium_wave_figure, paths_figure, profile_figure
from animata.analysis.variants import replay_variant

SCENARIOS = Path(__file__).resolve().parent / "scenarios"
HELD_OUT = SCENARIOS / "obstacle-course-heldout.toml"


def course(run: Path, img: Path, steps: int, tag: str = "", held_out: Path = HELD_OUT) -> None:
    for p, name in enumerate(["H1", "H2", "H3"]):
        m, t, _ = replay_variant(run, p, scenario=str(held_out), steps=steps)
        mb, tb, _ = replay_variant(run, p, scenario=str(held_out), steps=steps, zero_optical=True)
        paths_figure([("seeing", m, t), ("optical sensors zeroed", mb, tb)], img / f"course{tag}_{name}.png",
                     f"obstacle-course, held-out placement {name}: {run.name}, {steps / 60:.0f} s")


def shore(run: Path, img: Path, steps: int, tag: str = "") -> None:
    for p, name, way in ((0, "A", "land -> water"), (1, "B", "water -> land")):
        m, t, _ = replay_variant(run, p, steps=steps)
        mz, tz, _ = replay_variant(run, p, steps=steps, zero_pressure=True)
        paths_figure([("seeing S_P", m, t), ("S_P zeroed", mz, tz)], img / f"shore{tag}_pressure_{name}.png",
                     f"shore pattern {name} ({way}), {run.name}: {steps / 60:.0f} s")
        medium_wave_figure([("seeing S_P", t), ("S_P zeroed for the controller", tz)],
                           img / f"shore{tag}_wave_{name}.png",
                           f"shore pattern {name} ({way}), {run.name}: lateral spine angles and the medium")


def beach(run: Path, img: Path, steps: int, scenario: Path | None, tag: str = "", zero: str = "optical") -> None:
    """Side views of each pattern (of `scenario`, default the run's own): seeing against the
    optical sensors zeroed (zero = "optical") or S_P zeroed ("pressure"), over the beach and the water."""
    from animata.world import scenario as scenario_mod
    sc = scenario_mod.load(str(scenario if scenario else run / "scenario.toml"))
    for p, pat in enumerate(sc.patterns):
        kw = {"scenario": str(scenario)} if scenario else {}
        m, t, _ = replay_variant(run, p, steps=steps, **kw)
        mb, tb, _ = replay_variant(run, p, steps=steps, **{f"zero_{zero}": True}, **kw)
        label = "optical sensors zeroed" if zero == "optical" else "S_P zeroed for the controller"
        profile_figure([("seeing", m, t), (label, mb, tb)], img / f"beach{tag}_{pat.name}.png",
                       f"{sc.name} pattern {pat.name}, {run.name}: head height, {steps / 60:.0f} s")


def swarm(run: Path, img: Path, steps: int, tag: str = "", zeroed: bool = False) -> None:
    for scenario, p, world in ((None, 0, "N4_A"), (str(SCENARIOS / "swarm-heldout.toml"), 0, "N4_H1"),
                               (str(SCENARIOS / "swarm-8.toml"), 0, "N8_A")):
        m, t, _ = replay_variant(run, p, scenario=scenario, steps=steps)
        mb, tb, _ = replay_variant(run, p, scenario=scenario, steps=steps, blind_to_others=True)
        paths = [("seeing", m, t), ("blind to the others", mb, tb)]
        if zeroed:  # neither the light nor the others seen: what the ring's start does on its own
            mz, tz, _ = replay_variant(run, p, scenario=scenario, steps=steps, zero_optical=True)
            paths.append(("optical sensors zeroed", mz, tz))
        paths_figure(paths, img / f"swarm{tag}_{world}.png",
                     f"swarm {world.replace('_', ', ')}: {run.name}, {steps / 60:.0f} s")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--course", type=Path, help="an obstacle-course run")
    ap.add_argument("--course-steps", type=int, default=3000)
    ap.add_argument("--course-tag", default="", help="file names course<TAG>_H1.png ...")
    ap.add_argument("--course-heldout", type=Path, default=HELD_OUT,
                    help="the held-out placements (default examples/scenarios/obstacle-course-heldout.toml)")
    ap.add_argument("--shore", type=Path, help="a shore run")
    ap.add_argument("--shore-steps", type=int, default=1200)
    ap.add_argument("--shore-tag", default="", help="file names shore<TAG>_pressure_A.png, shore<TAG>_wave_A.png ...")
    ap.add_argument("--beach", type=Path, help="a run on a beach (shore10-b-near, shore10): side views")
    ap.add_argument("--beach-scenario", type=Path, help="replay it there (default: the run's own scenario)")
    ap.add_argument("--beach-steps", type=int, default=1200)
    ap.add_argument("--beach-tag", default="", help="file names beach<TAG>_B.png ...")
    ap.add_argument("--beach-zero", choices=("optical", "pressure"), default="optical",
                    help="the sense zeroed in the second path (default: the optical sensors)")
    ap.add_argument("--swarm", type=Path, help="a swarm run")
    ap.add_argument("--swarm-steps", type=int, default=3000)
    ap.add_argument("--swarm-tag", default="", help="file names swarm<TAG>_N4_A.png ...")
    ap.add_argument("--swarm-zeroed", action="store_true", help="also the path with the optical sensors zeroed")
    ap.add_argument("--img", type=Path, default=Path("docs/img"))
    a = ap.parse_args(argv)
    a.img.mkdir(parents=True, exist_ok=True)
    if a.course:
        course(a.course, a.img, a.course_steps, a.course_tag, a.course_heldout)
    if a.shore:
        shore(a.shore, a.img, a.shore_steps, a.shore_tag)
    if a.beach:
        beach(a.beach, a.img, a.beach_steps, a.beach_scenario, a.beach_tag, a.beach_zero)
    if a.swarm:
        swarm(a.swarm, a.img, a.swarm_steps, a.swarm_tag, a.swarm_zeroed)


if __name__ == "__main__":
    main()
