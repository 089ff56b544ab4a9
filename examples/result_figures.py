"""The obstacle-course and shore figures of docs/results.md, from stored runs:

    python examples/result_figures.py runs/course-s0 runs/shore-base-s0 docs/img

Held-out obstacle-course placements, seeing against the optical sensors zeroed; shore pattern A,
seeing S_P against S_P zeroed for the controller (20-s replays, as trained)."""
import sys
from pathlib import Path

from animata.analysis.figures import paths_figure
from animata.analysis.variants import replay_variant

HELD_OUT = Path(__file__).resolve().parent / "scenarios" / "obstacle-course-heldout.toml"


def main(course: Path, shore: Path, img: Path) -> None:
    for p, name in enumerate(["H1", "H2", "H3"]):
        m, t, _ = replay_variant(course, p, scenario=str(HELD_OUT), steps=1200)
        mb, tb, _ = replay_variant(course, p, scenario=str(HELD_OUT), steps=1200, zero_optical=True)
        paths_figure([("seeing", m, t), ("optical sensors zeroed", mb, tb)], img / f"course_{name}.png",
                     f"obstacle-course, held-out placement {name}: {course.name}, 20 s")
    m, t, _ = replay_variant(shore, 0, steps=1200)
    mz, tz, _ = replay_variant(shore, 0, steps=1200, zero_pressure=True)
    paths_figure([("seeing S_P", m, t), ("S_P zeroed", mz, tz)], img / "shore_pressure_A.png",
                 f"shore pattern A (land -> water), {shore.name}: 20 s")


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3]))
