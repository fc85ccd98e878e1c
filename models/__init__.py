"""Robot descriptions: the planar biped's URDF and its non-URDF parameters."""

from __future__ import annotations

import hashlib
import tomllib
from pathlib import Path

MODELS_DIR = Path(__file__).resolve().parent
ROBOTS = {"planar_biped": MODELS_DIR / "biped.toml"}


def robot_config(name: str = "planar_biped") -> dict:
    """The robot's parameter table (``models/<name>.toml``) with the URDF text and hash added."""
    if name not in ROBOTS:
        raise KeyError(f"unknown robot {name!r}; valid robots: {sorted(ROBOTS)}")
    cfg = tomllib.loads(ROBOTS[name].read_text())
    urdf_path = MODELS_DIR / cfg["urdf"]
    cfg["urdf_path"] = str(urdf_path)
    cfg["urdf_text"] = urdf_path.read_text()
    cfg["urdf_sha256"] = hashlib.sha256(cfg["urdf_text"].encode()).hexdigest()
    return cfg
