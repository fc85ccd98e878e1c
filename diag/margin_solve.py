"""Session script: re-solve one gait of a library (cold) with larger riser margins (Limits), write it as a one-gait file."""
import sys

from gaitlib.generator.pipeline import gait_provenance, solve_gait
from gaitlib.generator.spec import GaitSpec, Limits
from gaitlib.library.reader import Library
from gaitlib.library.writer import LibraryWriter

src, gid, out = sys.argv[1], sys.argv[2], sys.argv[3]
changes = dict(kv.split("=") for kv in sys.argv[4:])
lib = Library(src)
g = lib.get(gid)
spec = GaitSpec.from_dict(g.spec) if hasattr(GaitSpec, "from_dict") else None
lim = Limits(**{**spec.limits.__dict__, **{k: float(v) for k, v in changes.items()}})
spec = spec.with_(limits=lim)
result, samples = solve_gait(spec)
print(g.gait_id, result.status, result.reason[:200], result.solver.get("time_s"))
if result.status == "solved":
    with LibraryWriter(out, gait_provenance("")) as w:
        fam = g.family
        w.add_family(fam, {k: [v] for k, v in g.grid.items()})
        w.add_gait(g.gait_id, result, samples, fam, g.grid)
