"""`animata` command line: one module per subcommand, each with add_parser() and run()."""
from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys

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
}


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (argparse prints usage + message otherwise)
        print(f"animata: error: {message} (see 'animata {self.prog.split()[-1]} --help')"
              if " " in self.prog else f"animata: error: {message}", file=sys.stderr)
        sys.exit(2)


def parser() -> argparse.ArgumentParser:
    p = _Parser(prog="animata", description="Virtual creatures that learn to move, rendered as animation.")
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


def _on_sigterm(main_pid: int):
    def handle(signum, frame):
        if os.getpid() != main_pid:  # a forked child: SIGTERM's default, as before
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
            os.kill(os.getpid(), signal.SIGTERM)
            return
        raise Terminated
    return handle


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    # evolve's generations take SIGINT and SIGTERM over themselves (animata/run/loop.py) and give
    # this handler back after; an inherited SIGINT ignore (a background job) is left as it is
    own = signal.getsignal(signal.SIGTERM) == signal.SIG_DFL and \
        signal.signal(signal.SIGTERM, _on_sigterm(os.getpid())) is not None
    try:
        return int(args.func(args) or 0)
    except UserError as e:
        print(f"animata: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader went away (`animata scenarios | head`): no traceback
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # nor one at exit's flush
        return 141
    except Terminated:
        print("animata: terminated (SIGTERM)", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print("animata: interrupted", file=sys.stderr)
        return 130
    finally:
        if own:  # main() called in-process (tests, notebooks) leaves the caller's SIGTERM as it was
            signal.signal(signal.SIGTERM, signal.SIG_DFL)


if __name__ == "__main__":
    sys.exit(main())
