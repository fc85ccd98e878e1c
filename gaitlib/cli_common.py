"""What every ``gaitlib`` subcommand shares: exit codes, the extras, the usage error, option helpers."""

from __future__ import annotations

from pathlib import Path

from gaitlib.generator.families import Axis, Param

EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130  # a build stopped by Ctrl-C or SIGTERM (it wrote LIB.partial.h5)
# The optional dependencies by top-level module, and the pyproject extra that installs each:
# a command that meets one missing says which extra to install (exit 2).
EXTRAS = {"pydrake": "solve", "casadi": "solve", "tqdm": "solve", "matplotlib": "solve",
          "fastapi": "server", "uvicorn": "server", "viser": "server", "orjson": "server", "starlette": "server",
          "yourdfpy": "server", "dask": "dask", "distributed": "dask"}

class UsageError(Exception):
    """Bad command-line input; the message names the option and the valid values."""


def writable_path(opt: str, path: str) -> Path:
    """``path`` for an output option: its folder made if missing, and proven writable by creating a
    file there (a UsageError naming ``opt`` and why otherwise, before any work)."""
    from gaitlib.library.writer import output_problem

    problem = output_problem(path, opt)
    if problem is not None:
        raise UsageError(problem)
    return Path(path)


def _dest(p: Axis | Param) -> str:
    """The argparse attribute of a family parameter's option (``--pile-length``: ``pile_length``)."""
    return p.option.lstrip("-").replace("-", "_")


def _open_library(path: str):
    from gaitlib.library.reader import Library, LibraryError

    p = Path(path)
    if not p.is_file():
        raise UsageError(f"LIB {path!r} does not exist or is not a file")
    try:
        return Library(p)
    except LibraryError as e:
        raise UsageError(f"LIB {path!r}: {e}") from None


def _jsonable(x):
    try:
        return float(x)
    except (TypeError, ValueError):
        return str(x)


def _human(summary: dict) -> str:
    lines = [f"{k:>28}: {v}" for k, v in summary.items()]
    return "\n".join(lines)
