"""The units and axis names of a gait's arrays: what the writer puts beside every dataset
(attributes ``units``, ``dims``, ``columns``, ``components``; SCHEMA.md) and the exports' headers.

SI throughout.  The planar floating base is (x, z, pitch) in m, m, rad; every joint is in rad.
Imports only the standard library.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

__all__ = ["BASE_UNITS", "GAMMA_ROWS", "coordinate_unit", "dataset_attrs"]

BASE_UNITS = {"base_x": "m", "base_z": "m", "base_pitch": "rad"}
GAMMA_ROWS = ("stance_toe_x", "stance_toe_z", "stance_heel_z")  # DIRCON's velocity slack: the stance rows

# path in the gait group -> (units, dims, which names label axis 1).  units: a unit, or 0/1/2:
# the time derivative of the coordinates (per column: m or rad, m/s or rad/s, ...)
_TABLE: dict[str, tuple[str | int, str, str | None]] = {
    "knots/t": ("s", "knot", None), "knots/mode": ("", "knot", None), "knots/virtual": ("", "knot", None),
    "knots/q": (0, "knot,coordinate", "q"), "knots/v": (1, "knot,coordinate", "q"),
    "knots/vdot": (2, "knot,coordinate", "q"), "knots/u": ("N m", "knot,joint", "u"),
    "knots/forces": ("N", "knot,contact,component", "contacts"),
    "collocation/interval_knot": ("", "interval", None),
    "collocation/forces": ("N", "interval,contact,component", "contacts"),
    "collocation/gamma": ("m/s", "interval,row", "gamma"),
    "impacts/knot": ("", "impact", None), "impacts/impulses": ("N s", "impact,contact,component", "contacts"),
    "footholds": ("m", "mode,axis", "xz"), "stride": ("m", "axis", None), "stance": ("", "mode", None),
    "names/q": ("", "coordinate", None), "names/u": ("", "joint", None), "names/contacts": ("", "contact", None),
    "names/force_components": ("", "component", None),
    "samples/t": ("s", "sample", None), "samples/q": (0, "sample,coordinate", "q"),
    "samples/v": (1, "sample,coordinate", "q"), "samples/vdot": (2, "sample,coordinate", "q"),
    "samples/u": ("N m", "sample,joint", "u"), "samples/forces": ("N", "sample,contact,component", "contacts"),
    # IPOPT's multipliers, in the program's scaled variables and rows (dimensionless)
    "duals/lam_x": ("", "program variable", None), "duals/lam_g": ("", "program row", None),
}


def coordinate_unit(name: str, order: int = 0) -> str:
    """The unit of coordinate ``name``'s ``order``-th time derivative: m, m/s, m/s^2 or rad, rad/s, rad/s^2."""
    return BASE_UNITS.get(name, "rad") + ("", "/s", "/s^2")[order]


def dataset_attrs(path: str, names: Mapping[str, Sequence[str]]) -> dict[str, str]:
    """The describing attributes of the gait dataset at ``path`` (``names``: ``q``, ``u``,
    ``contacts`` name lists): ``units`` (one unit, or one per column, comma-separated), ``dims``
    (what each axis indexes), ``columns`` (the names along axis 1) and, for force arrays,
    ``components`` (axis 2: x, z)."""
    if path not in _TABLE:
        raise KeyError(f"no units are known for the gait dataset {path!r}")
    units, dims, labels = _TABLE[path]
    cols = {"q": names.get("q"), "u": names.get("u"), "contacts": names.get("contacts"), "gamma": GAMMA_ROWS,
            "xz": ("x", "z"), None: ("dx", "dz") if path == "stride" else None}[labels]
    out = {"units": ",".join(coordinate_unit(n, units) for n in cols) if isinstance(units, int) else units,
           "dims": dims}
    if cols is not None:
        out["columns"] = ",".join(cols)
    if dims.endswith("component"):
        out["components"] = "x,z"
    return out
