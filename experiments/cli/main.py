"""The `stlmission` command line. The only place that prints errors and exits.

Subcommands register themselves from their own modules (``register(subparsers)``);
a mission error prints ``file:line:col: error: message``, the source line and a caret,
and exits with status 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from pathlib import Path

from stlmission.compiler.language.errors import MissionError, MissionErrors, PlanningError
from stlmission.compiler.semantics.signals import TrajectoryError
from stlmission.compiler.vehicles.multirotor import VehicleError

# Subcommand -> the module that registers it (`register(subparsers)`). Only the module of
# the command being run is imported, so `stlmission check` does not load CasADi,
# Pinocchio or Dask; `--help` imports them all.
COMMANDS = {
    "check": "stlmission.experiments.cli.check",
    "robustness": "stlmission.experiments.cli.check",
    "plan": "stlmission.experiments.cli.plan",
    "risk": "stlmission.experiments.cli.risk",
    "simulate": "stlmission.experiments.cli.simulate",
    "sweep": "stlmission.experiments.cli.sweep",
    "report": "stlmission.experiments.cli.sweep",
}

EXIT_MISSION_ERROR = 2


class UsageError(Exception):
    """A problem with the command line or an input file that is not a mission."""


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    command = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(command)
    args = parser.parse_args(argv)
    if not hasattr(args, "run"):
        parser.print_help()
        return EXIT_MISSION_ERROR
    try:
        return int(args.run(args) or 0)
    except MissionError as error:
        errors = error.errors if isinstance(error, MissionErrors) else [error]
        for each in errors:
            print(render_error(each), file=sys.stderr)
        return EXIT_MISSION_ERROR
    except (UsageError, VehicleError, PlanningError, TrajectoryError) as error:
        print(f"stlmission: error: {error}", file=sys.stderr)
        return EXIT_MISSION_ERROR
    except KeyboardInterrupt:
        print("stlmission: interrupted", file=sys.stderr)
        return 130


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser with ``command``'s subcommand, or with all of them."""
    parser = argparse.ArgumentParser(
        prog="stlmission",
        description="Plan, verify and stress-test STL missions for aerial robots.",
    )
    subparsers = parser.add_subparsers(title="commands")
    modules = [COMMANDS[command]] if command in COMMANDS else dict.fromkeys(COMMANDS.values())
    for name in modules:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as error:
            if error.name == name:  # that command is not part of this build
                continue
            raise
        module.register(subparsers)
    return parser


def render_error(error: MissionError) -> str:
    """``file:line:col: error: message``, the source line and a caret under the span; a
    long line is cut to ``SHOWN_LINE`` characters around the caret (with ``...``)."""
    text = _printable(str(error))
    span = error.span
    if span is None:
        return text
    try:
        raw = Path(span.file).read_bytes()
    except OSError:
        return text
    # the file may not be UTF-8 (that is the error): show what can be shown
    lines = raw.decode("utf-8", errors="replace").removeprefix("\ufeff").splitlines()
    if not 1 <= span.line <= len(lines):
        return text
    source = lines[span.line - 1]
    width = span.end_column - span.column if span.end_line == span.line else 1
    start = max(0, min(span.column - 1 - SHOWN_LINE // 2, len(source) - SHOWN_LINE))
    end = start + SHOWN_LINE
    # one character for one, so that the caret stays under its column (a tab too)
    shown = "".join(c if c.isprintable() else " " if c == "\t" else "\ufffd"
                    for c in source[start:end])
    column = span.column - start
    if start > 0:
        shown, column = "..." + shown, column + 3
    if end < len(source):
        shown += "..."
    width = max(min(width, len(shown) - column + 1), 1)
    caret = " " * (column - 1) + "^" + "~" * (width - 1)
    return f"{text}\n    {shown}\n    {caret}"


SHOWN_LINE = 200  # characters of a source line an error shows


def _printable(text: str) -> str:
    """``text`` with control characters (a terminal escape in a file name) escaped."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def add_mission_command(subparsers, name: str, help: str) -> argparse.ArgumentParser:
    """A subcommand taking a mission file and ``--set NAME=VALUE`` param overrides."""
    command = subparsers.add_parser(name, help=help)
    command.add_argument("mission", type=Path)
    command.add_argument("--set", action="append", metavar="NAME=VALUE",
                         help="override a param, e.g. --set v_max='0.3 m/s'")
    return command


def parse_overrides(items: Sequence[str] | None) -> dict[str, str]:
    """``["v_max=0.3 m/s", "w=0"]`` -> {"v_max": "0.3 m/s", "w": "0"}."""
    overrides: dict[str, str] = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise UsageError(f"--set expects name=value, got '{item}'")
        overrides[name.strip()] = value.strip()
    return overrides


if __name__ == "__main__":
    sys.exit(main())
