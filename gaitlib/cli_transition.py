"""``gaitlib transition``: solve a transition between two gaits into T.h5; and ``gaitlib simulate
T.h5``: walk A, then T, then B.

T.h5 is a library file (the existing writer) of three gaits: the transition (family
``transition``, no grid axes; its spec is the ``TransitionSpec``: from/to points and specs, steps,
the joined terrain, the mode sequence) and the two gaits it joins under their own families and
grid points, so the file walks A -> T -> B by itself.
"""

from __future__ import annotations

import json
import sys

from gaitlib.cli_common import EXIT_FAILED, UsageError, _human, _jsonable, _open_library, writable_path


def add_transition_command(sub) -> None:
    t = sub.add_parser("transition", help="solve a transition from one gait to another (2-4 steps) into T.h5")
    t.add_argument("--from", dest="source", required=True, metavar="FAMILY:AXIS=V[,AXIS=V...]",
                   help="gait A, e.g. flat:speed=0.3 or stairs:rise=0.04,speed=0.4")
    t.add_argument("--to", dest="target", required=True, metavar="FAMILY:AXIS=V[,AXIS=V...]", help="gait B")
    t.add_argument("--steps", type=int, default=2, help="touchdowns of the transition, in [2, 4] (default 2)")
    t.add_argument("--library", metavar="LIB.h5", help="take A and B from this library (on its grid); "
                                                      "else they are solved first")
    t.add_argument("--out", required=True, metavar="T.h5", help="the file to write (A, T and B)")
    t.add_argument("--rate", type=float, default=100.0, help="sample rate of the stored gaits, Hz")
    t.add_argument("--json", action="store_true", help="print one JSON object")
    t.set_defaults(func=cmd_transition)


def _end(point, lib, option: str):
    """(gait record, samples, where from) of A or B: the library's, or solved now."""
    from gaitlib.generator.pipeline import solve_gait
    from gaitlib.generator.transition import library_gait, point_spec

    if lib is not None:
        g = library_gait(lib, point, option)
        return g, g.samples, f"library:{g.gait_id}"
    result, samples = solve_gait(point_spec(point))
    if not result.solved:
        raise UsageError(f"{option} {point.label()}: the gait did not solve: {result.status} ({result.reason})")
    return result, samples, "solved"


def cmd_transition(args) -> int:
    from gaitlib.generator.transition import STEPS_RANGE, TransitionError, join_terrain, parse_point, point_spec

    try:
        source, target = parse_point(args.source, "--from"), parse_point(args.target, "--to")
        if not STEPS_RANGE[0] <= args.steps <= STEPS_RANGE[1]:
            raise TransitionError(f"--steps {args.steps} is outside the valid range "
                                  f"[{STEPS_RANGE[0]}, {STEPS_RANGE[1]}]")
        join_terrain(point_spec(source).terrain, point_spec(target).terrain, args.steps, 0.2)  # the pair joins
    except (TransitionError, ValueError) as e:
        raise UsageError(str(e)) from None
    out = writable_path("--out", args.out)
    lib = _open_library(args.library) if args.library else None
    try:
        a, samples_a, from_a = _end(source, lib, "--from")
        b, samples_b, from_b = _end(target, lib, "--to")
    except TransitionError as e:
        raise UsageError(str(e)) from None
    finally:
        if lib is not None:
            lib.close()
    from gaitlib.generator.restore import sample
    from gaitlib.generator.transition import solve_transition

    result, _ = solve_transition(a, b, source, target, args.steps)
    summary = result.summary()
    summary.update({"from": source.label(), "to": target.label(), "steps": args.steps, "from_gait": from_a,
                    "to_gait": from_b, "gait_id": result.spec.gait_id(), "build_s": result.solver.get("build_s")})
    if result.solved:
        _write(out, result, sample(result, args.rate), (a, samples_a, source), (b, samples_b, target))
        summary["out"] = str(out)
    print(json.dumps(summary, default=_jsonable) if args.json else _human(summary))
    if not result.solved:
        print(f"gaitlib transition: {result.status}: {result.reason}", file=sys.stderr)
        return EXIT_FAILED
    return 0


def _write(out, result, samples, *ends) -> None:
    """T.h5: the transition and the gaits it joins, atomically."""
    from gaitlib.generator.pipeline import gait_provenance
    from gaitlib.library.writer import LibraryWriter

    with LibraryWriter(out, gait_provenance()) as w:
        w.add_families_of((p.family, p.grid) for _, _, p in ends)
        for g, s, p in ends:
            if p.gait_id() not in w.gait_ids():
                w.add_gait(p.gait_id(), g, s, p.family, p.grid)
        w.add_transition(result.spec.gait_id(), result, samples, *(p.gait_id() for _, _, p in ends))


def transition_to_walk(path: str, gait_id: str | None) -> str | None:
    """The transition ``gaitlib simulate`` walks (A, then T, then B): ``gait_id`` when it names a
    transition of ``path``, the file's one transition when no gait is named; None otherwise."""
    from gaitlib.library.reader import Library, LibraryError

    try:
        with Library(path) as lib:
            ids = [t.info.gait_id for t in lib.transitions()]
    except (LibraryError, OSError):
        return None
    if gait_id is not None:
        return gait_id if gait_id in ids else None
    return ids[0] if len(ids) == 1 else None


def simulate_transition_file(args, perturbation, gait_id: str) -> int:
    """``gaitlib simulate T.h5 [--gait T]``: A for ``--strides`` strides (at most 2), T, then B for ``--strides``."""
    from gaitlib.generator.simulate import SimulationError
    from gaitlib.generator.terrain import terrain_from_dict
    from gaitlib.generator.transition_sim import simulate_transition
    from gaitlib.library.reader import Library

    with Library(args.gait_file) as lib:
        (tr,) = [x for x in lib.transitions() if x.info.gait_id == gait_id]
        t = lib.get(tr.info.gait_id)
        spec = t.spec
        ids = [tr.source, tr.target]
        a, b = lib.get(ids[0]), lib.get(ids[1])
    try:
        rep = simulate_transition(a, t, b, terrain_from_dict(spec["terrain"]), strides_a=min(2, args.strides),
                                  strides_b=args.strides, t_b=float(spec["to"].get("time_s", 0.0)),
                                  controller=args.controller, perturbation=perturbation)
    except SimulationError as e:
        raise UsageError(str(e)) from None
    return print_walk(args, rep, {"gait_id": t.gait_id, "from": ids[0], "to": ids[1]})


def print_walk(args, rep, head: dict) -> int:
    """Print a stitched walk's simulation (a transition's A -> T -> B, a route's): ``head``, then its
    figures; the exit code (1: it fell)."""
    out = rep.to_dict()
    summary = {**head, "success": out["success"], "distance_m": out["distance_m"],
               "planned_distance_m": out["planned_distance_m"], "peak_torque_nm": out["peak_torque_nm"],
               "failure_reason": out["failure_reason"], "max_foothold_error_m": out["max_foothold_error_m"],
               "touchdowns_ok": sum(bool(d.get("ok")) for d in out.get("touchdowns") or []),
               "touchdowns_planned": out.get("touchdowns_planned"),
               "controller": out["controller"], "wall_time_s": out["wall_time_s"]}
    print(json.dumps(summary, default=_jsonable) if args.json else _human(summary))
    return 0 if rep.success else EXIT_FAILED

