#!/usr/bin/env bash
# The evaluation behind docs/results.md (committed models, seed 1, 9 replays per plan, 2,500
# samples): Chain-4 (the paper's) and Chain-2, fast methods on 100 chains, the selector
# ablation (bias figure) with the task model on Chain-2, the simulator methods on the first 30
# chains of each draw; then one report per length. Reruns skip what is done.
set -euo pipefail
cd "$(dirname "$0")/.."
BELT=./target/release/belt
CHAINS=${CHAINS:-100}
SIM_CHAINS=${SIM_CHAINS:-30}
OUT=${OUT:-out/eval}
FAST=belt-task,cem-task,lmp,chain-lmp,belt-action
BIAS=belt-task:tdc4,belt-task:tdc8,belt-task:tdc16,belt-task:tdc32,belt-task:tdc128,belt-task:l2,belt-task:uniform
cargo build --release -p belt
mkdir -p "$OUT/chain4" "$OUT/chain2"
"$BELT" eval --length 4 --methods "$FAST" --chains "$CHAINS" --seed 1 --out "$OUT/chain4/fast.jsonl"
"$BELT" eval --length 2 --methods "$FAST" --chains "$CHAINS" --seed 1 --out "$OUT/chain2/fast.jsonl"
"$BELT" eval --length 2 --methods "$BIAS" --chains "$CHAINS" --seed 1 --out "$OUT/chain2/bias.jsonl"
"$BELT" eval --length 4 --methods belt-sim,cem-sim --chains "$SIM_CHAINS" --seed 1 --out "$OUT/chain4/sim.jsonl"
"$BELT" eval --length 2 --methods belt-sim,cem-sim --chains "$SIM_CHAINS" --seed 1 --out "$OUT/chain2/sim.jsonl"
for k in 4 2; do
  "$BELT" report "$OUT"/chain$k/*.jsonl --out "$OUT/chain$k/report"
done
