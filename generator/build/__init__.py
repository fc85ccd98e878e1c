"""Builds: many GaitSpecs on a grid, solved with continuation into one library file.

The parts, in the order a build uses them:

* ``definition``: the sweep (TOML) read and validated (``Sweep``, ``FamilySweep``,
  ``GridPoint``, ``SweepError``; ``load_sweep``, ``load_preset``, ``parse_sweep``);
* ``planner``: the continuation order (``Planner``, ``continuation_order``);
* ``task``: the worker task, its solver passed in (``solve_task``, ``Solver``, ``DirconSolver``);
* ``executors``: a process pool or Dask behind one protocol (``Executor``, ``make_executor``);
* ``checkpoints``: ``<out>.parts/``, resuming, ``reusable``;
* ``run``: the build itself and its report (``build``, ``BuildReport``);
* ``refine``: adaptive refinement after certification (failed cells' midpoints, the budget);
* ``records``: what a build holds per gait (the spot for the typed ``GaitRecord``).

What a terrain family is comes from ``generator.families``.
"""

from gaitlib.generator.build.checkpoints import partial_path, parts_dir, reusable
from gaitlib.generator.build.definition import (
    FamilySweep,
    GridPoint,
    Sweep,
    SweepError,
    TransitionPair,
    load_preset,
    load_sweep,
    parse_sweep,
    presets,
)
from gaitlib.generator.build.executors import DaskExecutor, Executor, PoolExecutor, make_executor
from gaitlib.generator.build.planner import TERRAIN_AXIS_WEIGHT, WARM_STARTS, Planner, continuation_order
from gaitlib.generator.build.run import BuildReport, build
from gaitlib.generator.build.task import DirconSolver, Solver, solve_task

__all__ = [
    "TERRAIN_AXIS_WEIGHT", "WARM_STARTS", "BuildReport", "DaskExecutor", "DirconSolver", "Executor", "FamilySweep",
    "GridPoint", "PoolExecutor", "Planner", "Solver", "Sweep", "SweepError", "TransitionPair", "build", "continuation_order",
    "load_preset", "load_sweep", "make_executor", "parse_sweep", "partial_path", "parts_dir", "presets",
    "reusable", "solve_task",
]
