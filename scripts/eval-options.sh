#!/usr/bin/env bash
# The measurements of the planning and execution options that are not in the paper
# (docs/results.md, "Second session of 2026-12-17: aimed goals and replanning"): BELT-task with progress-first selection, 100 aim draws and
# composed tasks, each edge aimed at the next task held up to 16x its duration, with and
# without replanning (at most 4 replans per execution); Chain-4 and Chain-2, 100 chains,
# seed 1, committed models; then one report per length. Reruns skip what is done.
set -euo pipefail
cd "$(dirname "$0")/.."
BELT=./target/release/belt
CHAINS=${CHAINS:-100}
OUT=${OUT:-out/eval-options}
BASE=belt-task:tdc64+progress+aim100+compose
METHODS="$BASE+hold16,$BASE+replan4+hold16,chain-lmp+hold16"
cargo build --release -p belt
for k in 4 2; do
  mkdir -p "$OUT/chain$k"
  "$BELT" eval --length $k --methods "$METHODS" --chains "$CHAINS" --seed 1 --out "$OUT/chain$k/options.jsonl"
  "$BELT" report "$OUT/chain$k/options.jsonl" --out "$OUT/chain$k/report"
done
