"""``gaitlib plan LIB.h5 --route ROUTE --out PLAN.h5``: a route's legs and the library's stored
transitions as one continuous trajectory (``library.route``), written as PLAN.h5 (``library.plan_file``:
a library file of the gaits it uses plus ``/route``).

Exit 2 when the route is wrong (syntax, family, axis, a value off the grid, a count, a leg that cannot
end where the next transition starts), 1 when the library cannot serve it (no stored transition for a
jump, a leg between grid points next to another leg, a gait or transition that did not walk without
``--allow-uncertified``); each names the leg.
"""

from __future__ import annotations

import json
import sys

from gaitlib.cli_common import EXIT_FAILED, UsageError, _jsonable, _open_library, writable_path


def add_plan_command(sub) -> None:
    p = sub.add_parser("plan", help="a route (legs of steady walking joined by stored transitions) as one "
                                    "trajectory, into PLAN.h5")
    p.add_argument("library", metavar="LIB.h5")
    p.add_argument("--route", required=True, metavar="ROUTE",
                   help="legs separated by ';', each FAMILY:AXIS=V[,AXIS=V...]:strides=N or :steps=N, e.g. "
                        "'flat:speed=0.4:strides=2;stairs:rise=0.04,speed=0.4:steps=4;flat:speed=0.4:strides=2'")
    p.add_argument("--out", required=True, metavar="PLAN.h5", help="the plan file to write (atomically)")
    p.add_argument("--rate", type=float, default=100.0, help="sample rate, Hz (default 100)")
    p.add_argument("--allow-uncertified", action="store_true",
                   help="use legs and transitions that did not walk (or whose cell certificate failed), listed")
    p.add_argument("--json", action="store_true", help="print one JSON object (without the sample arrays)")
    p.set_defaults(func=cmd_plan)


def _human(s: dict) -> str:
    lines = [f"route {s['route']}",
             f"  {s['duration_s']:.3f} s, {s['distance_m']:.3f} m, {s['samples']} samples at {s['rate_hz']:g} Hz, "
             f"{len(s['events'])} touchdowns; junctions: max |dq| {s['max_dq']:.3g}, max |dv| {s['max_dv']:.3g}; "
             + ("certified" if s["certified"] else f"NOT certified: {s['uncertified']}")]
    for r in s["legs"]:
        what = r["gait_id"] or "blend of " + ", ".join(f"{x['gait_id']} x{x['weight']:.3f}" for x in r["sources"])
        lines.append(f"  piece {r['piece']}: {r['kind']:<10} {r['text']:<40} {r['t0']:8.3f} .. {r['t1']:8.3f} s  {what}")
    if "out" in s:
        lines.append(f"  written to {s['out']}")
    return "\n".join(lines)


def cmd_plan(args) -> int:
    from gaitlib.library.plan_file import write_plan
    from gaitlib.library.route import RouteError, RouteNotCertified, RouteNotServed, plan_route

    out = writable_path("--out", args.out)
    with _open_library(args.library) as lib:
        try:
            route = plan_route(lib, args.route, args.rate, allow_uncertified=args.allow_uncertified)
        except RouteError as e:
            raise UsageError(f"--route: {e}" if e.field == "route" else f"--rate: {e}") from None
        except (RouteNotServed, RouteNotCertified) as e:
            print(f"gaitlib plan: error: {e}".replace("allow_uncertified=true", "--allow-uncertified"),
                  file=sys.stderr)
            return EXIT_FAILED
        write_plan(out, lib, route)
    summary = {**route.summary(), "out": str(out)}
    print(json.dumps(summary, default=_jsonable) if args.json else _human(summary))
    return 0


def plan_to_walk(path: str) -> bool:
    """Whether ``path`` is a plan file (``gaitlib simulate`` then walks its route end to end)."""
    import h5py

    from gaitlib.library.plan_file import ROUTE_DIGEST_ATTR, ROUTE_GROUP

    try:
        with h5py.File(path, "r") as f:
            return ROUTE_DIGEST_ATTR in f.attrs and ROUTE_GROUP in f
    except OSError:
        return False


def simulate_plan_file(args, perturbation) -> int:
    """``gaitlib simulate PLAN.h5``: the route once, end to end, on its terrain (its pieces' chained)."""
    from gaitlib.cli_transition import print_walk
    from gaitlib.generator.simulate import SimulationError
    from gaitlib.generator.terrain import TerrainError
    from gaitlib.generator.transition_sim import simulate_route
    from gaitlib.library.plan_file import read_plan
    from gaitlib.library.reader import LibraryError

    try:
        route = read_plan(args.gait_file)
    except LibraryError as e:
        raise UsageError(f"PLAN {args.gait_file!r}: {e}") from None
    try:
        rep = simulate_route(route, controller=args.controller, perturbation=perturbation)
    except (SimulationError, TerrainError) as e:
        raise UsageError(str(e)) from None
    return print_walk(args, rep, {"route": route.route, "legs": len([r for r in route.legs if r["kind"] == "leg"]),
                                  "transitions": len([r for r in route.legs if r["kind"] == "transition"]),
                                  "duration_s": route.duration})
