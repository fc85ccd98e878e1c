"""examples/ run on the small real library: the Python API page's script does what it says."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"example_{name}", ROOT / "examples" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_use_library_opens_queries_plots_exports_and_walks(real_library, tmp_path, capsys):
    pytest.importorskip("matplotlib")
    rep = _load("use_library").main([str(real_library), "--out", str(tmp_path), "--strides", "2"])
    assert [s[0] for s in rep["sources"]] == ["flat-speed0.500", "flat-speed0.550"]
    png = Path(rep["plot"])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    from gaitlib.library.export import FORMATS, SUFFIXES

    files = {f: Path(p) for f, p in zip(FORMATS, rep["exports"])}
    assert all(p.name == f"blend{SUFFIXES[f]}" and p.stat().st_size > 0 for f, p in files.items())
    files = {SUFFIXES[f]: p for f, p in files.items()}
    assert len(json.loads(files[".json"].read_text())["joint_trajectory"]["points"]) == rep["samples"]
    with np.load(files[".npz"]) as z:
        assert len(z["t"]) == rep["samples"] and float(z["rate_hz"]) == 1000.0  # the blend sampled at 1 kHz
    walk = rep["walk"]
    assert set(walk) == {"walked", "strides_completed", "failure_reason", "distance_m"}
    assert walk["walked"] and walk["strides_completed"] == 2, walk
    printed = capsys.readouterr().out
    assert "blend of" in printed and "certificate: passed=False" in printed  # the test library is not certified
