"""The ``gaitlib`` subcommands that read a library: info, query, export, verify, certify."""

from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path

from gaitlib.cli_common import EXIT_FAILED, EXTRAS, UsageError, _dest, _human, _jsonable, _open_library, writable_path
from gaitlib.generator.families import SPEED, terrain_axes


def _certification(lib, fam: str) -> dict:
    """A family's cells certified and passed (None: not certified) and what refinement added."""
    if fam not in lib.families():
        return {"certified": None, "refined": None}
    certs = lib.certificates(fam)
    cert = None if certs is None else {"cells": len(certs), "passed": sum(c.passed for c in certs.values())}
    return {"certified": cert, "refined": lib.refinement(fam)}


def library_info(lib) -> dict:
    """Counts (total, solved, failed = not solved; of the solved: walked, fell, not simulated)
    overall and per family, failures (not solved, or fell), figures."""
    import statistics

    from gaitlib.library.schema import TRANSITION_FAMILY

    summ = lib.summary()
    fams = {}
    for fam, entry in summ["families"].items():
        if fam == TRANSITION_FAMILY:  # counted apart (``transitions``)
            continue
        infos = lib.list(family=fam)
        solved = [i for i in infos if i.status == "solved"]
        times, resid, torque, warm = [], [], [], 0
        for i in solved:
            g = lib.get(i.gait_id)
            if (g.solver or {}).get("time_s") is not None:
                times.append(float(g.solver["time_s"]))
            if (g.check or {}).get("max_dynamics_residual") is not None:
                resid.append(float(g.check["max_dynamics_residual"]))
            if g.u is not None and getattr(g.u, "size", 0):
                torque.append(float(abs(g.u).max()))
            warm += g.warm_start not in ("", "default")
        fams[fam] = {
            "total": len(infos), "solved": len(solved), "failed": len(infos) - len(solved),
            **entry["walks"],
            "counts": entry["counts"], "axes": entry.get("axes"), "coverage": entry.get("coverage"),
            "failures": [i.to_dict() for i in infos if i.status != "solved"],
            "falls": [{**i.to_dict(), "sim_reason": i.sim_reason} for i in solved if i.walked is False],
            "warm_started": warm,
            "median_solve_time_s": statistics.median(times) if times else None,
            "max_dynamics_residual": max(resid) if resid else None,
            "peak_torque_nm": max(torque) if torque else None,
            **_certification(lib, fam),
        }
    total = sum(f["total"] for f in fams.values())
    solved = sum(f["solved"] for f in fams.values())
    prov = {k: summ.get(k) for k in ("created", "generator_version", "git_commit", "git_dirty", "schema_version")
            if k in summ}
    walks = {k: v - summ["families"].get(TRANSITION_FAMILY, {}).get("walks", {}).get(k, 0)
             for k, v in summ["walks"].items()}
    counts = {k: v - summ["families"].get(TRANSITION_FAMILY, {}).get("counts", {}).get(k, 0)
              for k, v in summ["counts"].items()}
    return {"path": str(lib.path), "total": total, "solved": solved, "failed": total - solved, **walks,
            "counts": counts, **prov, "families": fams, "transitions": transition_counts(lib)}


def transition_counts(lib) -> dict:
    """The stored transitions: how many, solved, walked (of the solved), and each with its ends."""
    ts = lib.transitions()
    solved = [t for t in ts if t.info.status == "solved"]
    return {"total": len(ts), "solved": len(solved), "walked": sum(t.info.walked is True for t in solved),
            "fell": sum(t.info.walked is False for t in solved),
            "not_simulated": sum(t.info.walked is None for t in solved), "list": [t.to_dict() for t in ts]}


def cmd_info(args) -> int:
    with _open_library(args.library) as lib:
        info = library_info(lib)
        info["verifiable"] = lib.verifiable  # schema v2 carries digests; v1: not verifiable
    if args.json:
        print(json.dumps(info, default=_jsonable))
        return 0
    print(f"{info['path']}: {info['solved']}/{info['total']} solved, {info['failed']} not solved; "
          f"{_walks(info)} (generator {info.get('generator_version')}, commit {info.get('git_commit')}, created {info.get('created')})")
    if not info["verifiable"]:
        print(f"  schema v{info.get('schema_version')}: not verifiable (no digests)")
    tr = info["transitions"]
    if tr["total"]:
        print(f"  transitions: {tr['solved']}/{tr['total']} solved, {_walks(tr)}")
        for t in tr["list"]:
            print(f"    {t['status']:<10} {t['gait_id']}: {t['from']} -> {t['to']}"
                  + (f" ({t['reason'][:120]})" if t["reason"] else ""))
    fmt = lambda x, f: "-" if x is None else format(x, f)
    for fam, f in info["families"].items():
        axes = ", ".join(f"{a['name']} {a['values'][0]:g}..{a['values'][-1]:g} ({len(a['values'])})"
                         for a in (f["axes"] or []))
        print(f"  {fam}: {f['solved']}/{f['total']} solved, {_walks(f)}; axes {axes}; warm-started {f['warm_started']}; "
              f"median solve {fmt(f['median_solve_time_s'], '.2f')} s; max residual "
              f"{fmt(f['max_dynamics_residual'], '.2e')}; peak torque {fmt(f['peak_torque_nm'], '.1f')} N m")
        if f["certified"] is not None:
            print(f"    certified: {f['certified']['passed']}/{f['certified']['cells']} cells passed")
        if f["refined"] is not None:
            r = f["refined"]
            vals = "; ".join(f"{a} " + ", ".join(f"{v:g}" for v in vs) for a, vs in r["values"].items() if vs)
            b = r["budget"]
            print(f"    refined: {vals or 'no value added'} ({r['gaits']} gaits, {r['rounds']} rounds; "
                  f"the build's budget {b['used']}/{b['gaits']} gaits, {b['fraction']:g} of the grid)")
        for x in f["failures"]:
            print(f"    {x['status']:<10} {x['gait_id']}: {x['reason'][:160]}")
        for x in f["falls"]:
            print(f"    {'fell':<10} {x['gait_id']}: {x['sim_reason'][:160]}")
    return 0


def _walks(counts: dict) -> str:
    """``3 walked, 1 fell, 0 not simulated`` (of the solved gaits)."""
    return f"{counts['walked']} walked, {counts['fell']} fell, {counts['not_simulated']} not simulated"


def _query_point(args, lib) -> dict[str, float]:
    """The terrain-axis values of ``--family``'s point from the options (UsageError naming a
    missing one, one that does not apply, or an unknown family)."""
    axes = terrain_axes()
    params = {name: getattr(args, _dest(a)) for name, a in axes.items() if getattr(args, _dest(a)) is not None}
    if args.family not in lib.families():
        raise UsageError(f"--family {args.family!r} is not in {args.library}; valid: {lib.families()}")
    names = [a.name for a in lib.axes(args.family)]
    for name, a in axes.items():
        if name in params and name not in names:
            raise UsageError(f"{a.option} does not apply to family {args.family!r} (its axes: {names})")
    for name in names:
        if name != SPEED.name and name not in params:
            raise UsageError(f"--{name} is required for family {args.family!r} (its axes: {names})")
    return params


def cmd_export(args) -> int:
    """A stored gait's exact trajectory, or an interpolated blend, in a controller format (library.export)."""
    from gaitlib.library.export import ExportError, select, write
    from gaitlib.library.interpolate import CornerNotCertified, QueryError

    if (args.gait is None) == (args.family is None):
        raise UsageError("give --gait ID or --family F with its point (--speed V, ...): exactly one")
    if args.gait is not None and (args.speed is not None or any(
            getattr(args, _dest(a)) is not None for a in terrain_axes().values())):
        raise UsageError("--gait exports a stored gait: the point options (--speed, ...) go with --family")
    if not math.isfinite(args.rate) or not 1 <= args.rate <= 10000:
        raise UsageError(f"--rate {args.rate:g} is outside the valid range [1, 10000] Hz")
    with _open_library(args.library) as lib:
        try:
            if args.gait is not None:
                traj, meta = select(lib, gait=args.gait, rate_hz=args.rate)
            else:
                if args.speed is None:
                    raise UsageError(f"--speed is required with --family (the axes of {args.family!r}: "
                                     f"{[a.name for a in lib.axes(args.family)] if args.family in lib.families() else '?'})")
                traj, meta = select(lib, family=args.family, params=_query_point(args, lib), speed=args.speed,
                                    rate_hz=args.rate, allow_uncertified=args.allow_uncertified)
        except CornerNotCertified as e:
            print(f"gaitlib export: error: {e}".replace("allow_uncertified=true", "--allow-uncertified"),
                  file=sys.stderr)
            return EXIT_FAILED
        except (ExportError, QueryError) as e:
            field = {"gait": "--gait", "rate_hz": "--rate", "format": "--format"}.get(e.field or "", e.field)
            raise UsageError(f"{field}: {e}" if field else str(e)) from None
        try:
            path = write(args.out, traj, args.format, meta, degree=args.degree)
        except ExportError as e:
            raise UsageError(f"--{e.field or 'format'}: {e}".replace("--rate_hz", "--rate")) from None
    out = {"out": str(path), "format": args.format, "rate_hz": traj.rate_hz, "samples": traj.n,
           "duration_s": traj.duration, "sources": meta["sources"]}
    print(json.dumps(out, default=_jsonable) if args.json else _human(out))
    return 0


def cmd_query(args) -> int:
    from gaitlib.library.interpolate import CornerNotCertified, QueryError, query

    csv_path = writable_path("--csv", args.csv) if args.csv else None
    if args.polish and not args.time_limit > 0:
        raise UsageError(f"--time-limit = {args.time_limit!r} must be > 0 s")
    polish = None
    with _open_library(args.library) as lib:
        params = _query_point(args, lib)
        try:
            if args.polish:
                polish = _polish(lib, args, params)
                if isinstance(polish, str):
                    print(f"gaitlib query: error: {polish}", file=sys.stderr)
                    return EXIT_FAILED
                b = polish.answer
            else:
                b = query(lib, args.family, params, args.speed, args.rate, allow_uncertified=args.allow_uncertified)
        except CornerNotCertified as e:  # valid input, but a corner did not walk: cannot answer
            print(f"gaitlib query: error: {e}".replace("allow_uncertified=true", "--allow-uncertified"),
                  file=sys.stderr)
            return EXIT_FAILED
        except QueryError as e:
            raise UsageError(str(e)) from None
        check = _check(lib, b) if args.check else None
    out = {"family": b.family, "point": b.point, "exact": b.exact, "method": b.method, "rate_hz": b.rate_hz,
           "samples": len(b.t), "duration_s": b.duration, "speed_mps": b.speed,
           "sources": [{"gait_id": g, "weight": w} for g, w in b.sources],
           "uncertified": [{"gait_id": g, "reason": why} for g, why in b.uncertified],
           "certificate": None if b.certificate is None else b.certificate.to_dict(),
           "check": check, "polish": None if polish is None else polish.report}
    if csv_path is not None:
        from gaitlib.library.export import to_csv

        p = csv_path
        tmp = p.with_name(f".{p.name}.tmp.{os.getpid()}")
        try:  # written beside and renamed: an interrupted export never leaves a half file in place
            tmp.write_text(to_csv(b))
            os.replace(tmp, p)
        except OSError as e:
            print(f"gaitlib query: error: cannot write --csv {args.csv!r}: {e.strerror or e}", file=sys.stderr)
            return EXIT_FAILED
        finally:
            tmp.unlink(missing_ok=True)
        out["csv"] = str(p)
    print(json.dumps(out, default=_jsonable) if args.json else _human(out))
    return 0


def _check(lib, b) -> dict | str:
    """The independent dense check of the answer, or why it is not run (no solve extra)."""
    try:
        from gaitlib.generator.blend_check import check_answer, terrain_of
    except ModuleNotFoundError as e:
        if (e.name or "").split(".")[0] not in EXTRAS:
            raise
        return "not run: the check needs the solve extra (pip install 'gaitlib[solve]')"
    return check_answer(b, terrain_of(lib, b))


def _polish(lib, args, params):
    """The polished answer (``generator.polish``), or why there is none (a message); without the
    solve extra the ModuleNotFoundError reaches ``main``, which names the extra (exit 2)."""
    from gaitlib.generator.polish import PolishError, polish

    try:
        return polish(lib, args.family, params, args.speed, args.rate, time_limit_s=args.time_limit)
    except PolishError as e:
        return str(e)


def cmd_verify(args) -> int:
    """Read every dataset and check every digest: exit 0 intact, 1 damaged (named), 2 usage."""
    from gaitlib.library.reader import Library, LibraryError

    p = Path(args.library)
    if not p.is_file():
        raise UsageError(f"LIB {args.library!r} does not exist or is not a file")
    try:
        with Library(p) as lib:
            rep = lib.verify()
    except LibraryError as e:  # the index, a digest at open, consistency, or not a library at all
        rep = {"path": str(p), "schema_version": None, "verifiable": None, "gaits": None,
               "damaged": [{"object": "/", "error": str(e)}], "intact": False}
    if args.json:
        print(json.dumps(rep))
    elif rep["intact"]:
        what = ("every digest matches" if rep["verifiable"]
                else f"schema v{rep['schema_version']}: not verifiable (no digests); every dataset reads")
        print(f"{rep['path']}: intact: {rep['gaits']} gaits, {what}")
    else:
        print(f"{rep['path']}: DAMAGED: {len(rep['damaged'])} object(s)")
        for d in rep["damaged"]:
            print(f"  {d['object']}: {d['error']}")
    return 0 if rep["intact"] else EXIT_FAILED


def cmd_certify(args) -> int:
    """Certify every cell of a library (generator.certify): exit 0 every cell passed, 1 some failed."""
    if not 1 <= args.strides <= 100:
        raise UsageError(f"--strides {args.strides} is outside the valid range [1, 100]")
    if not 1 <= args.workers <= 64:
        raise UsageError(f"--workers {args.workers} is outside the valid range [1, 64]")
    _open_library(args.library).close()  # a clear error before any work
    from gaitlib.generator.certify import certify_library

    rep = certify_library(args.library, strides=args.strides, workers=args.workers, progress=not args.json)
    print(json.dumps(rep.to_dict()) if args.json else rep.table())
    return 0 if rep.passed == rep.cells else EXIT_FAILED
