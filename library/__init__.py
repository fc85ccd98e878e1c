"""The HDF5 gait library: the trajectory type, records, schema, writer, reader and interpolated lookups.

Imports only numpy, h5py and the standard library (never ``generator/`` or the web
stack), so controllers and the server can read libraries without the solver installed.
The file layout is documented in ``library/SCHEMA.md``.
"""

from gaitlib.library.gait import Gait, GaitInfo
from gaitlib.library.interpolate import Blend, QueryError, query
from gaitlib.library.provenance import provenance
from gaitlib.library.reader import (
    Axis,
    ConsistencyError,
    GaitNotFound,
    IntegrityError,
    Library,
    LibraryError,
)
from gaitlib.library.record import GaitRecord, PlainRecord
from gaitlib.library.schema import SCHEMA_VERSION
from gaitlib.library.trajectory import Trajectory
from gaitlib.library.writer import LibraryWriter, write_gait, write_single_gait_file

__all__ = [
    "ConsistencyError",
    "IntegrityError",
    "SCHEMA_VERSION",
    "Axis",
    "Blend",
    "Gait",
    "GaitInfo",
    "GaitNotFound",
    "GaitRecord",
    "Library",
    "LibraryError",
    "LibraryWriter",
    "PlainRecord",
    "QueryError",
    "Trajectory",
    "provenance",
    "query",
    "write_gait",
    "write_single_gait_file",
]
