"""Use a gait library from Python: open it, query a blend, plot it, export it, walk it.

    python examples/use_library.py LIB.h5 [--family flat] [--speed 0.52] [--at rise=0.03]
                                          [--out DIR] [--strides 3] [--no-walk]

Steps 1-4 need only the reader-only install (``pip install gaitlib``: numpy and h5py) plus
matplotlib for the plot; step 5, the closed-loop simulation, needs ``gaitlib[solve]`` (Drake).
Without ``--speed`` the query point lies midway between the family's first two speeds (a
real blend of two gaits); other axes take their first value unless ``--at`` gives one.
The README's "Python API" section walks through the same calls.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from gaitlib.library import Library, query
from gaitlib.library import export as X


def point_of(lib: Library, family: str, speed: float | None, at: list[str]) -> tuple[dict[str, float], float]:
    """The query point: ``--at name=value`` pairs, else each terrain axis's first value; the speed
    given, else midway between the first two grid speeds."""
    given = dict(a.split("=", 1) for a in at)
    axes = {a.name: a for a in lib.axes(family)}
    params = {n: float(given.get(n, a.values[0])) for n, a in axes.items() if n != "speed"}
    speeds = axes["speed"].values
    return params, speed if speed is not None else float(np.mean(speeds[:2]))


def plot(blend, corners: list, path: Path) -> Path:
    """The blend's knee angles and torques over phase beside its source gaits', stance shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    phase = lambda tr: (tr.t - tr.t[0]) / tr.duration
    for tr, label, style in [(c, gid, ":") for gid, c in corners] + [(blend, "blend", "-")]:
        for joint, colour in (("left_knee", "tab:blue"), ("right_knee", "tab:orange")):
            axes[0].plot(phase(tr), tr.q[:, tr.q_names.index(joint)], style, color=colour, label=f"{label} {joint}")
            axes[1].plot(phase(tr), tr.u[:, tr.u_names.index(joint)], style, color=colour)
    starts = np.r_[0.0, (blend.touchdowns - blend.t[0]) / blend.duration, 1.0]
    for m, side in enumerate(blend.stance):  # the stance side of each mode
        for ax in axes:
            ax.axvspan(starts[m], starts[m + 1], color="0.9" if side == "left" else "1.0", zorder=0)
    axes[0].set_ylabel("knee angle [rad]")
    axes[1].set_ylabel("knee torque [N m]")
    axes[1].set_xlabel("phase (grey: left stance)")
    axes[0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def walk(lib: Library, blend, strides: int) -> dict:
    """Walk the blend in Drake's physics simulation under the phase controller (needs gaitlib[solve])."""
    from gaitlib.generator.simulate import simulate
    from gaitlib.generator.terrain import terrain_from_dict

    terrain = terrain_from_dict(lib.get(blend.sources[0][0]).spec["terrain"])
    rep = simulate(blend, terrain, tuple(blend.stride), strides=strides, stance=blend.stance)
    return {"walked": rep.success, "strides_completed": rep.strides_completed, "failure_reason": rep.failure_reason,
            "distance_m": rep.distance_m}


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("library", metavar="LIB.h5")
    p.add_argument("--family", default="flat")
    p.add_argument("--speed", type=float)
    p.add_argument("--at", action="append", default=[], metavar="AXIS=VALUE", help="a terrain axis value")
    p.add_argument("--out", default="out/example", help="directory for the plot and the exports")
    p.add_argument("--strides", type=int, default=3)
    p.add_argument("--no-walk", action="store_true", help="skip the simulation (no Drake needed)")
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    report: dict = {}
    with Library(args.library) as lib:  # 1. open: validated, index digest checked
        print(lib)
        params, speed = point_of(lib, args.family, args.speed, args.at)
        # 2. query: the corners of the grid cell blended mode by mode, sampled at 200 Hz.  A cell whose
        # certificate failed (or a library never certified) raises CellNotCertified; this example asks
        # anyway and prints the certificate, as a controller must not.
        blend = query(lib, args.family, params, speed, rate_hz=200.0, allow_uncertified=True)
        print(f"certificate: passed={blend.certificate.passed} {list(blend.certificate.failures)}")
        print(f"blend of {blend.sources} at {blend.point}: {blend.duration:.3f} s, {blend.speed:.3f} m/s, "
              f"stance {blend.stance}")
        # each source gait's exact trajectory (the solver's polynomials) at the same rate
        corners = [(gid, lib.get(gid).trajectory().at(200.0)) for gid, _ in blend.sources]
        report["plot"] = str(plot(blend, corners, out / "blend.png"))  # 3. plot
        # 4. export, in every controller format, at 1 kHz: the blend is a function of time
        # (blend.trajectory(), the interface of a gait's exact trajectory), sampled at any rate
        dense = blend.trajectory().at(1000.0)
        meta = X.export_meta(lib, dense)
        report["exports"] = [str(X.write(out / f"blend{X.SUFFIXES[f]}", dense, f, meta)) for f in X.FORMATS]
        report["sources"], report["samples"] = blend.sources, dense.n
        if not args.no_walk:  # 5. walk it
            report["walk"] = walk(lib, blend, args.strides)
    print(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    main()
