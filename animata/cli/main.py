"""`animata` command line: one module per subcommand, each with add_parser() and run()."""
from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys

from animata import __version__
from animata.errors import UserError

# subcommand -> module in animata.cli
COMMANDS = {
    "evolve": "evolve",
    "render": "render",
    "blender": "blender",
    "analyze": "analyze",
    "probe": "probe",
    "bench": "bench",
    "compare": "compare",
    "model": "model",
    "scenarios": "scenarios",
    "status": "status",
    "study": "study",
    "zoo": "zoo",
}


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (argparse prints usage + message otherwise)
        print(f"animata: error: {message} (see 'animata {self.prog.split()[-1]} --help')"
              if " " in self.prog else f"animata: error: {message}", file=sys.stderr)
        sys.exit(2)


def parser() -> argparse.ArgumentParser:
    p = _Parser(prog="animata", description="Virtual creatures that learn to move, rendered as animation.")
    p.add_argument("--version", action="version", version=f"animata {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, mod in COMMANDS.items():
        try:
            m = importlib.import_module(f"animata.cli.{mod}")
        except ModuleNotFoundError as e:
            if e.name == f"animata.cli.{mod}":
                continue  # a command whose module is not there yet
            raise
        m.add_parser(sub)
    return p


class Terminated(KeyboardInterrupt):
    """SIGTERM (kill, timeout, a job scheduler) outside a generation: unwound like a Ctrl-C, so
    each product's temporary file is removed and its ffmpeg closed; the old products stay."""


class _Signals:
    """Ctrl-C and SIGTERM outside evolve's generations, remembered as well as raised: a library
    that turns the unwinding into an error of its own (ffmpeg closed on a cut-short file) cannot
    make a signalled command look like a failed product (exit 1) or a success."""

    MESSAGES = {signal.SIGINT: ("animata: interrupted", 130), signal.SIGTERM: ("animata: terminated (SIGTERM)", 143)}

    def __init__(self):
        self.hit: int | None = None
        self.pid = os.getpid()
        self.old: dict = {}

    def __enter__(self):
        # an inherited SIGINT ignore (a job a script started in the background) is left as it is
        if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
            self.old[signal.SIGINT] = signal.signal(signal.SIGINT, self._handle)
        if signal.getsignal(signal.SIGTERM) == signal.SIG_DFL:
            self.old[signal.SIGTERM] = signal.signal(signal.SIGTERM, self._handle)
        return self

    def _handle(self, signum, frame):
        if os.getpid() != self.pid:  # a forked child: the signal's old behaviour
            signal.signal(signum, self.old[signum])
            os.kill(os.getpid(), signum)
            return
        self.hit = signum
        raise Terminated if signum == signal.SIGTERM else KeyboardInterrupt

    def __exit__(self, *exc):  # main() called in-process (tests, notebooks) leaves the caller's as they were
        for s, h in self.old.items():
            signal.signal(s, h)
        return False

    def report(self, default: int | None = None) -> int:
        line, code = self.MESSAGES[self.hit or default]
        print(line, file=sys.stderr)
        return code


def _zoo_arguments(args) -> None:
    """`zoo:NAME` where a run folder or a genome is expected: the entry's folder (animata/zoo)."""
    from animata import zoo
    for attr in ("run_dir", "init_from"):
        if zoo.is_zoo(getattr(args, attr, None)):
            setattr(args, attr, str(zoo.resolve(getattr(args, attr))))
    if getattr(args, "dir", None) is not None and zoo.is_zoo(str(args.dir)):
        args.zoo_entry = str(args.dir)[len(zoo.PREFIX):]
        args.dir = zoo.resolve(str(args.dir))


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    # evolve's generations take SIGINT and SIGTERM over themselves (animata/run/loop.py), report
    # what they saved and give these handlers back after
    with _Signals() as sig:
        try:
            _zoo_arguments(args)
            code = int(args.func(args) or 0)
        except UserError as e:
            print(f"animata: error: {e}", file=sys.stderr)
            return 2
        except BrokenPipeError:  # the reader went away (`animata scenarios | head`): no traceback
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # nor one at exit's flush
            return 141
        except KeyboardInterrupt:  # Ctrl-C, or SIGTERM raised as Terminated
            return sig.report(signal.SIGINT)
        except Exception:
            if sig.hit is None:
                raise
            return sig.report()  # the signal's unwinding became another error on the way
        return code if sig.hit is None else sig.report()


if __name__ == "__main__":
    sys.exit(main())
