"""PLAN.h5: a route's answer as a gaitlib library file (``gaitlib plan --out``; SCHEMA.md "Plan files").

The file is a library (``LibraryWriter``: atomic, sealed with its digests) holding the gaits the
route uses (each leg's gait or its blend's corners, the transitions and their ends, copied with
their families' axes and certificates), so ``gaitlib info`` and every reader read it, plus the group
``/route``: the route's samples, modes, footholds, touchdowns and its tables.  The group carries its
own ``digest`` (the gait digest's rule, ``integrity.gait_digest``), repeated in the root attribute
``route_digest``, which the index digest covers: the route cannot be changed or swapped unseen.

``read_plan(path)`` opens such a file (``LibraryError`` / ``IntegrityError`` naming what is wrong) and
gives the ``Route`` back.  Imports only numpy, h5py and the standard library.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from gaitlib.library import integrity
from gaitlib.library import schema as S
from gaitlib.library.reader import IntegrityError, Library, LibraryError
from gaitlib.library.route import Route
from gaitlib.library.stitch import Junction
from gaitlib.library.writer import LibraryWriter

__all__ = ["ROUTE_DIGEST_ATTR", "ROUTE_GROUP", "read_plan", "route_gait_ids", "with_transitions", "write_plan"]

ROUTE_GROUP = "route"
ROUTE_DIGEST_ATTR = "route_digest"  # root attribute: the /route group's digest (in the index digest)
ARRAYS = ("t", "q", "v", "vdot", "u", "forces", "mode", "touchdowns", "footholds", "starts", "shifts")
TABLES = ("legs", "junctions", "terrain", "uncertified")  # JSON attributes of /route
NAMES = (("q", "q_names"), ("u", "u_names"), ("contacts", "contact_names"))


def route_gait_ids(library: Library, route: Route) -> list[str]:
    """Every stored gait the route uses: legs' gaits and blend corners, transitions and their ends."""
    ids = []
    for row in route.legs:
        if row["kind"] == "leg":
            ids += [s["gait_id"] for s in row["sources"]]
        else:
            ids += [row["from"], row["to"], row["gait_id"]]
    return list(dict.fromkeys(ids))


def _copy_families(w: LibraryWriter, library: Library, families: set[str]) -> None:
    """Declare ``families`` as ``library`` has them (axes, certificates, every other attribute)."""
    with h5py.File(library.path, "r") as src:
        for name in sorted(families):
            g = src[S.FAMILIES][name]
            w.add_family(name, json.loads(g.attrs[S.AXES]))
            for k in g.attrs:
                if k != S.AXES:
                    w.file[S.FAMILIES][name].attrs[k] = g.attrs[k]


def with_transitions(path: str | os.PathLike, library: Library, transitions: list[tuple[str, Any, Any, str, str]]) -> Path:
    """A copy of ``library`` at ``path`` (atomically) with ``transitions`` added: (gait id, record, samples,
    from gait id, to gait id) each (``gaitlib plan --solve``: the transitions a route needs, solved)."""
    prov = {k: v for k, v in library.provenance.items() if k in S.ROOT_ATTRS[2:]}
    with LibraryWriter(path, prov) as w:
        _copy_families(w, library, set(library.families()))
        w.add_from_file(library.path)
        for gait_id, record, samples, source, target in transitions:
            w.add_transition(gait_id, record, samples, source, target)
    return Path(path)


def _strings(g: h5py.Group, name: str, values: list[str]) -> None:
    g.create_dataset(name, data=np.array(values, dtype=object), dtype=h5py.string_dtype())


def write_plan(path: str | os.PathLike, library: Library, route: Route) -> Path:
    """Write ``route`` (made from ``library``) to ``path`` atomically, as the module docstring says."""
    ids = route_gait_ids(library, route)
    prov = {k: v for k, v in library.provenance.items() if k in S.ROOT_ATTRS[2:]}  # "created": now
    with LibraryWriter(path, prov) as w:
        index = {i.gait_id: i for i in library.list()}
        fams = {index[g].family for g in ids}
        _copy_families(w, library, fams)
        grid = [g for g in ids if index[g].family != S.TRANSITION_FAMILY]
        w.add_from_file(library.path, grid)
        w.add_from_file(library.path, [g for g in ids if g not in grid])
        r = w.file.create_group(ROUTE_GROUP)
        r.attrs["route"] = route.route
        r.attrs["rate_hz"] = float(route.rate_hz)
        for k in TABLES:
            r.attrs[k] = json.dumps(route.summary()[k] if k != "uncertified" else route.uncertified)
        for k in ARRAYS:
            r.create_dataset(k, data=np.asarray(getattr(route, k)))
        _strings(r, "stance", route.stance)
        names = r.create_group("names")
        for ds, attr in NAMES:
            _strings(names, ds, getattr(route, attr))
        digest = integrity.gait_digest(r)
        r.attrs[S.DIGEST_ATTR] = digest
        w.file.attrs[ROUTE_DIGEST_ATTR] = digest
    return Path(path)


def _junction(d: dict[str, Any]) -> Junction:
    return Junction(d["t"], d["kind"], tuple(d["pieces"]), d["dq_max"], d["dq_name"], d["dv_max"], d["dv_name"],
                    d["dfoothold_m"])


def read_plan(path: str | os.PathLike) -> Route:
    """The ``Route`` stored in a plan file, its digest checked (LibraryError naming what is wrong)."""
    with Library(path) as lib:  # the index digest: root attributes (route_digest among them), families, gaits
        f = lib._f
        r = f.get(ROUTE_GROUP)
        if not isinstance(r, h5py.Group) or ROUTE_DIGEST_ATTR not in f.attrs:
            raise LibraryError(f"{path} is a gait library but not a plan file: it has no /{ROUTE_GROUP} "
                               f"(write one with gaitlib plan)")
        try:
            actual = integrity.gait_digest(r)
        except integrity.UnreadableObject as e:
            raise IntegrityError(f"{path} is damaged: /{ROUTE_GROUP}/{e.name} does not read ({e.error})") from None
        if not actual == str(r.attrs.get(S.DIGEST_ATTR)) == str(f.attrs[ROUTE_DIGEST_ATTR]):
            raise IntegrityError(f"{path} is damaged: /{ROUTE_GROUP} does not match its digest")
        arrays = {k: r[k][()] for k in ARRAYS}
        names = {attr: [str(s) for s in r["names"][ds].asstr()[()]] for ds, attr in NAMES}
        tables = {k: json.loads(r.attrs[k]) for k in TABLES}
        stance = [str(s) for s in r["stance"].asstr()[()]]
        text, rate = str(r.attrs["route"]), float(r.attrs["rate_hz"])
    return Route(**arrays, **names, stance=stance, rate_hz=rate, route=text, legs=tables["legs"],
                 terrain=tables["terrain"], junctions=[_junction(j) for j in tables["junctions"]],
                 uncertified=[tuple(u) for u in tables["uncertified"]])
