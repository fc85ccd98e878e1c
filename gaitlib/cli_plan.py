"""``gaitlib plan LIB.h5 --route ROUTE --out PLAN.h5``: a route's legs and the library's stored
transitions as one continuous trajectory (``library.route``), written as PLAN.h5 (``library.plan_file``:
a library file of the gaits it uses plus ``/route``).

Exit 2 when the route is wrong (syntax, family, axis, a value off the grid, a count, a leg that cannot
end where the next transition starts), 1 when the library cannot serve it (no stored transition for a
jump, a leg between grid points next to another leg, a gait or transition that did not walk without
``--allow-uncertified``); each names the leg.  ``--solve`` solves the missing transitions between grid
gaits first (into PLAN.h5, not LIB).  ``gaitlib simulate PLAN.h5`` walks the route once, end to end
(``simulate_plan_file``).
"""

from __future__ import annotations

import contextlib
import json
import sys

from gaitlib.cli_common import EXIT_FAILED, UsageError, _jsonable, _open_library, writable_path

SOLVE_STEPS = 2  # --solve: the touchdowns of each transition it solves (the transitions preset's)
SOLVE_WALK_STRIDES = 10  # --solve: strides of B it walks after A (2 strides) and T, as a build's walk_strides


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
    p.add_argument("--solve", action="store_true",
                   help="solve each transition between two grid gaits the route needs and LIB does not store (2 steps, "
                        f"warm from both gaits, checked and walked A, T, B for {SOLVE_WALK_STRIDES} strides of B; "
                        "tens of seconds each): PLAN.h5 holds them, LIB is not changed")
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
    if s.get("solved_transitions"):
        lines.append(f"  solved now (--solve): {', '.join(s['solved_transitions'])}")
    if "out" in s:
        lines.append(f"  written to {s['out']}")
    return "\n".join(lines)


def cmd_plan(args) -> int:
    from gaitlib.library.plan_file import write_plan
    from gaitlib.library.reader import Library
    from gaitlib.library.route import RouteError, RouteNotCertified, RouteNotServed, missing_transitions, plan_route

    out = writable_path("--out", args.out)
    solved_now: list[str] = []
    missing, tmp = [], None
    with _open_library(args.library) as lib:
        try:
            missing = missing_transitions(lib, args.route) if args.solve else []
            tmp = _solve(lib, missing, out, solved_now) if missing else None
            with Library(tmp) if tmp is not None else contextlib.nullcontext(lib) as source:
                route = plan_route(source, args.route, args.rate, allow_uncertified=args.allow_uncertified)
                write_plan(out, source, route)
        except RouteError as e:
            raise UsageError(f"--route: {e}" if e.field == "route" else f"--rate: {e}") from None
        except (RouteNotServed, RouteNotCertified) as e:
            print(f"gaitlib plan: error: {e}".replace("allow_uncertified=true", "--allow-uncertified"),
                  file=sys.stderr)
            return EXIT_FAILED
        finally:
            if tmp is not None:
                tmp.unlink(missing_ok=True)
    summary = {**route.summary(), "solved_transitions": solved_now, "out": str(out)}
    print(json.dumps(summary, default=_jsonable) if args.json else _human(summary))
    return 0


def _solve(lib, missing: list, out, solved_now: list[str]):
    """``--solve``: each missing transition solved (warm from its two gaits), checked and walked, in a copy
    of LIB beside ``out`` (its path); RouteNotServed naming the junction when one does not solve."""
    import os

    from gaitlib.generator.restore import sample
    from gaitlib.generator.transition import Point, TransitionError, solve_transition, transition_id
    from gaitlib.generator.transition_sim import walk_solved_transition
    from gaitlib.library.plan_file import with_transitions
    from gaitlib.library.route import RouteNotServed

    made = []
    for a_leg, b_leg, ia, ib in missing:
        a, b = lib.get(ia), lib.get(ib)
        try:
            result, _ = solve_transition(a, b, Point(a.family, dict(a.grid)), Point(b.family, dict(b.grid)),
                                         SOLVE_STEPS)
        except TransitionError as e:  # e.g. two terrains no transition joins
            raise RouteNotServed(f"between {a_leg.where} and {b_leg.where}: --solve: {e}", b_leg.index) from None
        if not result.solved:
            raise RouteNotServed(f"between {a_leg.where} and {b_leg.where}: --solve: the transition from {ia} to {ib} "
                                 f"did not solve: {result.status} ({result.reason})", b_leg.index)
        walk_solved_transition(a, result, b, SOLVE_WALK_STRIDES)
        made.append((transition_id(ia, ib, SOLVE_STEPS), result, sample(result), ia, ib))
        solved_now.append(made[-1][0])
    return with_transitions(out.with_name(f".{out.name}.solve.{os.getpid()}.h5"), lib, made)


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
