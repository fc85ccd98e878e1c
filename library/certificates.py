"""Cell certificates (issue 16): what a library promises about the answers between its grid points.

A family's grid divides into cells: per axis the interval between two neighbouring values (an
axis with one value is not divided).  After a build, ``generator.certify`` checks the blend at
several interior points of each cell (its centre, and the middles of its edges when the cell
has two or more divided axes) with the independent dense check, and walks the blend at the
centre in the closed-loop simulation; the outcome is the cell's ``Certificate``.

Stored as the JSON attribute ``certificates`` of ``/families/<family>`` (a list of the cells'
``to_dict()``), with ``certified`` (JSON: the judge's thresholds, strides, controller, when) so
the index digest of schema v2 covers them (``library.integrity``).  A library without them is
not certified: every answer between grid points is then uncertified.

``answer_certificate`` gives the certificate of a query point: a grid point is judged by its own
gait (usable: its check passed and it walked); a point on a cell's face by the worse of the
cells it bounds; an interior point by its cell.  Imports only numpy and the standard library.
"""

from __future__ import annotations

import itertools
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

__all__ = ["CERTIFICATES_ATTR", "CERTIFIED_ATTR", "CellKey", "Certificate", "answer_certificate", "cell_corners",
           "cell_key", "cells",
           "check_points", "from_json", "to_json"]

CERTIFICATES_ATTR = "certificates"  # on /families/<family>: JSON list of Certificate.to_dict()
CERTIFIED_ATTR = "certified"  # on /families/<family>: JSON {thresholds, strides, controller, created, ...}


@dataclass(frozen=True)
class Certificate:
    """One cell's certificate, or a grid point's (``kind`` "gait"), or an answer's (``kind`` "answer").

    ``cell`` is the lower corner's index per axis; ``passed`` whether every check point passed and
    the centre walked; ``failures`` says what failed where (empty when passed); ``checks`` holds
    each check point with its worst figures; ``walked``/``walk_reason`` the centre's simulation."""

    kind: str  # "cell", "gait" or "answer" (the worse of the cells a point bounds)
    passed: bool
    cell: tuple[int, ...] = ()
    failures: tuple[str, ...] = ()
    checks: tuple[dict, ...] = ()
    walked: bool | None = None
    walk_reason: str = ""
    cells: tuple[tuple[int, ...], ...] = field(default=())  # an answer's: the cells it was judged by

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"kind": self.kind, "passed": self.passed, "failures": list(self.failures)}
        if self.kind == "cell":
            d.update(cell=list(self.cell), checks=list(self.checks), walked=self.walked, walk_reason=self.walk_reason)
        if self.kind == "answer":
            d["cells"] = [list(c) for c in self.cells]
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Certificate:
        return cls(kind=str(d["kind"]), passed=bool(d["passed"]), cell=tuple(int(i) for i in d.get("cell", ())),
                   failures=tuple(str(f) for f in d.get("failures", ())), checks=tuple(d.get("checks", ())),
                   walked=d.get("walked"), walk_reason=str(d.get("walk_reason", "")),
                   cells=tuple(tuple(int(i) for i in c) for c in d.get("cells", ())))


def to_json(certs: Sequence[Certificate]) -> str:
    return json.dumps([c.to_dict() for c in certs], sort_keys=True, separators=(",", ":"))


def from_json(text: str) -> dict[tuple[int, ...], Certificate]:
    """The stored certificates of a family by cell (ValueError when malformed)."""
    try:
        out = {}
        for d in json.loads(text):
            c = Certificate.from_dict(d)
            out[c.cell] = c
        return out
    except (TypeError, KeyError, ValueError, AttributeError) as e:
        raise ValueError(f"malformed certificates: {e}") from None


def cells(sizes: Sequence[int]) -> list[tuple[int, ...]]:
    """Every cell of a grid with ``sizes`` values per axis (lower corner indices; an axis with
    one value is not divided: its index is 0)."""
    return list(itertools.product(*[range(max(n - 1, 1)) for n in sizes]))


CellKey = tuple[tuple[float, float], ...]


def cell_key(cell: Sequence[int], values: Sequence[Sequence[float]]) -> CellKey:
    """A cell by its corner values per axis ((lo, hi); an undivided axis (v, v)): unchanged when
    refinement inserts grid values elsewhere and shifts the cells' indices."""
    return tuple((float(v[i]), float(v[i + 1] if len(v) > 1 else v[i])) for v, i in zip(values, cell))


def cell_corners(cell: Sequence[int], sizes: Sequence[int]) -> list[tuple[int, ...]]:
    """The grid points (axis indices) at the corners of ``cell``."""
    return list(itertools.product(*[(i,) if n == 1 else (i, i + 1) for i, n in zip(cell, sizes)]))


def check_points(cell: Sequence[int], values: Sequence[Sequence[float]]) -> list[tuple[str, list[float]]]:
    """The interior points a cell is checked at: ("centre", point) and, when two or more axes are
    divided, ("edge a=lo|hi", point) at the middle of every face where one divided axis sits on
    a grid value (a face of one divided axis alone is a grid point: its gait's own)."""
    lo = [v[i] for v, i in zip(values, cell)]
    hi = [v[i + 1] if len(v) > 1 else v[i] for v, i in zip(values, cell)]
    mid = [(a + b) / 2 for a, b in zip(lo, hi)]
    out = [("centre", mid)]
    divided = [k for k, v in enumerate(values) if len(v) > 1]
    if len(divided) >= 2:
        for k in divided:
            for side, val in (("lo", lo[k]), ("hi", hi[k])):
                p = list(mid)
                p[k] = val
                out.append((f"edge {k}={side}", p))
    return out


def _cells_of(point: Sequence[float], values: Sequence[Sequence[float]], tols: Sequence[float]) -> list[tuple[int, ...]]:
    """The cells a point lies in or on (several when it sits on grid values of divided axes)."""
    per_axis = []
    for x, v, tol in zip(point, values, tols):
        n = len(v)
        on = [i for i, g in enumerate(v) if abs(g - x) <= tol]
        if n == 1:
            per_axis.append([0])
        elif on:
            per_axis.append([j for j in (on[0] - 1, on[0]) if 0 <= j <= n - 2])
        else:
            j = max(0, min(n - 2, sum(1 for g in v if g < x) - 1))
            per_axis.append([j])
    return list(itertools.product(*per_axis))


def answer_certificate(stored: Mapping[tuple[int, ...], Certificate] | None, point: Sequence[float],
                       values: Sequence[Sequence[float]], tols: Sequence[float],
                       grid_gait: tuple[bool, str] | None = None) -> Certificate:
    """The certificate of an answer at ``point`` (axis values in the family's axis order).

    ``grid_gait``: (usable, why not) of the gait when the point is a grid point; it is judged by
    that alone.  Else the worse of the cells the point lies in or on; a library without
    certificates (``stored`` None) or a cell without one fails, saying so."""
    if grid_gait is not None:
        usable, why = grid_gait
        return Certificate(kind="gait", passed=bool(usable), failures=() if usable else (why,))
    cs = _cells_of(point, values, tols)
    if stored is None:
        return Certificate(kind="answer", passed=False, cells=tuple(cs),
                           failures=("the library is not certified (no cell certificates: gaitlib certify LIB.h5)",))
    failures: list[str] = []
    for c in cs:
        cert = stored.get(c)
        if cert is None:
            failures.append(f"cell {list(c)} has no certificate")
        elif not cert.passed:
            failures += [f"cell {list(c)}: {f}" for f in cert.failures] or [f"cell {list(c)} failed"]
    return Certificate(kind="answer", passed=not failures, cells=tuple(cs), failures=tuple(failures))


def of_answer(library: Any, family: str, point: Mapping[str, float]) -> Certificate:
    """The certificate of an answer of ``library`` (a ``library.reader.Library``) at ``point``
    ({axis: value}) in ``family``: ``answer_certificate`` with the family's stored certificates,
    or the grid point's gait when the point is one."""
    axes = library.axes(family)
    idx = [a.index_of(point[a.name]) for a in axes]
    grid_gait = None
    if all(i is not None for i in idx):
        info = library.at(family, tuple(idx))
        grid_gait = (False, "no gait is stored at this grid point") if info is None else (info.usable,
                                                                                       info.why_unusable)
    return answer_certificate(library.certificates(family), [point[a.name] for a in axes],
                              [a.values for a in axes], [a.tol for a in axes], grid_gait)
