"""The `stlmission` command line. The only place that prints errors and exits.

Subcommands register themselves from their own modules (``register(subparsers)``);
a mission error prints ``file:line:col: error: message``, the source line and a caret
(``stlmission: error: message`` when it is about no place in a text), any other bad
input one ``stlmission: error:`` sentence, both with exit status 2; any
other exception one ``stlmission: internal error:`` line and status 3 (docs/cli.md).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import TextIO

from stlmission import __version__
from stlmission.compiler.language.errors import MissionError, MissionErrors, source_lines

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

EXIT_SATISFIED = 0
EXIT_VIOLATED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERNAL_ERROR = 3
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE, what a shell reports for `yes | head`

EXIT_CODES = """\
exit status:
  0  ok: the mission is well formed, the trajectory satisfies it, the plan is verified
  1  the trajectory violates the mission, the plan is not verified, or a flight failed
  2  bad input: the mission, a vehicle, trajectory or config file, or the command line
  3  internal error (a bug: please report it; STLMISSION_DEBUG=1 shows the traceback)
  141  the reader of stdout went away (`| head`): the output stops quietly
"""

# module -> its error classes that mean bad input (one sentence, exit 2); `MissionError`
# and its subclasses (SweepConfigError among them) print with their source line instead.
PROJECT_ERRORS = {
    "stlmission.compiler.semantics.signals": ("TrajectoryError", "VehicleKindError"),
    "stlmission.compiler.semantics.expressions": ("MonitorError",),
    "stlmission.compiler.vehicles.multirotor": ("VehicleError",),
    "stlmission.compiler.language.errors": ("PlanningError",),
    "stlmission.compiler.language.units": ("UnitError",),
    "stlmission.runtime.config": ("RuntimeConfigError",),
    "stlmission.runtime.disturbances": ("DisturbanceError",),
    "stlmission.experiments.sweep.keys": ("SweepConfigError",),
    "stlmission.experiments.sweep.manifests": ("ManifestError",),
}


class UsageError(Exception):
    """A problem with the command line or an input file that is not a mission."""


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; the exit status (`EXIT_CODES`). A pipe closed by the reader
    (``| head``) ends the command quietly with 141, as a process killed by SIGPIPE."""
    try:
        with warnings.catch_warnings():
            warnings.showwarning = show_warning
            code = _run(list(sys.argv[1:] if argv is None else argv))
        sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's exit
        return code
    except BrokenPipeError:
        _silence_stdout()
        return EXIT_BROKEN_PIPE


def show_warning(message: Warning | str, category: type[Warning], filename: str,
                 lineno: int, file: TextIO | None = None, line: str | None = None) -> None:
    """A warning during a command as one line on stderr, ``stlmission: warning: ...``
    (Python's form names our source file and line and repeats the source line)."""
    text = str(message)
    print(text if text.startswith("stlmission: ") else f"stlmission: warning: {text}",
          file=file or sys.stderr)


# a file with hundreds of errors shows the first screenful, not a wall of text
MAX_PRINTED_ERRORS = 20


def _run(argv: list[str]) -> int:
    command = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(command)
    try:
        args = parser.parse_args(argv)
    except SystemExit as stop:  # --help, --version (0) and argparse's usage errors (2)
        return stop.code if isinstance(stop.code, int) else EXIT_BAD_INPUT
    if not hasattr(args, "run"):
        parser.print_help()
        return EXIT_BAD_INPUT
    try:
        check_mission_file(getattr(args, "mission", None))
        return int(args.run(args) or 0)
    except MissionError as error:
        errors = error.errors if isinstance(error, MissionErrors) else [error]
        # a bad --set value is reported at every use of the param: print each error once
        texts = list(dict.fromkeys(render_error(each) for each in errors))
        for text in texts[:MAX_PRINTED_ERRORS]:
            print(text, file=sys.stderr)
        if len(texts) > MAX_PRINTED_ERRORS:
            print(f"stlmission: {len(texts) - MAX_PRINTED_ERRORS} more errors not shown "
                  f"(fix the first {MAX_PRINTED_ERRORS} and run again)", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("stlmission: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        raise
    except Exception as error:
        if isinstance(error, (UsageError, *project_errors())):
            print(f"stlmission: error: {one_line(error)}", file=sys.stderr)
            return EXIT_BAD_INPUT
        if isinstance(error, OSError) and error.filename is not None:
            # a file named on the command line that cannot be read, or an output that
            # cannot be written: the user's to fix
            print(f"stlmission: error: {error.filename}: {error.strerror or error}",
                  file=sys.stderr)
            return EXIT_BAD_INPUT
        if os.environ.get("STLMISSION_DEBUG") == "1":
            raise
        print(f"stlmission: internal error: {type(error).__name__}: {one_line(error)} "
              "(please report; rerun with STLMISSION_DEBUG=1 for the traceback)",
              file=sys.stderr)
        return EXIT_INTERNAL_ERROR


def check_mission_file(path: Path | None) -> None:
    """A mission argument that exists is a regular file: a device or FIFO (/dev/zero)
    would be read forever. (A missing one is reported by the reader.)"""
    if path is not None and path.exists() and not path.is_file():
        reason = "is a directory" if path.is_dir() else "is not a regular file"
        raise UsageError(f"{path}: {reason}; a mission is a .stl file")


def project_errors() -> tuple[type[Exception], ...]:
    """The bad-input error classes of the modules this command has loaded (an error class
    whose module was never imported cannot have been raised: looking them up in
    `sys.modules` keeps `check` from importing CasADi or the runtime)."""
    classes: list[type[Exception]] = []
    for module, names in PROJECT_ERRORS.items():
        loaded = sys.modules.get(module)
        classes += [getattr(loaded, name) for name in names if hasattr(loaded, name)]
    return tuple(classes)


def one_line(error: BaseException) -> str:
    """An error's message on one line (its first; the class name when it has none), with
    control characters escaped (a terminal escape in a file name is shown, not run)."""
    lines = str(error).strip().splitlines()
    line = lines[0] if lines else type(error).__name__
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in line)


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so the interpreter's final flush into the closed pipe
    raises nothing (the Python documentation's recipe for SIGPIPE)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (AttributeError, OSError, ValueError):  # stdout is no file (pytest, StringIO)
        pass


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser with ``command``'s subcommand, or with all of them."""
    parser = argparse.ArgumentParser(
        prog="stlmission",
        description="Plan, verify and stress-test STL missions for aerial robots.",
        epilog=EXIT_CODES, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"stlmission {__version__}")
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
    long line is cut to ``SHOWN_LINE`` characters around the caret (with ``...``). An
    error about no place in a text (a ``--set`` naming no param, a mission file that
    cannot be read) is one line ``stlmission: error: message``, as every other bad input."""
    text = _printable(str(error))
    span = error.span
    if span is None:
        return f"stlmission: {text}"
    try:
        raw = Path(span.file).read_bytes()
    except OSError:
        return text
    # the file may not be UTF-8 (that is the error): show what can be shown
    lines = source_lines(raw.decode("utf-8", errors="replace").removeprefix("\ufeff"))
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
    command = subparsers.add_parser(name, help=help, epilog=EXIT_CODES,
                                    formatter_class=argparse.RawDescriptionHelpFormatter)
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
