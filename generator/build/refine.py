"""Adaptive refinement (issue 16 item 4): a failed cell's midpoint added as a grid value.

After the grid is solved and certified, every cell whose certificate failed on its blends (a
check point or the centre's walk; not a cell failed only by an unusable corner: refinement
cannot mend a corner) proposes one split: the midpoint of one of its divided axes, added as an
ordinary grid value of its family (a full row of gaits along the other axes).  Which axis
(``split_axis``): the one whose blends fared worse at the cell's edge midpoints, i.e. the axis
along which the failing (or worst) edge checks vary; with one divided axis, that axis; with no
edge figures (the centre could not be blended), the widest axis relative to its span.  Splits
are taken worst cell first (``severity``: the largest figure over its threshold) while the
gaits they add fit the budget (the sweep's ``refine_budget`` times the grid's gaits).  The new
points are solved by continuation like any other, the cells re-certified (the unchanged ones
keep their certificates), and again, until every cell passes, nothing fits the budget or no
cell can be split (its half would be narrower than ``MIN_WIDTH``).

A split must pay (``stalled``): a blend's residual is second order in its corners' differences,
so halving a cell should leave about a quarter of its excess; a half whose severity is still
above ``CONVERGE`` times its parent's (the cell it was split from, certified in an earlier
round) is not split again.  There the gaits themselves change too much between neighbours
(on the s15 nightly's stairs: the level gait and the 1 cm stair differ by 0.4 rad at the hip),
and the budget goes to cells that converge.

State, in the build's checkpoint folder (atomic, fsynced writes): ``refine.json`` (the values
added per family and axis, the rounds) and ``certificates.json`` (every cell certified so far,
keyed by its corner values), so a killed build resumes its refinement where it stopped.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gaitlib.generator.build.checkpoints import write_synced
from gaitlib.generator.build.definition import Sweep, SweepError
from gaitlib.library.certificates import CellKey, Certificate, cell_key

REFINE_FILE = "refine.json"
CERTS_FILE = "certificates.json"
MIN_WIDTH = 1e-6  # a cell narrower than twice this along an axis is not split along it
CONVERGE = 0.6  # a half still this severe against its parent is not split again (``stalled``)
_CORNER_PREFIX = "corner "

@dataclass
class RefineState:
    """What refinement has done so far: the values added ({family: {axis: [values]}}), the rounds,
    and the certificates of every cell certified ({family: {CellKey: Certificate}})."""

    added: dict[str, dict[str, list[float]]] = field(default_factory=dict)
    rounds: int = 0
    certs: dict[str, dict[CellKey, Certificate]] = field(default_factory=dict)

    @classmethod
    def load(cls, pdir: Path) -> RefineState:
        st = cls()
        try:
            if (pdir / REFINE_FILE).exists():
                d = json.loads((pdir / REFINE_FILE).read_text(encoding="utf-8"))
                st.added = {f: {a: [float(v) for v in vs] for a, vs in axes.items()} for f, axes in d["added"].items()}
                st.rounds = int(d["rounds"])
            if (pdir / CERTS_FILE).exists():
                d = json.loads((pdir / CERTS_FILE).read_text(encoding="utf-8"))
                st.certs = {f: {tuple(tuple(map(float, lh)) for lh in e["key"]): Certificate.from_dict(e["cert"])
                                for e in entries} for f, entries in d.items()}
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as e:
            raise SweepError(f"{pdir} holds an unreadable refinement state ({e}); delete {pdir} to start afresh") \
                from None
        return st

    def save_added(self, pdir: Path) -> None:
        write_synced(pdir / REFINE_FILE, json.dumps({"added": self.added, "rounds": self.rounds}, sort_keys=True))

    def save_certs(self, pdir: Path) -> None:
        d = {f: [{"key": [list(lh) for lh in k], "cert": c.to_dict()} for k, c in cs.items()]
             for f, cs in self.certs.items()}
        write_synced(pdir / CERTS_FILE, json.dumps(d, sort_keys=True))

    def gaits_added(self, sweep: Sweep) -> int:
        return len(sweep.with_refined(self.added).points()) - len(sweep.points())


def budget_gaits(sweep: Sweep) -> int:
    """The gaits refinement may add: ``refine_budget`` times the grid's gaits, rounded down."""
    return int(math.floor(sweep.refine_budget * len(sweep.points()) + 1e-9))


# ------------------------------------------------------------------ choosing splits
def _limit(name: str) -> tuple[float, str]:
    from gaitlib.generator.blend_check import THRESHOLDS  # the dense judge's limits

    return THRESHOLDS.get(name, (math.inf, "max"))


def _ratio(figures: Mapping[str, Any]) -> float:
    """The worst figure of a check relative to its threshold (>1: failed)."""
    worst = 0.0
    for name, w in figures.items():
        limit, _ = _limit(name)
        value = w.get("value") if isinstance(w, Mapping) else None
        if value is None or not math.isfinite(limit) or limit == 0 or not math.isfinite(value):
            continue
        worst = max(worst, value / limit)  # "min" limits are negative (penetration): the same ratio
    return worst


def severity(cert: Certificate) -> float:
    """How badly a cell failed: its worst check's ratio, at least 1 (a fall counts as a failure)."""
    return max([1.0] + [_ratio(c.get("worst", {})) for c in cert.checks])


def refinable(cert: Certificate) -> bool:
    """A failed cell refinement may mend: one whose blends were judged (not failed by a corner alone)."""
    return not cert.passed and not all(f.startswith(_CORNER_PREFIX) for f in cert.failures)


def split_axis(cert: Certificate, values: Sequence[Sequence[float]]) -> int | None:
    """The axis (index) to split ``cert``'s cell along, or None when no divided axis is wide enough."""
    lo_hi = cell_key(cert.cell, values)
    spans = [v[-1] - v[0] for v in values]
    divided = [k for k, (lo, hi) in enumerate(lo_hi) if hi - lo >= 2 * MIN_WIDTH]
    if len(divided) <= 1:
        return divided[0] if divided else None
    score = {k: 0.0 for k in divided}
    for c in cert.checks:  # "edge k=lo|hi": axis k held at a grid value; the blend varies along the others
        label = str(c.get("label", ""))
        if not label.startswith("edge "):
            continue
        held = int(label[5:].split("=")[0])
        for k in divided:
            if k != held:
                score[k] = max(score[k], _ratio(c.get("worst", {})) + (1e3 if not c.get("passed", True) else 0.0))
    width = {k: (lo_hi[k][1] - lo_hi[k][0]) / spans[k] for k in divided}
    return max(divided, key=lambda k: (round(score[k], 12), width[k], -k))


def _same(a: float, b: float) -> bool:
    return abs(a - b) <= 1e-9 * max(1.0, abs(a), abs(b))


def parent_of(key: CellKey, history: Mapping[CellKey, Certificate]) -> Certificate | None:
    """The certificate of the cell ``key`` was split from (an earlier round's, in ``history``): the
    same along every axis but one, where it is twice as wide with ``key``'s interval as a half."""
    for k, (lo, hi) in enumerate(key):
        for plo, phi in ((lo, 2 * hi - lo), (2 * lo - hi, hi)):
            for other, cert in history.items():
                if len(other) == len(key) and _same(other[k][0], plo) and _same(other[k][1], phi) and all(
                        _same(a[0], b[0]) and _same(a[1], b[1]) for j, (a, b) in enumerate(zip(other, key)) if j != k):
                    return cert
    return None


def stalled(cert: Certificate, key: CellKey, history: Mapping[CellKey, Certificate]) -> bool:
    """Whether splitting ``cert``'s cell did not pay: its parent failed on a judged figure and this
    half is still more than ``CONVERGE`` times as severe (module docstring)."""
    parent = parent_of(key, history)
    if parent is None or parent.passed:
        return False
    before = severity(parent)
    return before > 1.0 and severity(cert) > CONVERGE * before


@dataclass(frozen=True)
class Split:
    family: str
    axis: str
    value: float
    cells: tuple[tuple[int, ...], ...]  # the failed cells it splits
    severity: float


def propose(sweep: Sweep, certs: Mapping[str, Mapping[tuple[int, ...], Certificate]],
            history: Mapping[str, Mapping[CellKey, Certificate]] | None = None) -> list[Split]:
    """One split per failed, refinable cell (merged where cells share a midpoint), worst first;
    not of a cell whose own split did not pay (``stalled`` against ``history``: every cell
    certified so far, by its corner values)."""
    out: dict[tuple[str, str, float], Split] = {}
    for fam in sweep.families:
        axes = list(sweep.axes_of(fam).items())
        values = [v for _, v in axes]
        past = (history or {}).get(fam.family, {})
        for cell, cert in sorted(certs.get(fam.family, {}).items()):
            if not refinable(cert) or (past and stalled(cert, cell_key(cell, values), past)):
                continue
            k = split_axis(cert, values)
            if k is None:
                continue
            lo, hi = values[k][cell[k]], values[k][cell[k] + 1]
            mid = round((lo + hi) / 2, 9)
            if not lo < mid < hi:
                continue
            key = (fam.family, axes[k][0], mid)
            old = out.get(key)
            sev = severity(cert) + (old.severity if old else 0.0)
            out[key] = Split(fam.family, axes[k][0], mid, (old.cells if old else ()) + (tuple(cell),), sev)
    return sorted(out.values(), key=lambda s: (-s.severity, s.family, s.axis, s.value))


def choose(sweep: Sweep, added: dict[str, dict[str, list[float]]], splits: list[Split],
           budget_left: int) -> tuple[dict[str, dict[str, list[float]]], list[Split]]:
    """The splits taken this round, worst first, while the gaits they add fit ``budget_left``:
    (the values added so far and now, the splits taken)."""
    now = {f: {a: list(vs) for a, vs in axes.items()} for f, axes in added.items()}
    base = len(sweep.with_refined(now).points())
    taken = []
    for s in splits:
        trial = {f: {a: list(vs) for a, vs in axes.items()} for f, axes in now.items()}
        row = trial.setdefault(s.family, {}).setdefault(s.axis, [])
        row[:] = sorted(row + [s.value])
        try:
            n = len(sweep.with_refined(trial).points())
        except SweepError:  # its id would collide with another's: not taken
            continue
        if n - base <= budget_left:
            now, budget_left, base = trial, budget_left - (n - base), n
            taken.append(s)
    return now, taken


def library_attr(sweep: Sweep, state: RefineState, family_name: str) -> str:
    """The family's ``refined`` attribute (library/SCHEMA.md): the values refinement added, the
    gaits they hold in this family, the rounds and the build-wide budget and its use."""
    fam = next(f for f in sweep.families if f.family == family_name)
    refined = sweep.with_refined(state.added)
    n_fam = sum(1 for p in refined.points() if p.family == family_name)
    n_base = sum(1 for p in sweep.points() if p.family == family_name)
    return json.dumps({"values": {a: sorted(state.added.get(family_name, {}).get(a, [])) for a, _ in fam.axes},
                       "gaits": n_fam - n_base, "rounds": state.rounds,
                       "budget": {"fraction": sweep.refine_budget, "gaits": budget_gaits(sweep),
                                  "used": state.gaits_added(sweep)}}, sort_keys=True)


__all__ = ["CERTS_FILE", "CONVERGE", "MIN_WIDTH", "REFINE_FILE", "RefineState", "Split", "budget_gaits", "choose",
           "library_attr", "parent_of", "propose", "refinable", "severity", "split_axis", "stalled"]
