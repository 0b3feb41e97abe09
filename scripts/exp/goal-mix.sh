#!/usr/bin/env bash
# A candidate GCBC with `goal_mix` (scripts/exp/gcbc-goalmix.toml: half the training goals get
# other objects' states) made by the shipped GCBC's recipe in scripts/make-models.sh (round 0,
# two corrective rounds of 20,000 episodes, 80,000 steps, the second phase), and from its D_pi
# the models BELT-task plans with: TDC, task model, goal bank. Everything goes to out/gm; the
# shipped models are not touched. ~80 min on 2 cores (docs/results.md, 2026-12-22 fourth
# session). Like make-models.sh, a rerun resumes an interrupted step and skips finished ones.
# Then, e.g. (edge_fit keeps the shipped goal bank and task model, so its edges are the same
# as for the shipped GCBC; only the policy differs):
#   cargo run --release -p belt-eval --example edge_fit -- --chains 100 --edges 30 --policy out/gm/policy-gcbc
#   belt eval --methods belt-task:tdc64,belt-task:uniform --chains 100 --seed 1 --policy out/gm/policy-gcbc \
#     --tdc out/gm/train-tdc/tdc --task-model out/gm/train-task-model/task-model --goals out/gm/goals.json --out out/gm/chain4.jsonl
set -euo pipefail
cd "$(dirname "$0")/../.."
# BELT=path runs a binary built before (e.g. a copy, while the tree is being edited).
if [ -z "${BELT:-}" ]; then
  BELT=./target/release/belt
  cargo build --release -p belt
fi
# VARIANT=busy: the same with windows that moved no object left unmixed
# (scripts/exp/gcbc-goalmix-busy*.toml), into out/gm-busy.
suffix=${VARIANT:+-$VARIANT}
o=out/gm$suffix
cfg=scripts/exp/gcbc-goalmix$suffix.toml
phase2=scripts/exp/gcbc-goalmix$suffix-phase2.toml
train_gcbc() { # config data out [extra flags]
  "$BELT" train policy --arch gcbc --config "$1" --data "$2" --out "$3" --seed 0 "${@:4}"
}
. scripts/exp/common.sh
corrective_data "$cfg" "$o"
train_gcbc "$cfg" "$data" "$gcbc"
if [ ! -d "$o/train-gcbc" ]; then
  cp -r "$gcbc" "$o/train-gcbc.partial"
  mv "$o/train-gcbc.partial" "$o/train-gcbc"
fi
train_gcbc "$cfg" "$data" "$o/train-gcbc" --steps 80000
train_gcbc "$phase2" "$data" "$o/train-gcbc-phase2"
install_policy "$o/train-gcbc-phase2" "$o/policy-gcbc"
planning_models "$o"
