#!/bin/sh
# Session script: re-solve the diag's stairs-up gaits (cold, the worktree's planner) one at a time.
for g in stairs-rise+0.060-speed0.400 stairs-rise+0.060-speed0.600 stairs-rise+0.040-speed0.400 stairs-rise+0.040-speed0.600; do
  .venv/bin/python diag/margin_solve.py out/diag.h5 $g out/dense_$g.h5
done
