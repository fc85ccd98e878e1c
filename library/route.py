"""Routes: legs of steady walking joined by the library's stored transitions, as one trajectory.

A route is a string of legs separated by ``;``, each ``FAMILY:AXIS=V[,AXIS=V...]:strides=N`` or
``...:steps=N`` (the point syntax of ``library.points``), e.g.
``flat:speed=0.4:strides=2;stairs:rise=0.04,speed=0.4:steps=4;flat:speed=0.6:strides=2``.
Legs are numbered from 0.  ``parse_route`` checks it against a library (its families, their axes,
values within the grid's range, a positive count), ``plan_route`` assembles the answer, a ``Route``
(a ``stitch.Walk``: samples, modes, stance, footholds, touchdowns, junctions):

* a leg is its gait's steady walking: a grid point's stored gait (its exact trajectory), between
  grid points the blend (``interpolate.blend_trajectory``, with its certificate; an uncertified cell
  or corner is refused unless ``allow_uncertified``, the one parameter of every lookup).  ``strides=N``
  walks N strides, ``steps=N`` N touchdowns (a stride is two), counted from where the leg starts:
  its gait's stride boundary (the first leg, a leg after a transition that ends there) or the mid-stride
  where the transition before it handed over (``to.time_s``, SCHEMA.md).  A leg before a transition
  must end at its gait's stride boundary, where every stored transition starts; the steps of the
  transitions are theirs, not the legs'.
* between two legs at different points: the stored transition from the first leg's gait to the
  next's (``Library.transitions()``; the usable one with the fewest steps).  None stored, or only
  ones that did not solve, is a ``RouteNotServed`` naming the two legs and how to get one (a sweep's
  ``[[transitions]]`` entry and a build, or ``gaitlib transition``); a leg between grid points has no
  stored transitions at all.  A transition that solved but did not walk is uncertified like a corner.
  Two legs at one point need none: the second goes on where the first ended.
* the pieces are placed and sampled by ``library.stitch`` (the stance foot at each seam on its
  foothold); the answer lists the pieces (``legs``), the junctions' jumps, every touchdown and the
  terrain each piece walks on (its gait's or transition's ``spec.terrain``, moved by its shift).

Errors: ``RouteError`` (a ``QueryError``: the route text is wrong, REST 422), ``RouteNotServed`` (a
``CellNotSolved``: the library cannot serve it, REST 409) and ``RouteNotCertified`` (a
``CornerNotCertified``, REST 409 naming ``allow_uncertified``); each names the leg (index and text)
and what is valid or missing.  Imports only numpy and the standard library.
"""

from __future__ import annotations

import functools
import threading
import weakref
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from gaitlib.library import points
from gaitlib.library import schema as S
from gaitlib.library.cache import ByteLRU
from gaitlib.library.gait import TransitionInfo, array_bytes
from gaitlib.library.interpolate import (
    RATE_RANGE,
    CellNotSolved,
    CornerNotCertified,
    QueryError,
    blend_trajectory,
)
from gaitlib.library.piecewise import CallableTrajectory, shared_trajectory
from gaitlib.library.reader import Library
from gaitlib.library.stitch import Piece, Walk, stitch

__all__ = ["COUNTS", "LIMITS", "Leg", "Route", "RouteError", "RouteNotCertified", "RouteNotServed",
           "missing_transitions", "parse_route", "plan_route"]

COUNTS = ("strides", "steps")  # how a leg says how long it walks
LIMITS = {"legs": 50, "strides": 50, "steps": 100,  # the most legs, and strides or steps of one leg
          "samples": 50_000}  # the most samples of an answer (its duration times rate_hz)
SYNTAX = "FAMILY:AXIS=V[,AXIS=V...]:strides=N (or :steps=N), legs separated by ';'"
TIME_TOL = 1e-6  # s: a leg's start or end this close to a mid-stance instant of its gait is on it
SOURCES_KEPT = 256  # per library: the most legs' gaits (``_leg_source``) kept, least recently used go first
_SOURCES: weakref.WeakKeyDictionary[Library, ByteLRU[Any]] = weakref.WeakKeyDictionary()  # library -> its legs
_SOURCES_LOCK = threading.Lock()


class RouteError(QueryError):
    """The route text is wrong (syntax, family, axis, value off the grid's range, count, a leg that
    cannot end where the next transition starts); ``leg`` is the leg's index (None: the whole route)."""

    def __init__(self, message: str, leg: int | None = None, field: str = "route"):
        super().__init__(message, field)
        self.leg = leg


class RouteNotServed(CellNotSolved):
    """The route is valid but the library cannot serve a leg or a junction (no stored transition, a
    transition or corner that did not solve); the message says what is missing and how to get it."""

    def __init__(self, message: str, leg: int | None = None):
        super().__init__(message, "route")
        self.leg = leg


class RouteNotCertified(CornerNotCertified):
    """A leg's blend or a transition is not certified (did not walk, a failed cell certificate) and
    ``allow_uncertified`` is not set; ``corners`` as ``CornerNotCertified``."""

    def __init__(self, message: str, corners: list[tuple[str, str]], leg: int | None = None):
        super().__init__(message, corners)
        self.leg = leg


@dataclass(frozen=True)
class Leg:
    """One leg: its index and text, family, point (every axis) and how long (``count`` of ``unit``)."""

    index: int
    text: str
    family: str
    point: dict[str, float]
    unit: str  # "strides" or "steps"
    count: int

    @property
    def where(self) -> str:
        return f"leg {self.index} {self.text!r}"

    @property
    def steps(self) -> int:
        """Touchdowns of the leg (a stride is two)."""
        return 2 * self.count if self.unit == "strides" else self.count

    def to_dict(self) -> dict[str, Any]:
        return {"leg": self.index, "text": self.text, "family": self.family, "point": dict(self.point),
                self.unit: self.count}


# ------------------------------------------------------------------ parsing
def _count(where: str, text: str, index: int) -> tuple[str, int]:
    unit, eq, n_text = text.partition("=")
    unit = unit.strip()
    if unit not in COUNTS or not eq:
        raise RouteError(f"{where}: end the leg with :strides=N or :steps=N (N a positive integer), got {text!r}",
                         index)
    n_text = n_text.strip()
    if not (n_text.isascii() and n_text.isdigit()) or not 1 <= int(n_text) <= LIMITS[unit]:
        raise RouteError(f"{where}: {unit} must be a positive integer of at most {LIMITS[unit]}, got {n_text!r}",
                         index)
    return unit, int(n_text)


def parse_route(text: Any, library: Library) -> list[Leg]:
    """The legs of ``text`` checked against ``library``'s families and grid ranges (``RouteError`` naming
    the leg and what is valid otherwise; module docstring)."""
    if not isinstance(text, str) or not text.strip():
        raise RouteError(f"the route is empty; give it as {SYNTAX}, e.g. 'FAMILY:speed=0.5:strides=2'")
    parts = text.split(";")
    if len(parts) > LIMITS["legs"]:
        raise RouteError(f"the route has {len(parts)} legs, more than {LIMITS['legs']}")
    families = {f: [(a.name, *a.range) for a in library.axes(f)] for f in library.families()
                if f != S.TRANSITION_FAMILY}
    legs = []
    for i, raw in enumerate(parts):
        part = raw.strip()
        where = f"leg {i} {part!r}"
        if not part:
            raise RouteError(f"{where} is empty; give each leg as {SYNTAX}", i)
        point_text, sep, count_text = part.rpartition(":")
        if not sep or not point_text:
            raise RouteError(f"{where}: give the leg as {SYNTAX}", i)
        unit, n = _count(where, count_text, i)
        try:
            fam, point = points.parse_point(point_text, families)
        except points.PointError as e:
            raise RouteError(f"{where}: {e} (the library's grid)", i) from None
        legs.append(Leg(i, part, fam, point, unit, n))
    return legs


# ------------------------------------------------------------------ the pieces of a route
@dataclass(frozen=True)
class _Source:
    """A leg's gait as a periodic trajectory, with where it comes from (shared by the routes of one
    library that walk that leg: ``_leg_source``; read only)."""

    traj: CallableTrajectory
    footholds: np.ndarray
    stride: np.ndarray
    gait_id: str | None  # the grid point's gait (None: a blend)
    answer: dict[str, Any]
    method: str
    terrain: dict[str, Any]
    nbytes: int  # the bytes of the arrays of the gaits it comes from (``gait.array_bytes``)

    @property
    def period(self) -> float:
        return float(self.traj.end - self.traj.start)

    @functools.cached_property
    def mids(self) -> np.ndarray:
        """The mid-stance instants of one stride, from its start: the stride boundary (the middle of
        its split first/last stance) and the middle of every mode in between."""
        td = np.asarray(self.traj.touchdowns, dtype=float)
        starts = np.concatenate([[self.traj.start], td]) - self.traj.start
        ends = np.concatenate([td, [self.traj.end]]) - self.traj.start
        return np.concatenate([[0.0], 0.5 * (starts[1:-1] + ends[1:-1])])



def _wrapped(leg: Leg, e: QueryError) -> QueryError:
    """A leg's lookup error as the route's, naming the leg."""
    msg = f"{leg.where}: {e}"
    if isinstance(e, CornerNotCertified):
        return RouteNotCertified(msg, e.corners, leg.index)
    if isinstance(e, CellNotSolved):
        return RouteNotServed(msg, leg.index)
    return RouteError(msg, leg.index)


def _grid_gait(library: Library, leg: Leg) -> str | None:
    """The id of the gait stored at the leg's point when it is a grid point (solved or not), else None."""
    idx = tuple(a.index_of(leg.point[a.name]) for a in library.axes(leg.family))
    info = None if None in idx else library.at(leg.family, idx)
    return None if info is None else info.gait_id


def _leg_source(library: Library, leg: Leg, allow_uncertified: bool) -> _Source:
    """The leg's gait: the grid point's stored gait, else the blend around it (its certificate checked);
    kept per library, as the gaits themselves are (``Library.get_shared``), so a route that walks a
    leg already walked does not build it again: at most ``SOURCES_KEPT`` of them, holding at most the
    library's ``cache_bytes`` of gait arrays (a kept leg keeps its gaits), least recently used first."""
    with _SOURCES_LOCK:
        kept = _SOURCES.get(library)
        if kept is None:  # (nothing in it may refer to the library: it would never be dropped)
            kept = _SOURCES[library] = ByteLRU(library.cache_bytes, lambda src: src.nbytes, max_items=SOURCES_KEPT)
    key = (leg.family, tuple(sorted(leg.point.items())), bool(allow_uncertified))
    src = kept.get(key)
    if src is None:
        src = kept.put(key, _new_source(library, leg, allow_uncertified))
    return src


def _new_source(library: Library, leg: Leg, allow_uncertified: bool) -> _Source:
    """``_leg_source``, built."""
    try:
        bt = blend_trajectory(library, leg.family, leg.point, allow_uncertified=allow_uncertified)
    except QueryError as e:
        raise _wrapped(leg, e) from None
    answer = bt.answer
    ref = library.get_shared(answer["sources"][0][0])
    nbytes = sum(array_bytes(library.get_shared(g)) for g, _ in answer["sources"])
    terrain = {**ref.spec.get("terrain", {})} if isinstance(ref.spec, dict) else {}
    terrain.update({k: v for k, v in leg.point.items() if k in terrain})  # a family's terrain axes are its fields
    if bt.exact:  # the gait itself (its exact trajectory), whatever the blend's method
        return _Source(shared_trajectory(ref), np.asarray(ref.footholds, float), np.asarray(ref.stride, float),
                       ref.gait_id, answer, "restored", terrain, nbytes)
    if bt.footholds is None:
        raise RouteNotServed(f"{leg.where}: the blend there ({bt.method}) has no footholds to place it by "
                             "(a library without a robot model)", leg.index)
    return _Source(bt, bt.footholds, bt.stride, None, answer, bt.method, terrain, nbytes)


def _missing(a: Leg, b: Leg, source: str | None, target: str | None, known: list[TransitionInfo]) -> RouteNotServed:
    """No stored transition from leg ``a``'s gait to leg ``b``'s: what is missing and how to get it."""
    off = [x.where for x, gid in ((a, source), (b, target)) if gid is None]
    if off:
        why = (f"{' and '.join(off)} {'lies' if len(off) == 1 else 'lie'} between grid points, and the library "
               "stores transitions between grid gaits only: put the leg on a grid point")
    else:
        have = sorted(t.target for t in known if t.source == source)
        why = (f"the library stores no solved transition from {source} to {target} (from {source} it has: "
               f"{have or 'none'}); add it to the sweep as [[transitions]] from = \"{a.text.rpartition(':')[0]}\", "
               f"to = \"{b.text.rpartition(':')[0]}\" and build, or solve it with gaitlib transition (or gaitlib "
               "plan --solve)")
    return RouteNotServed(f"between {a.where} and {b.where}: {why}", b.index)


def _transition(library: Library, known: list[TransitionInfo], a: Leg, b: Leg, source: str | None,
                target: str | None, allow_uncertified: bool) -> tuple[TransitionInfo, Any]:
    """The stored transition (of ``known``, the library's) from leg ``a``'s gait to leg ``b``'s (usable
    first, then fewest steps)."""
    found = [t for t in known if source is not None and (t.source, t.target) == (source, target)]
    solved = [t for t in found if t.info.status == "solved"]
    if not solved:
        if found:
            why = "; ".join(f"{t.info.gait_id} is {t.info.status} ({t.info.reason})" for t in found)
            raise RouteNotServed(f"between {a.where} and {b.where}: no stored transition solved: {why}", b.index)
        raise _missing(a, b, source, target, known)
    t = min(solved, key=lambda x: (not x.info.usable, len(library.get_shared(x.info.gait_id).stance)))
    if not t.info.usable and not allow_uncertified:
        raise RouteNotCertified(f"between {a.where} and {b.where}: transition {t.info.gait_id!r} "
                                f"{t.info.why_unusable} (allow_uncertified=true uses it anyway and lists it)",
                                [(t.info.gait_id, t.info.why_unusable)], b.index)
    return t, library.get_shared(t.info.gait_id)


def missing_transitions(library: Library, route: Any) -> list[tuple[Leg, Leg, str, str]]:
    """(leg, next leg, gait id, next gait id) of each junction of ``route`` between two grid gaits that
    the library holds no solved transition for, each pair once (what ``gaitlib plan --solve`` solves);
    ``RouteError`` as ``parse_route``."""
    legs = parse_route(route, library)
    ids = [_grid_gait(library, leg) for leg in legs]
    solved = {(t.source, t.target) for t in library.transitions() if t.info.status == "solved"}
    out: dict[tuple[str, str], tuple[Leg, Leg, str, str]] = {}
    for a, b, ia, ib in zip(legs, legs[1:], ids, ids[1:]):
        if ia is not None and ib is not None and ia != ib and (ia, ib) not in solved:
            out.setdefault((ia, ib), (a, b, ia, ib))
    return list(out.values())


def _leg_span(leg: Leg, src: _Source, u0: float, to_boundary: bool) -> float:
    """Where the leg ends (its gait's time): ``leg.steps`` mid-stance instants after ``u0`` (which must
    be one); at a stride boundary when a transition follows (``RouteError`` otherwise)."""
    T, mids = src.period, src.mids
    j, r = divmod(u0, T)
    hit = np.flatnonzero(np.abs(mids - r) <= TIME_TOL)
    if not len(hit) and abs(r - T) <= TIME_TOL:
        j, hit = j + 1, np.array([0])
    if not len(hit):
        raise RouteNotServed(f"{leg.where}: the transition before it hands over at its gait's time {u0:.6g} s, "
                             f"which is not a mid-stance instant of it ({(mids + j * T).round(6).tolist()} s)",
                             leg.index)
    k = int(hit[0]) + leg.steps
    end = j * T + (k // len(mids)) * T + mids[k % len(mids)]
    if to_boundary and k % len(mids):
        n = len(mids)
        valid = [x for x in range(1, leg.steps + 3 * n + 1) if (int(hit[0]) + x) % n == 0][:3]
        raise RouteError(f"{leg.where}: {leg.steps} steps from where it starts end mid-stride, but the transition "
                         f"to the next leg starts at its gait's stride boundary: valid steps here are "
                         f"{', '.join(map(str, valid))}, ... (or strides=N)", leg.index)
    return float(end)


# ------------------------------------------------------------------ the answer
@dataclass(kw_only=True)
class Route(Walk):
    """A route's answer (module docstring): the stitched samples with ``route`` (the text), ``legs`` (one
    row per piece, legs and transitions in order), ``terrain`` (the terrain of each piece, moved where it
    walks) and ``uncertified`` (the corners and transitions used that are not usable, with why)."""

    route: str = ""
    legs: list[dict[str, Any]] = field(default_factory=list)
    terrain: list[dict[str, Any]] = field(default_factory=list)
    uncertified: list[tuple[str, str]] = field(default_factory=list)

    @property
    def certified(self) -> bool:
        """Every piece usable and every leg's certificate passed."""
        return not self.uncertified and all(r["certificate"] is None or r["certificate"]["passed"] for r in self.legs)

    def events(self) -> list[dict[str, Any]]:
        """Every touchdown: its time, the mode it starts, the side that lands and its foothold."""
        return [{"t": float(t), "mode": m + 1, "stance": self.stance[m + 1], "foothold": self.footholds[m + 1].tolist()}
                for m, t in enumerate(self.touchdowns)]

    def summary(self) -> dict[str, Any]:
        """Everything but the sample arrays, JSON-able (``gaitlib plan --json``; REST adds the arrays)."""
        dq, dv = self.max_jump
        return {"route": self.route, "rate_hz": self.rate_hz, "duration_s": self.duration, "samples": self.n,
                "distance_m": float(self.q[-1, 0] - self.q[0, 0]), "legs": self.legs, "events": self.events(),
                "junctions": [j.to_dict() for j in self.junctions], "max_dq": dq, "max_dv": dv,
                "terrain": self.terrain, "certified": self.certified,
                "uncertified": [{"gait_id": g, "reason": why} for g, why in self.uncertified]}


def _rate(rate_hz: Any) -> float:
    lo, hi = RATE_RANGE
    if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float, np.number)) or not lo <= rate_hz <= hi:
        raise RouteError(f"rate_hz = {rate_hz!r} is outside the valid range [{lo:g}, {hi:g}] Hz", field="rate_hz")
    return float(rate_hz)


def _leg_row(leg: Leg, src: _Source) -> dict[str, Any]:
    a = src.answer
    return {"kind": "leg", **leg.to_dict(), "gait_id": src.gait_id, "method": src.method,
            "sources": [{"gait_id": g, "weight": w} for g, w in a["sources"]],
            "certificate": None if a["certificate"] is None else a["certificate"].to_dict(),
            "uncertified": [{"gait_id": g, "reason": why} for g, why in a["uncertified"]]}


def _transition_row(a: Leg, b: Leg, t: TransitionInfo, g: Any) -> dict[str, Any]:
    return {"kind": "transition", "leg": a.index, "text": f"leg {a.index} -> leg {b.index}", "gait_id": t.info.gait_id,
            "from": t.source, "to": t.target, "steps": len(g.stance) - 1, "method": "transition",
            "status": t.info.status, "usable": t.info.usable, "why_unusable": t.info.why_unusable,
            "certificate": None}


def _pieces(library: Library, legs: list[Leg], allow_uncertified: bool):
    """The pieces of the route in order, their table rows and terrains, and what is uncertified."""
    ids = [_grid_gait(library, leg) for leg in legs]
    known = library.transitions() if len(legs) > 1 else []  # read once per route; the used ones verified
    links = [None if (a.family, a.point) == (b.family, b.point) else
             _transition(library, known, a, b, ia, ib, allow_uncertified)
             for a, b, ia, ib in zip(legs, legs[1:], ids, ids[1:])]
    sources = [_leg_source(library, leg, allow_uncertified) for leg in legs]
    pieces, rows, terrains, uncertified = [], [], [], []
    u0 = 0.0
    for i, (leg, src) in enumerate(zip(legs, sources)):
        link = links[i] if i < len(links) else None
        u1 = _leg_span(leg, src, u0, to_boundary=link is not None)
        pieces.append(Piece(src.traj, src.footholds, u0, u1, stride=src.stride, label=leg.where))
        rows.append({**_leg_row(leg, src), "span": [u0, u1]})
        terrains.append(dict(src.terrain))  # the route's own (the source is shared)
        uncertified += src.answer["uncertified"]
        u0 = u1
        if link is not None:
            t, g = link
            traj = shared_trajectory(g)
            pieces.append(Piece(traj, g.footholds, 0.0, traj.end - traj.start, label=t.info.gait_id))
            rows.append({**_transition_row(leg, legs[i + 1], t, g), "span": [0.0, traj.end - traj.start]})
            terrains.append(g.spec.get("terrain", {}))
            uncertified += [] if t.info.usable else [(t.info.gait_id, t.info.why_unusable)]
            u0 = float(g.spec.get("to", {}).get("time_s", 0.0))
    return pieces, rows, terrains, uncertified


def plan_route(library: Library, route: Any, rate_hz: float = 100.0, *, allow_uncertified: bool = False) -> Route:
    """The route ``route`` (text) from ``library``, sampled at ``rate_hz`` (module docstring); raises
    ``RouteError``, ``RouteNotServed`` or ``RouteNotCertified`` naming the leg."""
    from gaitlib.library.stitch import StitchError

    rate = _rate(rate_hz)
    legs = parse_route(route, library)
    pieces, rows, terrains, uncertified = _pieces(library, legs, bool(allow_uncertified))
    duration = sum(p.duration for p in pieces)
    if duration * rate > LIMITS["samples"]:
        raise RouteError(f"the route lasts {duration:.1f} s: at rate_hz {rate:g} that is {duration * rate:.0f} samples, "
                         f"more than {LIMITS['samples']}; lower rate_hz or walk fewer strides")
    try:
        walk = stitch(pieces, rate)
    except StitchError as e:
        raise RouteNotServed(f"the route's pieces do not join: {e}") from None
    seam_x = [None] + [float(walk.footholds[int(np.searchsorted(walk.touchdowns, s, side="right"))][0])
                       for s in walk.starts[1:-1]] + [None]
    for k, row in enumerate(rows):
        row.update({"piece": k, "t0": float(walk.starts[k]), "t1": float(walk.starts[k + 1]),
                    "shift": walk.shifts[k].tolist()})
    terrain = [{"piece": k, "x0": seam_x[k], "x1": seam_x[k + 1], "dx": float(walk.shifts[k][0]),
                "dz": float(walk.shifts[k][1]), "terrain": t} for k, t in enumerate(terrains)]
    fields_ = {f: getattr(walk, f) for f in walk.__dataclass_fields__}
    return Route(**fields_, route=";".join(leg.text for leg in legs), legs=rows, terrain=terrain,
                 uncertified=list(dict.fromkeys(uncertified)))

