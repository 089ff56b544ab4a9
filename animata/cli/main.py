"""`animata` command line: one module per subcommand, each with add_parser() and run()."""
from __future__ import annotations

import argparse
import importlib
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


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except UserError as e:
        print(f"animata: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("animata: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
