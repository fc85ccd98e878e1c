"""Cell certificates (issue 16 item 3): cells, check points, storage under the digests, answers."""

from __future__ import annotations

import json
import shutil

import h5py
import pytest
from gaitlib.library.certificates import Certificate, answer_certificate, cell_corners, cells, check_points


def test_cells_corners_and_check_points():
    assert cells([3, 2]) == [(0, 0), (1, 0)]
    assert cells([1, 4]) == [(0, 0), (0, 1), (0, 2)]  # an axis of one value is not divided
    assert cell_corners((1, 0), [3, 2]) == [(1, 0), (1, 1), (2, 0), (2, 1)]
    assert cell_corners((0, 2), [1, 4]) == [(0, 2), (0, 3)]
    pts = dict(check_points((0, 0), [[0.0, 0.02], [0.3, 0.4]]))
    assert pts["centre"] == pytest.approx([0.01, 0.35])
    assert pts["edge 0=lo"] == pytest.approx([0.0, 0.35]) and pts["edge 1=hi"] == pytest.approx([0.01, 0.4])
    assert len(pts) == 5
    assert list(dict(check_points((1,), [[0.3, 0.4, 0.5]]))) == ["centre"]  # 1 divided axis: no edges


def test_answer_certificate_is_the_worst_cell_a_point_touches():
    values, tols = [[0.0, 0.02, 0.04], [0.3, 0.4]], [1e-9, 1e-9]
    stored = {(0, 0): Certificate(kind="cell", passed=True, cell=(0, 0)),
              (1, 0): Certificate(kind="cell", passed=False, cell=(1, 0), failures=("centre: residual 8e-3 > 5e-3",))}
    inside = answer_certificate(stored, [0.01, 0.33], values, tols)
    assert inside.passed and inside.cells == ((0, 0),)
    edge = answer_certificate(stored, [0.02, 0.33], values, tols)  # on the face between the two cells
    assert not edge.passed and edge.cells == ((0, 0), (1, 0)) and "residual" in edge.failures[0]
    assert not answer_certificate(stored, [0.03, 0.33], values, tols).passed
    grid = answer_certificate(stored, [0.02, 0.3], values, tols, grid_gait=(True, ""))
    assert grid.passed and grid.kind == "gait"  # a grid point: its own gait
    fell = answer_certificate(stored, [0.02, 0.3], values, tols, grid_gait=(False, "fell: a foot slipped"))
    assert not fell.passed and fell.failures == ("fell: a foot slipped",)
    none = answer_certificate(None, [0.01, 0.33], values, tols)
    assert not none.passed and "not certified" in none.failures[0]
    missing = answer_certificate({}, [0.01, 0.33], values, tols)
    assert not missing.passed and "no certificate" in missing.failures[0]


def test_certificates_stored_under_the_index_digest(real_library, tmp_path):
    from gaitlib.library.certificates import to_json
    from gaitlib.library.reader import IntegrityError, Library
    from gaitlib.library.writer import rewrite_with_certificates

    lib_path = tmp_path / "lib.h5"
    shutil.copy(real_library, lib_path)
    with Library(lib_path) as lib:
        assert lib.certificates("flat") is None and lib.certified("flat") is None
        before = {i.gait_id: lib.get(i.gait_id).samples.q.copy() for i in lib.list(status="solved")}
        created = lib.provenance["created"]
    cert = Certificate(kind="cell", passed=False, cell=(0,), failures=("centre {'speed': 0.525}: fell",),
                       checks=({"label": "centre", "point": {"speed": 0.525}, "passed": True, "worst": {}},),
                       walked=False, walk_reason="fell")
    rewrite_with_certificates(lib_path, {"flat": (to_json([cert]), '{"strides": 10}')})
    with Library(lib_path) as lib:
        report = lib.verify()
        assert report["intact"] and report["verifiable"] and report["gaits"] == 3, report
        assert lib.certificates("flat") == {(0,): cert}
        assert lib.certified("flat") == {"strides": 10} and lib.certificates("stairs") is None
        assert lib.provenance["created"] == created
        for gid, q in before.items():
            assert (lib.get(gid).samples.q == q).all()
    with h5py.File(lib_path, "r+") as f:  # a certificate flipped to "passed" behind the digests' back
        a = f["families/flat"].attrs
        a["certificates"] = str(a["certificates"]).replace('"passed":false', '"passed":true')
    with pytest.raises(IntegrityError, match="index digest"):
        Library(lib_path)


def test_the_answer_of_a_library_point(real_library):
    from gaitlib.library.certificates import of_answer
    from gaitlib.library.reader import Library

    with Library(real_library) as lib:
        on = of_answer(lib, "flat", {"speed": 0.5})
        assert on.kind == "gait" and on.passed  # the 0.50 gait walked (the fixture asserts it)
        failed = of_answer(lib, "stairs", {"rise": 0.03, "speed": 0.5})
        info = lib.at("stairs", (0, 0))
        assert failed.kind == "gait" and not failed.passed and failed.failures == (info.why_unusable,)
        assert info.why_unusable.startswith(info.status + ":")
        between = of_answer(lib, "flat", {"speed": 0.52})
        assert between.kind == "answer" and not between.passed and "not certified" in between.failures[0]


def test_certify_a_real_library_end_to_end(real_library, tmp_path):
    """gaitlib certify on the real library: each cell judged by generator.blend_check and walked; the
    stairs cell (its one gait failed) fails naming that corner; the certificates reach the answers."""
    from gaitlib.generator.blend_check import THRESHOLDS
    from gaitlib.library.interpolate import CellNotCertified, query
    from gaitlib.library.reader import Library

    path = tmp_path / "lib.h5"
    shutil.copy(real_library, path)
    r = _cli("certify", str(path), "--strides", "3", "--json")
    assert r.returncode in (0, 1), r.stderr
    rep = json.loads(r.stdout)
    assert rep["cells"] == 2 and {f: v["cells"] for f, v in rep["families"].items()} == {"flat": 1, "stairs": 1}
    assert r.returncode == (0 if rep["passed"] == rep["cells"] else 1) and rep["passed"] <= 1  # stairs fails
    (stairs_fail,) = rep["families"]["stairs"]["failed"]
    assert "stairs-rise+0.030-speed0.500 is not usable" in stairs_fail["failures"][0]
    with Library(path) as lib:
        assert lib.verify()["intact"]
        flat = lib.certificates("flat")[(0,)]
        (centre,) = flat.checks
        assert centre["label"] == "centre" and centre["point"] == {"speed": pytest.approx(0.525)}
        assert set(centre["worst"]) == set(THRESHOLDS) and isinstance(flat.walked, bool)
        assert flat.passed == (not flat.failures) == (centre["passed"] and flat.walked)
        assert lib.certified("flat")["strides"] == 3
        b = query(lib, "flat", {}, 0.52, allow_uncertified=True)
        assert b.certificate.passed == flat.passed and b.certificate.cells == ((0,),)
        if not flat.passed:
            with pytest.raises(CellNotCertified, match="cell \\[0\\]"):
                query(lib, "flat", {}, 0.52)


def _cli(*args):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "gaitlib", *args], capture_output=True, text=True, timeout=900)
