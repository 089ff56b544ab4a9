"""A run: the generations loop in a run directory, its checks, its resume and its replay.

    loop     evolve(): ask -> evaluate -> tell -> log -> checkpoint, the world built once
    rundir   RunDir: every file name of a run directory, its checks and writes
    resume   what a resume checks; the checkpoint's config fingerprint; the resume command
    memory   memory estimates of a run and a replay against what the machine has left
    replay   the best genome replayed, recorded frame by frame (a Trajectory)
    lock     one process at a time per run directory
"""
from animata.run.loop import RunResult, evolve

__all__ = ["RunResult", "evolve"]
