"""Progress of long work: a live line on a terminal, one plain line per generation in logs.

Modes (``mode()``): ``bar`` when stdout and stderr are both terminals (a tqdm line on stderr,
redrawn every ``interval()`` seconds, default 1 s, env ANIMATA_PROGRESS_INTERVAL); ``lines``
when stdout is not a terminal (one line per generation on stdout, nothing in between, for logs);
``off`` with --no-progress. Progress only observes: the evaluator calls ``update`` between control
periods and nothing it computes feeds back into the run.
"""
from __future__ import annotations

import math
import os
import sys
import time

ENV_INTERVAL = "ANIMATA_PROGRESS_INTERVAL"
BAR = "{desc} {percentage:3.0f}%|{bar:12}| "
DEFAULT_INTERVAL = 1.0


def interval() -> float:
    """Seconds between two redraws of a live line (ANIMATA_PROGRESS_INTERVAL, default 1)."""
    try:
        v = float(os.environ.get(ENV_INTERVAL, DEFAULT_INTERVAL))
    except ValueError:
        return DEFAULT_INTERVAL
    return v if math.isfinite(v) and v >= 0 else DEFAULT_INTERVAL


def mode(enabled: bool = True) -> str:
    """'off', 'bar' (a live line on a terminal) or 'lines' (stdout is not a terminal)."""
    if not enabled:
        return "off"
    try:
        tty = sys.stdout.isatty() and sys.stderr.isatty()
    except (AttributeError, ValueError):
        tty = False
    return "bar" if tty else "lines"


def duration(s: float) -> str:
    """Seconds as h:mm:ss or m:ss; '?' when unknown."""
    if s is None or not math.isfinite(s) or s < 0:
        return "?"
    s = int(round(s))
    h, rem = divmod(s, 3600)
    m, sec = divmod(rem, 60)
    return f"{h}:{m:02d}:{sec:02d}" if h else f"{m}:{sec:02d}"


def _width() -> dict:
    """tqdm's size: follow the terminal, or 120 x 24 where it reports none (a bare pty, where
    tqdm would otherwise hide the line)."""
    try:
        size = os.get_terminal_size(sys.stderr.fileno())
        if size.columns > 0 and size.lines > 0:
            return {"dynamic_ncols": True}
    except (OSError, ValueError, AttributeError):
        pass
    return {"ncols": 120, "nrows": 24}


def bar(iterable=None, enabled: bool = True, **kw):
    """A tqdm line on stderr for work counted in units (patterns, episodes), shown only in 'bar'
    mode (a terminal); elsewhere the iterable passes through untouched."""
    from tqdm import tqdm
    on = mode(enabled) == "bar"
    return tqdm(iterable, file=sys.stderr, leave=False, mininterval=0, disable=not on,
                **(_width() if on else {}), **kw)


def _g(x: float) -> str:
    return f"{x:.4g}" if x is not None and math.isfinite(x) else str(x)


class GenerationProgress:
    """What the generations loop shows: within a generation, simulated seconds done of the
    episode, simulation steps per second, time left for the generation and for the run.
    Generations are named as in history.csv and best.json (from 0), with the count in brackets."""

    def __init__(self, generations: int, first: int, episode_s: float, enabled: bool = True,
                 mode_: str | None = None):
        self.generations, self.episode_s = generations, episode_s
        self.mode = mode_ or mode(enabled)
        self.every = interval()
        self.done_secs: list[float] = []  # seconds of the generations finished in this process
        self.best_so_far = math.nan
        self.g = first
        self.bar = None
        self.t0 = time.perf_counter()
        self.last = -math.inf

    @property
    def live(self) -> bool:
        """True when updates within a generation are shown (the evaluator should report them)."""
        return self.mode == "bar"

    def begin(self, g: int) -> None:
        self.g, self.t0, self.last = g, time.perf_counter(), -math.inf
        if self.mode == "bar":
            if self.bar is None:
                from tqdm import tqdm
                self.bar = tqdm(total=self.episode_s, file=sys.stderr, leave=False, mininterval=0,
                                bar_format=BAR, delay=1e9, **_width())  # not drawn before _draw
                self.bar.delay = 0  # (close clears a line only when delay has passed)
            self._draw(0, 1)

    def _per_gen(self, frac: float, elapsed: float) -> float:
        if self.done_secs:
            return sum(self.done_secs[-5:]) / len(self.done_secs[-5:])
        return elapsed / frac if frac > 0 else math.nan

    def left(self, frac: float, elapsed: float) -> tuple[float, float]:
        """(seconds left in this generation, seconds left in the run)."""
        if frac > 0:
            gen_left = elapsed * (1 - frac) / frac
        else:
            gen_left = self._per_gen(frac, elapsed) - elapsed if self.done_secs else math.nan
        later = self.generations - self.g - 1
        return gen_left, gen_left + later * self._per_gen(frac, elapsed)

    def _draw(self, done: float, total: float) -> None:
        elapsed = time.perf_counter() - self.t0
        frac = done / total if total else 0.0
        gen_left, run_left = self.left(frac, elapsed)
        rate = f"{done / elapsed:,.0f}" if elapsed > 0 and done > 0 else "?"
        self.bar.set_description_str(f"gen {self.g} ({self.g + 1}/{self.generations})", refresh=False)
        self.bar.n = frac * self.episode_s
        best = f", best {_g(self.best_so_far)}" if math.isfinite(self.best_so_far) else ""
        text = (f"{frac * self.episode_s:.1f}/{self.episode_s:g} s simulated, gen {duration(gen_left)} left, "
                f"run {duration(run_left)} left, {rate} steps/s{best}")
        self.bar.bar_format = BAR + text.replace("{", "{{").replace("}", "}}")
        self.bar.refresh()

    def update(self, done: float, total: float) -> None:
        """done of total simulation control steps of the current generation."""
        if self.bar is None:
            return
        now = time.perf_counter()
        if now - self.last < self.every:
            return
        self.last = now
        self._draw(done, total)

    def end(self, g: int, best: float, mean: float, best_so_far: float, secs: float, sim_steps: int) -> None:
        self.done_secs.append(secs)
        self.best_so_far = best_so_far
        self.g = g
        if self.mode == "off":
            return
        run_left = (self.generations - g - 1) * self._per_gen(1.0, secs)
        line = (f"generation {g} ({g + 1}/{self.generations}): best {_g(best)}, mean {_g(mean)}, "
                f"best so far {_g(best_so_far)}; {secs:.1f} s, {sim_steps / secs:,.0f} steps/s, "
                f"run {duration(run_left)} left")
        if self.bar is not None:  # above the live line, which stays at the bottom
            self.bar.write(line, file=sys.stderr)
        else:
            print(line, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
