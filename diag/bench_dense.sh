#!/bin/sh
# Session script: the walking benchmark on the re-solved (dense riser rows) stairs-up gaits.
while pgrep -f "walk_bench out/diag.h5" > /dev/null; do sleep 5; done
for f in out/dense_stairs-rise*.h5; do
  .venv/bin/python -m gaitlib.generator.walk_bench $f --controllers phase,pd+ff --strides 10 --workers 2 --json $f.bench.json
done
