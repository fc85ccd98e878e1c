#!/bin/sh
# Session script: the terrain-error robustness run alone (after the start-on-its-tread fix).
IDS=$(.venv/bin/python -c "
from gaitlib.library.reader import Library
print(','.join(i.gait_id for i in Library('out/diag.h5').list(status='solved') if not i.gait_id.startswith('stairs-rise+0.0') or i.gait_id.startswith('stairs-rise+0.000')))")
DENSE="out/dense_stairs-rise+0.040-speed0.400.h5 out/dense_stairs-rise+0.040-speed0.600.h5 out/dense_stairs-rise+0.060-speed0.400.h5 out/dense_stairs-rise+0.060-speed0.600.h5"
.venv/bin/python -m gaitlib.generator.walk_bench out/diag.h5 --gaits $IDS --controllers phase,pd+ff --strides 10 --seed 1 --terrain-error 0.005 --json out/rob2_terrain_a.json
.venv/bin/python -m gaitlib.generator.walk_bench $DENSE --controllers phase,pd+ff --strides 10 --seed 1 --terrain-error 0.005 --json out/rob2_terrain_b.json
