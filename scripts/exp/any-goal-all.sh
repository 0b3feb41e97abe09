#!/usr/bin/env bash
# D_pi with half its goals drawn anywhere in play (`belt rollouts --any-goal-fraction 0.5`) for
# all three of BELT-task's learned parts: the task model, the goal bank and the TDC, with the
# shipped GCBC. docs/results.md tried it for the task model alone (fifth session of
# 2026-12-15); the pad world (belt_learn::pads, docs/extending.md) makes task-model plans
# replay with it. Everything goes to out/exp/ag; the shipped models are not touched. ~10 min on
# 2 cores after `belt play` (about 4 min, skipped when out/play is recorded). A rerun skips
# the recorded data and retrains the models (a resumed training finds its run done), and
# `belt eval` skips the recorded pairs (docs/results.md, 2026-12-24; FRACTION=0.25 ran too).
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${BELT:-}" ]; then
  BELT=./target/release/belt
  cargo build --release -p belt
fi
# FRACTION=f: another any-goal fraction (0.5 by default), into out/exp/ag-f.
fraction=${FRACTION:-0.5}
o=out/exp/ag${FRACTION:+-$FRACTION}
[ -f out/play/play.json ] || "$BELT" play --minutes 900 --seed 0 --out out/play
[ -f $o/rollouts/rollouts.json ] ||
  "$BELT" rollouts --policy models/policy-gcbc --play out/play --count 20000 --any-goal-fraction "$fraction" --seed 0 --out $o/rollouts
"$BELT" train task-model --config models/train-task-model.toml --data $o/rollouts --out $o/tm --seed 0
"$BELT" goals --data $o/rollouts --count 2500 --seed 0 --out $o/goals.json
# The task model and the goal bank from it, the shipped TDC:
"$BELT" eval --methods belt-task,belt-task:uniform --chains 100 --seed 1 \
  --task-model $o/tm/task-model --goals $o/goals.json --out $o/tm-goals.jsonl
# All three:
"$BELT" train tdc --data out/play,$o/rollouts --out $o/tdc --seed 0
"$BELT" eval --methods belt-task,belt-task:uniform --chains 100 --seed 1 \
  --task-model $o/tm/task-model --goals $o/goals.json --tdc $o/tdc/tdc --out $o/all.jsonl
"$BELT" report $o/tm-goals.jsonl --out $o/report-tm-goals
"$BELT" report $o/all.jsonl --out $o/report-all
