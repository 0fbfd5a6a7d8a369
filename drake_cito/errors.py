"""The two kinds of error the command line tells apart from a bug.

InputError: bad input found by validation (a field, a file, a directory, a scene that
cannot be built); the CLI prints it as one line and exits with 2. RunError: a run that
ended without its result though nothing was wrong with the input or the code (cases of a
reproduction that failed); one line, exit 1. Anything else is an internal error: the CLI
writes the traceback to log_path() and exits with 1. A stage of a solve that raises is
recorded and the solve goes on; its traceback goes to error.log in the result directory.
"""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path


class InputError(ValueError):
    """Bad input, found by validation; the message names the field, file or argument."""


class RunError(RuntimeError):
    """A run that ended without its result (not bad input, not a bug)."""


@contextmanager
def checking_input():
    """Any ValueError raised inside (by a loader or validator of user input) is an InputError.

    Wrap only the reading and checking of what the user gave, never the computation: a
    ValueError from the computation is a bug and must not pose as bad input.
    """
    try:
        yield
    except InputError:
        raise
    except ValueError as e:
        raise InputError(str(e)) from e


@contextmanager
def script_input(prog: str):
    """``checking_input`` for a script's main: bad input is one line on stderr,
    "prog: error: ...", and exit 2 (SystemExit), as the CLI does it."""
    import sys

    try:
        with checking_input():
            yield
    except InputError as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        raise SystemExit(2) from None


def script_parser(prog: str, description: str):
    """An argparse parser for a script whose argument errors are one line on stderr,
    "prog: error: ...", and exit 2 (argparse's own error prints the usage first)."""
    import argparse
    import sys

    class _Parser(argparse.ArgumentParser):
        def error(self, message):
            print(f"{prog}: error: {message}", file=sys.stderr)
            raise SystemExit(2)

    return _Parser(prog=prog, description=description)


def log_path() -> Path:
    """Where an internal error's traceback goes: $XDG_STATE_HOME/drake-cito/error.log
    (~/.local/state/drake-cito/error.log when XDG_STATE_HOME is unset)."""
    import os

    state = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(state) / "drake-cito" / "error.log"


def log_internal_error(argv, error: BaseException) -> str:
    """Appends the command and its traceback to log_path(); where it went, for the user."""
    return write_traceback(log_path(), f"drake-cito {' '.join(argv)}", error)


def write_traceback(path: Path, heading: str, error: BaseException) -> str:
    """Appends a time-stamped heading and the traceback of `error` to the file `path` (its
    folder made if need be); returns where it went, for the user's one line: the path, or
    "stderr (...)" when it could not be written (the caller prints the traceback)."""
    import time
    import traceback

    try:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "a") as f:
            f.write(f"--- {time.strftime('%Y-%m-%dT%H:%M:%S%z')} {heading}\n")
            f.write("".join(traceback.format_exception(error)))
        return str(path)
    except OSError:
        return "stderr (the log could not be written)"
