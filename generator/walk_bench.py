"""Walking benchmark: simulate every solved gait of a library under each controller, count walked/fell per regime.

    python -m gaitlib.generator.walk_bench LIB.h5 [LIB.h5 ...] [--controllers phase,pd+ff,pd] [--strides 5,10]
        [--gaits ID,ID | --sample N [--sample-seed S]] [--push N] [--mass-error F] [--terrain-error M]
        [--conditions nominal,push=20,push=-20,mass=0.05,terrain=0.005] [--seed S] [--workers 2] [--json OUT]
        [--progress OUT.jsonl]

Regimes: flat, piles, stairs level / up / down (by the rise's sign).  Prints one table row per
(condition, regime, controller, strides) and, with ``--json``, every run's outcome, failure reason,
foothold error and wall time.

The robustness benchmark (issue 17) is ``--sample 60 --conditions ...``: a seeded sample of the
gaits that are usable (solved and walked in their stored simulation), spread evenly over the
regimes, each walked under every condition.  A condition is ``nominal`` or ``push=N``,
``mass=F``, ``terrain=M`` (``generator.sim_model.Perturbation``), joined with ``+``
(``push=20+mass=0.05``); without ``--conditions`` the one condition is given by ``--push``,
``--mass-error`` and ``--terrain-error``.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context


def regime(family: str, grid: dict) -> str:
    from gaitlib.generator.families import family as registry_family

    return registry_family(family).regime_label(grid)


def _run_one(path: str, gait_id: str, controller: str, strides: int, perturbation: dict,
             phase: dict | None = None) -> dict:
    from gaitlib.generator.control import PhaseSettings
    from gaitlib.generator.sim_model import Perturbation
    from gaitlib.generator.simulate import simulate
    from gaitlib.generator.terrain import terrain_from_dict
    from gaitlib.library.reader import Library

    with Library(path) as lib:
        g = lib.get(gait_id)
    w0 = time.perf_counter()
    try:
        rep = simulate(g.samples, terrain_from_dict(g.spec["terrain"]), tuple(g.stride), strides=strides,
                       controller=controller, footholds=g.footholds, stance=g.stance,
                       perturbation=Perturbation(**perturbation),
                       phase=PhaseSettings(**phase) if phase and controller == "phase" else None)
        out = {"success": rep.success, "reason": rep.failure_reason, "strides_completed": rep.strides_completed,
               "max_foothold_error_m": rep.max_foothold_error_m, "sim_wall_s": rep.sim_wall_time_s}
    except Exception as e:  # a benchmark row, not a crash
        out = {"success": False, "reason": f"error: {type(e).__name__}: {e}", "strides_completed": 0}
    out.update(library=path, gait_id=gait_id, regime=regime(g.family, g.grid), grid=g.grid, controller=controller,
               strides=strides, perturbation=perturbation, phase=phase or {}, wall_s=time.perf_counter() - w0)
    return out


_CONDITION_KEYS = {"push": "push_n", "mass": "mass_error", "terrain": "terrain_error_m"}


def condition(text: str, seed: int) -> dict:
    """A ``--conditions`` entry as Perturbation fields (ValueError naming what is wrong)."""
    out = {"push_n": 0.0, "mass_error": 0.0, "terrain_error_m": 0.0, "seed": seed}
    if text == "nominal":
        return out
    for part in text.split("+"):
        key, _, val = part.partition("=")
        if key not in _CONDITION_KEYS or not val:
            raise ValueError(f"condition {text!r}: {part!r} must be nominal or one of "
                             f"{sorted(_CONDITION_KEYS)}=VALUE joined with '+'")
        out[_CONDITION_KEYS[key]] = float(val)
    return out


def phase_overrides(text: str | None) -> dict:
    """A ``--phase`` value (``key=value,...`` of ``PhaseSettings`` fields, e.g. ``min_rate=0``) as
    keyword arguments, checked by ``PhaseSettings`` itself (ValueError naming what is wrong)."""
    from dataclasses import fields

    from gaitlib.generator.control import PhaseSettings

    if not text:
        return {}
    known = {f.name for f in fields(PhaseSettings)}
    out = {}
    for part in text.split(","):
        key, _, val = part.partition("=")
        if key not in known or not val:
            raise ValueError(f"--phase {part!r} must be KEY=VALUE with KEY one of {sorted(known)}")
        try:
            out[key] = val if key == "variable" else float(val)
        except ValueError:
            raise ValueError(f"--phase {part!r}: {val!r} is not a number") from None
    PhaseSettings(**out)
    return out


def sample(gaits: list[tuple[str, str, str]], n: int, seed: int) -> list[tuple[str, str, str]]:
    """``n`` of ``gaits`` ((path, gait_id, regime)) drawn with ``seed``, spread evenly over the
    regimes (a regime with fewer gaits gives all it has; the rest goes to the others)."""
    import numpy as np

    rng = np.random.default_rng(seed)
    by = defaultdict(list)
    for g in gaits:
        by[g[2]].append(g)
    quota = dict.fromkeys(by, 0)
    left = min(n, len(gaits))
    while left:
        open_ = [r for r in sorted(by) if quota[r] < len(by[r])]
        for r in open_[:left]:
            quota[r] += 1
            left -= 1
    out = []
    for r in sorted(by):
        idx = rng.choice(len(by[r]), size=quota[r], replace=False)
        out += [by[r][i] for i in sorted(idx)]
    return out


def _gaits(paths: list[str], ids: str | None, n: int | None, seed: int) -> list[tuple[str, str]]:
    """The gaits to walk: every solved one (or those of ``ids``), or a sample of ``n`` usable ones."""
    from gaitlib.library.reader import Library

    gaits = []
    for path in paths:
        with Library(path) as lib:
            for i in lib.list(status="solved"):
                if (not ids or i.gait_id in ids.split(",")) and (n is None or i.usable):
                    gaits.append((path, i.gait_id, regime(i.family, i.grid)))
    if n is not None:
        gaits = sample(gaits, n, seed)
    return [(p, g) for p, g, _ in gaits]


def _run_all(jobs: list[tuple], workers: int, progress: str | None) -> list[dict]:
    """Every job's row, in job order; with ``progress``, each run is also appended to that file
    as one JSON line when it finishes (a long benchmark can be read before it ends)."""
    rows: list[dict | None] = [None] * len(jobs)
    with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as ex:
        futures = {ex.submit(_run_one, *job): k for k, job in enumerate(jobs)}
        for fut in as_completed(futures):
            rows[futures[fut]] = fut.result()
            if progress:
                with open(progress, "a") as f:
                    f.write(json.dumps(rows[futures[fut]], default=float) + "\n")
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("library", nargs="+")
    p.add_argument("--controllers", default="phase,pd+ff")
    p.add_argument("--strides", default="5")
    p.add_argument("--gaits", help="comma-separated gait ids (default: every solved gait)")
    p.add_argument("--sample", type=int, help="a seeded sample of this many usable gaits, even over the regimes")
    p.add_argument("--sample-seed", type=int, default=17)
    p.add_argument("--conditions", help="comma-separated: nominal, push=N, mass=F, terrain=M, joined with +")
    p.add_argument("--push", type=float, default=0.0)
    p.add_argument("--mass-error", type=float, default=0.0)
    p.add_argument("--terrain-error", type=float, default=0.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--phase", help="PhaseSettings overrides of the phase controller, KEY=VALUE,... "
                                   "(e.g. min_rate=0: the reference indexed by hip progress alone)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--json", help="write every run here")
    p.add_argument("--progress", help="append every run to this file as a JSON line when it finishes")
    a = p.parse_args(argv)
    try:
        phase = phase_overrides(a.phase)
    except ValueError as e:
        p.error(str(e))
    gaits = _gaits(a.library, a.gaits, a.sample, a.sample_seed)
    if a.conditions:
        conds = [(c, condition(c, a.seed)) for c in a.conditions.split(",")]
    else:
        conds = [("as given", {"push_n": a.push, "mass_error": a.mass_error, "terrain_error_m": a.terrain_error,
                               "seed": a.seed})]
    jobs = [(path, gid, c, int(n), pert, phase) for _, pert in conds for path, gid in gaits
            for c in a.controllers.split(",") for n in a.strides.split(",")]
    w0 = time.perf_counter()
    rows = _run_all(jobs, a.workers, a.progress)
    wall = time.perf_counter() - w0
    names = {json.dumps(pert, sort_keys=True): c for c, pert in conds}
    table = defaultdict(lambda: [0, 0, 0.0])
    for r in rows:
        for reg in (r["regime"], "all"):
            cell = table[(names[json.dumps(r["perturbation"], sort_keys=True)], reg, r["controller"], r["strides"])]
            cell[0] += 1
            cell[1] += bool(r["success"])
            cell[2] += r["wall_s"]
    print("| condition | regime | controller | strides | gaits | walked | fell | mean s per run |")
    print("|---|---|---|---|---|---|---|---|")
    for (cond, reg, c, n), (tot, ok, ws) in sorted(table.items()):
        print(f"| {cond} | {reg} | {c} | {n} | {tot} | {ok} | {tot - ok} | {ws / tot:.1f} |")
    print(f"{len(rows)} runs in {wall:.0f} s wall ({a.workers} workers)")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"argv": argv, "wall_s": wall, "runs": rows}, f, indent=1, default=float)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
