"""The ``gaitlib`` command: solve, simulate, transition, plan, build, info, query, export, verify, serve.

Every subcommand validates its options and exits with status 2 and a message naming
the bad option and the valid values; a failed solve exits 1 and leaves no file; a query
whose grid cell has a corner that did not walk in its simulation exits 1 naming it
(unless ``--allow-uncertified``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from gaitlib.cli_common import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_USAGE,
    EXTRAS,
    UsageError,
    _dest,
    _human,
    _jsonable,
    _open_library,
    writable_path,
)
from gaitlib.cli_library import cmd_certify, cmd_export, cmd_info, cmd_query, cmd_verify
from gaitlib.cli_plan import add_plan_command, plan_to_walk, simulate_plan_file
from gaitlib.cli_transition import add_transition_command, simulate_transition_file, transition_to_walk
from gaitlib.generator.families import FAMILIES, SPEED, Axis, family, names, terrain_axes

TERRAIN_DURATION = [0.6, 1.2]  # s: ``solve --terrain`` on a family with a terrain axis, unless --duration


def _floats(text: str, n: int, name: str) -> tuple[float, ...]:
    parts = [p for p in text.split(",") if p.strip()]
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        raise UsageError(f"{name} must be {n} comma-separated numbers, got {text!r}") from None
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise UsageError(f"{name} must be {n} comma-separated finite numbers, got {text!r}")
    return vals


def spec_from_args(args) -> GaitSpec:  # noqa: F821
    from gaitlib.generator.spec import EXPERIMENTS, GaitSpec, SpecError
    from gaitlib.generator.terrain import TerrainError

    try:
        if args.experiment:
            if args.experiment not in EXPERIMENTS:
                raise UsageError(f"--experiment {args.experiment!r} is not one of {sorted(EXPERIMENTS)}")
            base = EXPERIMENTS[args.experiment].to_dict()
        else:
            base = GaitSpec().to_dict()
        if args.terrain:
            fam = family(args.terrain)
            t = {"kind": fam.name}  # a family's terrain kind is its name
            for p in (fam.axis, fam.fixed):
                if p is not None:  # the option's value, else the family's seed (axis) or default (fixed)
                    value = getattr(args, _dest(p))
                    t[p.name] = value if value is not None else (p.seed if isinstance(p, Axis) else p.default)
            base["terrain"] = t
            if fam.axis is not None and not args.duration:
                base["duration"] = list(TERRAIN_DURATION)
        if args.speed is not None:
            base["speed"] = args.speed
        if args.speed_mode:
            base["speed_mode"] = args.speed_mode
        if args.knots:
            parts = _floats(args.knots, 3, "--knots")
            if not all(p.is_integer() for p in parts):
                raise UsageError(f"--knots must be three integers, got {args.knots!r}")
            base["knots"] = [int(p) for p in parts]
        if args.duration:
            base["duration"] = list(_floats(args.duration, 2, "--duration"))
        if args.solver:
            base["solver"] = args.solver
        if args.max_iterations is not None:
            base["max_iterations"] = args.max_iterations
        return GaitSpec.from_dict(base)
    except (SpecError, TerrainError) as e:
        raise UsageError(str(e)) from None


def cmd_solve(args) -> int:
    spec = spec_from_args(args)
    if not math.isfinite(args.rate) or not 1 <= args.rate <= 10000:
        raise UsageError(f"--rate {args.rate} is outside the valid range [1, 10000] Hz")
    out = writable_path("--out", args.out) if args.out else None
    from gaitlib.generator.pipeline import gait_provenance, solve_gait

    result, samples = solve_gait(spec, rate_hz=args.rate, simulate=args.simulate)
    summary = result.summary()
    if result.solved and out is not None:
        from gaitlib.library.writer import write_single_gait_file

        write_single_gait_file(out, result, samples, gait_provenance())
        summary["out"] = str(out)
    if args.json:
        print(json.dumps(summary, default=_jsonable))
    else:
        print(_human(summary))
    if not result.solved:
        print(f"gaitlib solve: {result.status}: {result.reason}", file=sys.stderr)
        return EXIT_FAILED
    return 0


def _open_gait(path: str, gait_id: str | None):
    from gaitlib.library.reader import Library, LibraryError

    p = Path(path)
    if not p.is_file():
        raise UsageError(f"GAIT_FILE {path!r} does not exist or is not a file")
    try:
        lib = Library(p)
    except LibraryError as e:
        raise UsageError(f"GAIT_FILE {path!r}: {e}") from None
    infos = lib.list()
    ids = [i.gait_id for i in infos]
    if gait_id is None:
        solved = [i.gait_id for i in infos if i.status == "solved"]
        if len(solved) != 1:
            raise UsageError(f"{path} holds {len(solved)} solved gaits: name one with --gait (valid: {ids})")
        gait_id = solved[0]
    if gait_id not in ids:
        raise UsageError(f"--gait {gait_id!r} is not in {path}; valid: {ids}")
    g = lib.get(gait_id)
    if g.status != "solved" or not g.has_arrays:
        raise UsageError(f"gait {gait_id} is {g.status} ({g.reason}): nothing to simulate")
    return g


def _perturbation(args):
    """The --push/--mass-error/--terrain-error/--seed options as a Perturbation (each range checked)."""
    from gaitlib.generator.sim_model import MASS_ERROR_RANGE, PUSH_RANGE, TERRAIN_ERROR_RANGE, Perturbation

    for opt, val, (lo, hi), unit in (("--push", args.push, PUSH_RANGE, " N"),
                                     ("--mass-error", args.mass_error, MASS_ERROR_RANGE, ""),
                                     ("--terrain-error", args.terrain_error, TERRAIN_ERROR_RANGE, " m")):
        if not math.isfinite(val) or not lo <= val <= hi:
            raise UsageError(f"{opt} {val!r} is outside the valid range [{lo:g}, {hi:g}]{unit}")
    if args.seed < 0:
        raise UsageError(f"--seed {args.seed} is outside the valid range [0, inf)")
    if args.push and args.strides < 2:
        raise UsageError(f"--push acts at mid-stance of stride 2: it needs --strides >= 2, got {args.strides}")
    return Perturbation(push_n=args.push, mass_error=args.mass_error, terrain_error_m=args.terrain_error,
                        seed=args.seed)


def cmd_simulate(args) -> int:
    from gaitlib.generator.control import CONTROLLERS
    from gaitlib.generator.sim_eval import plot_tracking
    from gaitlib.generator.simulate import SimulationError, simulate
    from gaitlib.generator.terrain import terrain_from_dict

    if args.controller not in CONTROLLERS:
        raise UsageError(f"--controller {args.controller!r} is not one of {list(CONTROLLERS)}")
    if args.strides < 1 or args.strides > 100:
        raise UsageError(f"--strides {args.strides} is outside the valid range [1, 100]")
    perturbation = _perturbation(args)
    if args.gait is None and plan_to_walk(args.gait_file):  # the route, end to end
        return simulate_plan_file(args, perturbation)
    transition = transition_to_walk(args.gait_file, args.gait)
    if transition is not None:  # A, then T, then B
        return simulate_transition_file(args, perturbation, transition)
    g = _open_gait(args.gait_file, args.gait)
    try:
        rep = simulate(
            g.samples, terrain_from_dict(g.spec["terrain"]), tuple(g.stride), strides=args.strides,
            controller=args.controller, footholds=g.footholds, stance=g.stance, perturbation=perturbation,
        )
    except SimulationError as e:
        raise UsageError(str(e)) from None
    out = rep.to_dict()
    summary = {
        "gait_id": g.gait_id,
        "success": out["success"],
        "strides": out["strides"],
        "strides_completed": out["strides_completed"],
        "distance_m": out["distance_m"],
        "planned_distance_m": out["planned_distance_m"],
        "tracking_rms_rad": out["tracking_rms_rad"],
        "max_tracking_error_rad": max(out["tracking_max_rad"].values()) if out["tracking_max_rad"] else None,
        "peak_torque_nm": out["peak_torque_nm"],
        "failure_reason": out["failure_reason"],
        "controller": out["controller"],
        "max_foothold_error_m": out["max_foothold_error_m"],
        "perturbation": out["perturbation"],
        "wall_time_s": out["wall_time_s"],
    }
    if args.plot:
        files = plot_tracking(rep, args.plot, stem=f"{g.gait_id}_{args.controller.replace('+', '')}")
        summary["plots"] = [str(f) for fs in files.values() for f in fs]
    print(json.dumps(summary, default=_jsonable) if args.json else _human(summary))
    return 0 if rep.success else EXIT_FAILED


# ------------------------------------------------------------------ build / info / query
def cmd_build(args) -> int:
    from gaitlib.generator.build import SweepError, build, load_preset, load_sweep, reusable
    from gaitlib.generator.build.checkpoints import CheckpointError
    from gaitlib.generator.build.executors import SchedulerUnreachable

    if (args.sweep is None) == (args.preset is None):
        raise UsageError("give a SWEEP.toml file or --preset NAME (exactly one)")
    if args.workers is not None and not 1 <= args.workers <= 256:
        raise UsageError(f"--workers {args.workers} is outside the valid range [1, 256]")
    if Path(args.out).is_dir():
        raise UsageError(f"--out {args.out!r} is a directory; give a file name such as lib.h5")
    what = "--preset" if args.preset else "SWEEP"
    try:
        sweep = load_preset(args.preset) if args.preset else load_sweep(args.sweep)
    except SweepError as e:
        raise UsageError(f"{what}: {e}") from None
    except UnicodeDecodeError as e:
        raise UsageError(f"{what} {args.sweep!r} is not UTF-8 text (byte 0x{e.object[e.start]:02x} at offset "
                         f"{e.start}): a sweep is a TOML file") from None
    except OSError as e:
        raise UsageError(f"{what} {args.sweep!r} cannot be read: {e.strerror or e}") from None
    out = writable_path("--out", args.out)
    if not args.reuse and not _confirmed(sweep, out, args):
        return EXIT_USAGE
    if args.reuse:
        why = reusable(sweep, out)
        if why is None:
            print(f"reusing {out}: a valid library of sweep {sweep.name!r} for this robot", file=sys.stderr)
            return 0
        print(f"building {out}: {why}", file=sys.stderr)
    try:
        rep = build(sweep, out, workers=args.workers or 1, scheduler=args.scheduler, resume=args.resume,
                    progress=not args.no_progress)
    except (SweepError, SchedulerUnreachable) as e:
        raise UsageError(str(e)) from None
    except CheckpointError as e:
        print(f"gaitlib build: error: {e}", file=sys.stderr)
        return EXIT_FAILED
    if args.json:
        print(json.dumps(rep.to_dict(), default=_jsonable))
    else:
        print(rep.table())
        print(f"library: {rep.out}" + (f" (the gaits finished so far; {out} is left as it was)"
                                        if rep.interrupted else ""))
    return EXIT_INTERRUPTED if rep.interrupted else 0


def _confirmed(sweep, out: Path, args) -> bool:
    """A sweep over the size threshold (``generator.build.run.CONFIRM_*``) starts only with ``--yes``;
    either way its estimated time is printed."""
    from gaitlib.generator.build.run import (
        CONFIRM_GAITS,
        CONFIRM_HOURS,
        WORKER_S_PER_GAIT,
        WORKER_S_PER_TRANSITION,
        estimate,
    )

    e = estimate(sweep, out, args.workers or 1)
    where = "on the Dask scheduler" if args.scheduler else f"with {e['workers']} worker(s)"
    trans, rate = "", f"{WORKER_S_PER_GAIT:g} s of one worker per gait (the nightly preset's rate)"
    if e["transitions"]:
        trans = f" and {e['transitions']} transitions ({e['transitions_left']} to solve)"
        rate += f", {WORKER_S_PER_TRANSITION:g} s per transition"
    print(f"gaitlib build: sweep {sweep.name!r} has {e['gaits']} gaits ({e['left']} to solve){trans}: about "
          f"{e['hours']:.1f} h {where} at {rate}", file=sys.stderr)
    if not e["ask"] or args.yes:
        return True
    print(f"gaitlib build: error: more than {CONFIRM_GAITS} gaits or {CONFIRM_HOURS:g} h: pass --yes to start it "
          "(or --workers N to spread it)", file=sys.stderr)
    return False


def cmd_serve(args) -> int:
    for opt, port in (("--port", args.port), ("--viser-port", args.viser_port)):
        if not 1 <= port <= 65535:
            raise UsageError(f"{opt} {port} is outside the valid range [1, 65535]")
    if not args.no_viewer and args.port == args.viser_port:
        raise UsageError(f"--port and --viser-port are both {args.port}; give them different ports")
    _open_library(args.library).close()  # a clear error before anything starts
    try:
        from gaitlib.server.run import serve
    except ImportError as e:
        raise UsageError(f"the server needs the web stack: pip install 'gaitlib[server]' ({e})") from None
    try:
        serve(args.library, host=args.host, port=args.port, viser_port=None if args.no_viewer else args.viser_port,
              access_log=args.access_log, allowed_host=args.allowed_host or (), warm_solvers=not args.cold_solvers)
    except OSError as e:
        raise UsageError(str(e)) from None
    except KeyboardInterrupt:  # uvicorn re-raises Ctrl-C after its graceful shutdown
        pass
    return 0


def _reading_command(sub, name: str, help: str, func) -> None:
    """A subcommand that reads one library and prints text or, with ``--json``, one JSON object."""
    c = sub.add_parser(name, help=help)
    c.add_argument("library", metavar="LIB.h5")
    c.add_argument("--json", action="store_true", help="print one JSON object")
    c.set_defaults(func=func)


def _add_library_commands(sub) -> None:
    from gaitlib.library.export import FORMATS
    b = sub.add_parser("build", help="solve a sweep (TOML file or preset) into a gait library")
    b.add_argument("sweep", nargs="?", metavar="SWEEP.toml", help="the sweep definition")
    b.add_argument("--preset", help="a shipped sweep (library/presets/): quick, nightly, walk_sample, ...")
    b.add_argument("--out", required=True, help="the library file to write (replaced atomically)")
    b.add_argument("--workers", type=int, help="local worker processes (default 1)")
    b.add_argument("--scheduler", help="Dask scheduler address, or 'local' for a LocalCluster")
    b.add_argument("--resume", action="store_true", help="resume from <out>.parts/ (automatic when it exists)")
    b.add_argument("--reuse", action="store_true",
                   help="keep --out as it is if it is a valid library of this sweep for this robot")
    b.add_argument("--no-progress", action="store_true", help="no progress bar")
    b.add_argument("--yes", action="store_true",
                   help="start a sweep over 2000 gaits or 12 h estimated (else: print the estimate and exit 2)")
    b.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    b.set_defaults(func=cmd_build)

    _reading_command(sub, "info", "coverage, failures and figures of a library", cmd_info)

    q = sub.add_parser("query", help="an interpolated gait from a library")
    q.add_argument("library", metavar="LIB.h5")
    q.add_argument("--family", required=True)
    for a in terrain_axes().values():
        q.add_argument(a.option, type=float, dest=_dest(a), help=a.label())
    q.add_argument(SPEED.option, type=float, required=True, help=SPEED.unit)
    q.add_argument("--rate", type=float, default=100.0, help="output rate, Hz")
    q.add_argument("--csv", help="write the trajectory here (t, q, v, u, forces)")
    q.add_argument("--allow-uncertified", action="store_true",
                   help="blend corners that did not walk in their simulation (else: exit 1 naming them)")
    q.add_argument("--check", action="store_true",
                   help="run the independent dense check on the answer at its exact point (solve extra)")
    q.add_argument("--polish", action="store_true",
                   help="solve DIRCON at the exact point, warm-started from the blend, and answer with that gait "
                        "once its check passed (seconds; solve extra); exit 1 saying why when it cannot")
    q.add_argument("--time-limit", type=float, default=60.0, help="polish: seconds for all warm starts together")
    q.add_argument("--json", action="store_true", help="print one JSON object")
    q.set_defaults(func=cmd_query)

    e = sub.add_parser("export", help="a gait or an interpolated blend in a controller format (ROS 2 "
                                      "JointTrajectory JSON, CSV with units, .npz, MATLAB .mat, Bezier per mode)")
    e.add_argument("library", metavar="LIB.h5")
    e.add_argument("--gait", help="a stored gait id (its exact trajectory)")
    e.add_argument("--family", help="a family, with its point: an interpolated blend")
    for a in terrain_axes().values():
        e.add_argument(a.option, type=float, dest=_dest(a), help=a.label())
    e.add_argument(SPEED.option, type=float, help=f"{SPEED.unit} (with --family)")
    e.add_argument("--format", required=True, choices=list(FORMATS),
                   help="the output format (library/export.py)")
    e.add_argument("--rate", type=float, default=100.0, help="sample rate, Hz, in [1, 10000] (blends: [1, 2000])")
    e.add_argument("--degree", type=int, default=5, help="bezier: the polynomials' degree, in [1, 12]")
    e.add_argument("--out", required=True, help="the file to write (written beside and renamed)")
    e.add_argument("--allow-uncertified", action="store_true",
                   help="blend corners that did not walk in their simulation (else: exit 1 naming them)")
    e.add_argument("--json", action="store_true", help="print one JSON object")
    e.set_defaults(func=cmd_export)

    _reading_command(sub, "verify", "read every dataset and check every digest (exit 0 intact, 1 damaged)", cmd_verify)

    c = sub.add_parser("certify", help="check the blends of every grid cell and store the certificates "
                                       "(exit 0 all passed, 1 some failed)")
    c.add_argument("library", metavar="LIB.h5")
    c.add_argument("--strides", type=int, default=10, help="strides the centre of each cell walks (default 10)")
    c.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    c.add_argument("--json", action="store_true", help="print one JSON object")
    c.set_defaults(func=cmd_certify)

    v = sub.add_parser("serve", help="serve a library: REST API, browser page and 3D viewer")
    v.add_argument("library", metavar="LIB.h5")
    v.add_argument("--host", default="127.0.0.1", help="interface to bind (default 127.0.0.1: this machine only)")
    v.add_argument("--port", type=int, default=8000, help="HTTP port of the API and the page")
    v.add_argument("--viser-port", type=int, default=8080, help="port of the viser 3D viewer")
    v.add_argument("--no-viewer", action="store_true", help="serve the API and the page without the 3D viewer")
    v.add_argument("--cold-solvers", action="store_true",
                   help="do not build the polish solvers at start (the first polish of each family builds its own)")
    v.add_argument("--access-log", action="store_true", help="log every request")
    v.add_argument("--allowed-host", action="append", metavar="NAME",
                   help="a host name clients may use (the Host header; repeatable). Default: localhost, 127.0.0.1, "
                        "::1 and --host; others get a 400 (against DNS rebinding). '*': any")
    v.set_defaults(func=cmd_serve)


def build_parser() -> argparse.ArgumentParser:
    try:
        from gaitlib.generator.spec import SOLVERS
    except ImportError:  # the reader-only install: ``solve`` names the extra when it runs
        SOLVERS = None

    p = argparse.ArgumentParser(prog="gaitlib", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    s = sub.add_parser("solve", help="solve one gait (a paper experiment or explicit terrain and speed)")
    experiments = [e for f in FAMILIES.values() for e, _ in f.experiments]
    s.add_argument("--experiment", help=f"a preset: {', '.join(experiments)}")
    s.add_argument("--terrain", choices=names(), help="explicit terrain kind")
    for f in FAMILIES.values():
        for prm in (f.axis, f.fixed):
            if prm is not None:
                lo, hi = prm.range
                extra = f", in [{lo:g}, {hi:g}]" if isinstance(prm, Axis) else ""
                s.add_argument(prm.option, type=float, dest=_dest(prm), help=prm.label() + extra)
    s.add_argument(SPEED.option, type=float, help=f"{SPEED.label()}, in [{SPEED.range[0]:g}, {SPEED.range[1]:g}]")
    s.add_argument("--speed-mode", choices=["equal", "min"], help="speed as equality or lower bound")
    s.add_argument("--knots", help="knots per mode, e.g. 10,20,10")
    s.add_argument("--duration", help="total duration bounds, s, e.g. 0.6,1.0")
    s.add_argument("--solver", choices=list(SOLVERS) if SOLVERS else None)
    s.add_argument("--max-iterations", type=int)
    s.add_argument("--rate", type=float, default=100.0, help="sample rate of the stored gait, Hz")
    s.add_argument("--simulate", action="store_true", help="also run the closed-loop simulation check")
    s.add_argument("--out", help="write the gait to this HDF5 file (library layout, one gait)")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.set_defaults(func=cmd_solve)

    m = sub.add_parser("simulate", help="walk a gait file in a Drake physics simulation under joint tracking control")
    m.add_argument("gait_file", metavar="GAIT_FILE")
    m.add_argument("--gait", help="gait id (when the file holds more than one)")
    m.add_argument("--strides", type=int, default=5, help="strides to walk, in [1, 100]")
    m.add_argument("--controller", default="phase",
                   help="phase (default: PD + planned torque indexed by the robot's progress, steps switched on "
                        "touchdown), pd+ff (the same on the clock) or pd (the paper's plain PD)")
    m.add_argument("--push", type=float, default=0.0, metavar="NEWTONS",
                   help="horizontal push on the torso for 0.1 s at mid-stance of stride 2, in [-500, 500] N")
    m.add_argument("--mass-error", type=float, default=0.0, metavar="FRACTION",
                   help="every link's mass scaled by 1 +- FRACTION (sign per link from --seed), in [0, 0.5]")
    m.add_argument("--terrain-error", type=float, default=0.0, metavar="METRES",
                   help="every tread's height offset by a seeded value within +- METRES, in [0, 0.05]")
    m.add_argument("--seed", type=int, default=0, help="seed of the mass and terrain errors, >= 0")
    m.add_argument("--plot", metavar="DIR", help="write the tracking plots (PNG and SVG) here")
    m.add_argument("--json", action="store_true", help="print one JSON object")
    m.set_defaults(func=cmd_simulate)
    add_transition_command(sub)
    add_plan_command(sub)
    _add_library_commands(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ModuleNotFoundError as e:
        extra = EXTRAS.get((e.name or "").split(".")[0])
        if extra is None:
            raise
        print(f"gaitlib {args.command} needs the {extra} extra: pip install 'gaitlib[{extra}]' "
              f"({e.name} is not installed)", file=sys.stderr)
        return EXIT_USAGE
    except UsageError as e:
        print(f"gaitlib {args.command}: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except Exception as e:  # a damaged library met after opening (a gait's digest or checksum), or the
        from gaitlib.library.reader import LibraryError  # system refusing a read or a write: a named error

        if not isinstance(e, (LibraryError, OSError)):
            raise
        print(f"gaitlib {args.command}: error: {type(e).__name__}: {e}", file=sys.stderr)
        return EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
