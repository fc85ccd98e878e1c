"""The family registry: one definition per terrain family, stdlib-only, ids and rules as the sweep had them."""

from __future__ import annotations

import subprocess
import sys

import pytest
from gaitlib.generator.families import (
    FAMILIES,
    FamilyError,
    axis_units,
    family,
    family_of,
    names,
    terrain_axes,
    terrain_classes,
)
from gaitlib.generator.terrain import KINDS, Flat, Piles, Stairs


def test_names_match_terrain_kinds():
    assert names() == ["flat", "stairs", "piles"]
    for name, fam in FAMILIES.items():
        assert fam.name == name and KINDS[name] is fam.terrain
        assert family_of(fam.terrain_at(fam.seed)) is fam
    assert terrain_classes() == (Flat, Stairs, Piles)


def test_unknown_family_lists_valid_names():
    with pytest.raises(FamilyError, match=r"unknown family 'hills'; valid: \['flat', 'piles', 'stairs'\]"):
        family("hills")


def test_axes_seed_and_units():
    assert [a.name for a in family("flat").axes] == ["speed"]
    assert [a.name for a in family("stairs").axes] == ["rise", "speed"]
    assert family("stairs").seed == {"rise": 0.03, "speed": 0.5}
    assert family("piles").seed == {"gap": 0.11, "speed": 0.5}
    assert family("stairs").axis.range == (-0.15, 0.15) and family("piles").axis.range == (0.0, 0.5)
    assert (family("stairs").fixed.name, family("stairs").fixed.default) == ("run", 0.22)
    assert (family("piles").fixed.name, family("piles").fixed.default) == ("length", 0.25)
    assert family("flat").speed.range == (0.05, 2.0)
    assert axis_units() == {"speed": "m/s", "rise": "m", "gap": "m"}
    assert sorted(terrain_axes()) == ["gap", "rise"]
    assert family("piles").speed_mode == "min" and family("stairs").speed_mode == "equal"


def test_gait_ids_terrain_duration_regime():
    st, pi, fl = family("stairs"), family("piles"), family("flat")
    assert st.gait_id({"rise": 0.03, "speed": 0.5}) == "stairs-rise+0.030-speed0.500"
    assert st.gait_id({"rise": -0.02, "speed": 0.55}) == "stairs-rise-0.020-speed0.550"
    assert pi.gait_id({"gap": 0.11, "speed": 0.5}) == "piles-gap0.110-speed0.500"
    assert fl.gait_id({"speed": 0.5}) == "flat-speed0.500"
    assert st.terrain_at({"rise": 0.03, "speed": 0.5}, 0.3) == Stairs(rise=0.03, run=0.3)
    assert pi.terrain_at({"gap": 0.11, "speed": 0.5}) == Piles(length=0.25, gap=0.11)
    assert st.grid_of(Stairs(rise=0.0, run=0.22), 0.6) == {"rise": 0.0, "speed": 0.6}
    assert fl.duration({"speed": 0.5}) is None
    assert st.duration({"rise": 0.03, "speed": 0.5}) == (0.6, 1.0)  # the paper's stairs case
    assert st.duration({"rise": 0.03, "speed": 0.2}, 0.22) == (0.6, min(5.0, 1.1 * 2 * 0.22 / 0.2))
    assert pi.duration({"gap": 0.11, "speed": 0.5}) == (0.6, 1.2)
    assert [st.regime({"rise": r, "speed": 0.5}) for r in (0.02, 0.0, -0.02)] == [
        ("stairs", 1), ("stairs", 0), ("stairs", -1)]
    assert pi.regime({"gap": 0.1, "speed": 0.5}) == ("piles", 0)
    assert family("stairs").to_dict()["axes"][0]["unit"] == "m"


def test_importable_without_drake_or_casadi():
    code = ("import sys; import gaitlib.generator.families; "
            "bad = [m for m in ('pydrake', 'casadi', 'h5py', 'numpy') if m in sys.modules]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_experiments_are_the_papers_cases():
    """``generator.spec.EXPERIMENTS``, built from the registry, are the specs spelled out before it."""
    from gaitlib.generator.spec import EXPERIMENTS, GaitSpec

    assert EXPERIMENTS == {
        "flat": GaitSpec(),
        "stairs": GaitSpec(terrain=Stairs(rise=0.03, run=0.22), duration=(0.6, 1.0)),
        "stairs_down": GaitSpec(terrain=Stairs(rise=-0.03, run=0.22), duration=(0.6, 1.0)),
        "piles": GaitSpec(terrain=Piles(length=0.25, gap=0.11), speed_mode="min", duration=(0.6, 1.2)),
    }
    assert list(EXPERIMENTS) == ["flat", "stairs", "stairs_down", "piles"]


def test_family_names_are_spelled_in_the_registry_only():
    """In generator/ and gaitlib/ the family names are string literals only in the registry
    (and as terrain kinds in terrain.py)."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    allowed = {root / "generator" / "families.py", root / "generator" / "terrain.py"}
    hits = []
    for path in sorted((root / "generator").rglob("*.py")) + sorted((root / "gaitlib").rglob("*.py")):
        if path in allowed:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Constant) and node.value in FAMILIES:
                hits.append(f"{path.relative_to(root)}:{node.lineno}: {node.value!r}")
    assert not hits, hits
