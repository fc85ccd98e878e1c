#!/bin/sh
# Session script: robustness of the diag sample (stairs up: the dense re-solves), 10 strides, seed 1.
C=${1:-phase}
IDS=$(.venv/bin/python -c "
from gaitlib.library.reader import Library
print(','.join(i.gait_id for i in Library('out/diag.h5').list(status='solved') if not i.gait_id.startswith('stairs-rise+0.0') or i.gait_id.startswith('stairs-rise+0.000')))")
DENSE="out/dense_stairs-rise+0.040-speed0.400.h5 out/dense_stairs-rise+0.040-speed0.600.h5 out/dense_stairs-rise+0.060-speed0.400.h5 out/dense_stairs-rise+0.060-speed0.600.h5"
for opt in "--push 20" "--push -20" "--mass-error 0.05" "--terrain-error 0.005"; do
  tag=$(echo $opt | tr -d ' -')
  .venv/bin/python -m gaitlib.generator.walk_bench out/diag.h5 --gaits $IDS --controllers $C --strides 10 --seed 1 $opt --json out/rob_${C}_${tag}_a.json
  .venv/bin/python -m gaitlib.generator.walk_bench $DENSE --controllers $C --strides 10 --seed 1 $opt --json out/rob_${C}_${tag}_b.json
done
