"""The gait library file layout (schema version 2): names, dtypes and shapes in one place.

The writer and the reader both take every group, dataset and attribute name from here,
so the layout is defined once.  ``SCHEMA.md`` beside this file is the written form for
readers in other languages (plain HDF5); keep the two in step.

Only the standard library and numpy are imported here.
"""

from __future__ import annotations

import re

import numpy as np

SCHEMA_VERSION = 2  # written; v2 adds the digests (library/integrity.py, SCHEMA.md "Integrity")
READABLE_VERSIONS = (1, 2)  # read; v1 files have no digests ("schema v1: not verifiable")
DIGEST_ATTR = "digest"  # v2: on each /gaits/<gait_id> group, "sha256:" + 64 hex digits
INDEX_DIGEST_ATTR = "index_digest"  # v2: on the root, same form

# ----------------------------------------------------------------- root attributes
ROOT_ATTRS = (
    "schema_version",  # int64, SCHEMA_VERSION
    "created",  # ISO 8601 UTC, e.g. "2025-01-31T02:00:00Z"
    "generator_version",  # version of the gaitlib package that built the file
    "git_commit",  # 40-hex commit of the generator, or "unknown"
    "git_dirty",  # "true" / "false" / "unknown"
    "library_versions",  # JSON object {package: version}
    "robot_urdf",  # URDF text of the robot the gaits are for
    "robot_urdf_sha256",  # hex sha256 of robot_urdf (UTF-8)
    "sweep",  # the sweep definition (TOML text), may be ""
)

# ----------------------------------------------------------------- groups
FAMILIES = "families"  # /families/<family>, attribute AXES
GAITS = "gaits"  # /gaits/<gait_id>
AXES = "axes"  # JSON list of {"name": str, "values": [float, ...]} (ascending)
REFINED = "refined"  # optional (v2), on /families/<family>: JSON of the values adaptive refinement added

# ----------------------------------------------------------------- gait attributes
GAIT_ATTRS = (
    "spec",  # JSON of the GaitSpec (re-solvable from itself)
    "family",  # family name, a group under /families
    "grid",  # JSON {axis name: value}
    "status",  # one of STATUSES
    "reason",  # why not solved ("" when solved)
    "warm_start",  # where the initial guess came from
    "solver",  # JSON {time_s, iterations, cost, exit, ...}
    "check",  # JSON of the independent check figures
    "simulation",  # JSON of the closed-loop figures, or "null"
    "slacks",  # JSON {name: value} of the swing-constraint slacks
)
JSON_GAIT_ATTRS = ("spec", "grid", "solver", "check", "simulation", "slacks")
STATUSES = ("solved", "failed", "infeasible", "timeout")

# ----------------------------------------------------------------- transitions (v2: added fields, issue 18)
# A transition (a program from gait A's state to gait B's, generator/transition.py) is a gait of the
# family TRANSITION_FAMILY (no axes, grid {}: transitions are not on a grid, several per file) with
# two more string attributes, the gait ids of its ends, both gaits of the same file.
TRANSITION_FAMILY = "transition"
TRANSITION_ATTRS = ("from", "to")

# ----------------------------------------------------------------- gait datasets
# (path inside the gait group, record attribute, numpy dtype, shape in symbols)
N_CONTACTS = 4  # contact points (toe, heel of each foot)
N_FORCE = 2  # components per point: tangential x, normal z
FORCE_COMPONENTS = ("x", "z")

KNOT_DATASETS = (
    ("knots/t", "t", np.float64, "(K,)"),
    ("knots/mode", "mode", np.int32, "(K,)"),
    ("knots/virtual", "virtual", np.uint8, "(K,)"),
    ("knots/q", "q", np.float64, "(K, nq)"),
    ("knots/v", "v", np.float64, "(K, nq)"),
    ("knots/vdot", "vdot", np.float64, "(K, nq)"),
    ("knots/u", "u", np.float64, "(K, nu)"),
    ("knots/forces", "forces", np.float64, "(K, 4, 2)"),
    ("collocation/interval_knot", "interval_knot", np.int32, "(C,)"),
    ("collocation/forces", "forces_c", np.float64, "(C, 4, 2)"),
    ("collocation/gamma", "gamma_c", np.float64, "(C, 3)"),
    ("impacts/knot", "impact_knot", np.int32, "(I,)"),
    ("impacts/impulses", "impulses", np.float64, "(I, 4, 2)"),
    ("footholds", "footholds", np.float64, "(M, 2)"),
    ("stride", "stride", np.float64, "(2,)"),
)
STANCE = "stance"  # (M,) variable-length UTF-8 strings, "left" / "right"

# Optional (v2): IPOPT's multipliers at the solution, for warm starts of solves near this gait
# (a polish, a later build): the program's layout key, and the bound and row multipliers in the
# program's variable and row order (only valid for a program of the same layout key).
DUALS = "duals"  # group, attribute DUALS_KEY
DUALS_KEY = "layout_key"  # 40-hex sha1 of the program's structure (generator.nlp.Layout.key)
DUAL_DATASETS = (("lam_x", "(n,)"), ("lam_g", "(m,)"))  # float64

SAMPLES = "samples"  # group, attribute RATE_HZ
RATE_HZ = "rate_hz"
SAMPLE_DATASETS = (
    ("t", np.float64, "(N,)"),
    ("q", np.float64, "(N, nq)"),
    ("v", np.float64, "(N, nq)"),
    ("vdot", np.float64, "(N, nq)"),
    ("u", np.float64, "(N, nu)"),
    ("forces", np.float64, "(N, 4, 2)"),
)

NAMES = "names"  # group of (n,) variable-length UTF-8 string datasets
NAME_DATASETS = (
    ("q", "q_names"),  # (nq,) generalized coordinates (v uses the same names)
    ("u", "u_names"),  # (nu,) actuated joints
    ("contacts", "contact_names"),  # (4,) contact points, axis 1 of every force array
    ("force_components", None),  # (2,) "x", "z": axis 2 of every force array
)

# ----------------------------------------------------------------- storage policy
COMPRESS_MIN_BYTES = 4096  # gzip (level 4) + shuffle above this size; every array: one chunk + fletcher32
GZIP_LEVEL = 4
LIBVER = ("v110", "latest")  # HDF5 1.10 file format: metadata checksums, single-chunk index
SAMPLE_SPAN_TOL = 1e-6  # s: samples/t must span knots/t[0] .. knots/t[-1]

_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.,=+-]{0,199}$")


def check_name(kind: str, name: str) -> str:
    """A gait id or family name: safe as an HDF5 link name and a URL path segment."""
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise ValueError(
            f"{kind} {name!r} is invalid: use 1-200 characters from A-Z a-z 0-9 _ . , = + -, "
            "starting with a letter or digit"
        )
    return name
