"""A library's provenance: the root attributes of a library built now (``provenance``: time,
package versions, git commit and dirty flag), and their checks (``dirty_str``).  The writer
(``library/writer.py``) stores them; SCHEMA.md says what each one is."""

from __future__ import annotations

import datetime as _dt
import hashlib
import os
import platform
import subprocess
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["DEFAULT_PACKAGES", "dirty_str", "now", "provenance"]

DEFAULT_PACKAGES = ("gaitlib", "numpy", "h5py", "drake", "casadi", "scipy")


def now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def dirty_str(x: Any) -> str:
    if isinstance(x, (bool, np.bool_)):
        return "true" if x else "false"
    x = str(x)
    if x not in ("true", "false", "unknown"):
        raise ValueError(f"git_dirty = {x!r} must be 'true', 'false' or 'unknown' (or a bool)")
    return x


def _git(repo: Path, *args: str) -> str | None:
    env = dict(os.environ, GIT_OPTIONAL_LOCKS="0")  # read-only: never take the index lock
    try:
        r = subprocess.run(["git", "-C", str(repo), *args], capture_output=True, text=True, timeout=10, env=env,
                           check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout if r.returncode == 0 else None


def _version(pkg: str) -> str | None:
    from importlib import metadata

    try:
        return metadata.version(pkg)
    except metadata.PackageNotFoundError:
        return None


def provenance(
    robot_urdf: str = "",
    sweep: str = "",
    *,
    generator_version: str | None = None,
    repo: str | os.PathLike | None = "auto",
    packages: Iterable[str] = DEFAULT_PACKAGES,
) -> dict[str, Any]:
    """The root attributes of a library built now (all but ``schema_version``).

    ``repo``: the source tree to ask git about (``"auto"``: the tree this package sits
    in; ``None``: do not run git).  Git commit and dirty flag are "unknown" when git or
    the repository is unavailable.  Packages that are not installed are left out.
    """
    commit, dirty = "unknown", "unknown"
    if repo is not None:
        path = Path(__file__).resolve().parent.parent if repo == "auto" else Path(repo)
        head = _git(path, "rev-parse", "HEAD")
        if head and head.strip():
            commit = head.strip()
            status = _git(path, "status", "--porcelain")
            dirty = "unknown" if status is None else ("true" if status.strip() else "false")
    versions = {"python": platform.python_version()}
    for p in packages:
        v = _version(p)
        if v is not None:
            versions[p] = v
    return {
        "created": now(),
        "generator_version": generator_version or _version("gaitlib") or "unknown",
        "git_commit": commit,
        "git_dirty": dirty,
        "library_versions": versions,
        "robot_urdf": robot_urdf,
        "robot_urdf_sha256": hashlib.sha256(robot_urdf.encode()).hexdigest(),
        "sweep": sweep,
    }
