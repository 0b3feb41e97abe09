#!/usr/bin/env bash
# A third training phase from the shipped GCBC with `goal_mix` on a quarter of the windows
# (scripts/exp/gcbc-goalmix-finetune.toml), into out/gmft; VARIANT=control trains the same
# phase without the option (scripts/exp/gcbc-finetune-control.toml), into out/gmft-control.
# The data is the shipped GCBC's: play and make-models.sh's two corrective rounds
# (out/corrections-{1,2}; an init_decoder must have been trained on the run's data). If they
# are gone, the commands below remake them byte for byte (about 18 min on 2 cores).
# Then the goal reaching check, and (STAGE=models) D_pi, TDC, task model and goal bank as in
# goal-mix.sh. A rerun resumes an interrupted step and skips finished ones.
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${BELT:-}" ]; then
  BELT=./target/release/belt
  cargo build --release -p belt
fi
if [ "${VARIANT:-}" = control ]; then
  o=out/gmft-control cfg=scripts/exp/gcbc-finetune-control.toml
else
  o=out/gmft cfg=scripts/exp/gcbc-goalmix-finetune.toml
fi
[ -f out/play/play.json ] || "$BELT" play --minutes 900 --seed 0 --out out/play
gcbc=models/train-gcbc.toml
"$BELT" train policy --arch gcbc --config $gcbc --data out/play --out out/train-gcbc-r0 --seed 0
[ -f out/corrections-1/play.json ] ||
  "$BELT" corrections --policy out/train-gcbc-r0/policy --episodes 20000 --seed 1 --out out/corrections-1
"$BELT" train policy --arch gcbc --config $gcbc --data out/play,out/corrections-1 --out out/train-gcbc-r1 --seed 0
[ -f out/corrections-2/play.json ] ||
  "$BELT" corrections --policy out/train-gcbc-r1/policy --episodes 20000 --seed 2 --out out/corrections-2
data=out/play,out/corrections-1,out/corrections-2
"$BELT" train policy --arch gcbc --config "$cfg" --data "$data" --out "$o/train" --seed 0
rm -rf "$o/policy-gcbc"
cp -r "$o/train/policy" "$o/policy-gcbc"
"$BELT" policy configure --model "$o/policy-gcbc" --noise-scale 0.25
[ -f "$o/check.json" ] || "$BELT" policy check --model "$o/policy-gcbc" --trials 20 --seed 1 --json > "$o/check.json"
[ "${STAGE:-}" = models ] || exit 0
if [ ! -f "$o/rollouts/rollouts.json" ]; then
  "$BELT" rollouts --policy "$o/policy-gcbc" --play out/play --count 20000 --seed 0 --out "$o/rollouts"
fi
"$BELT" train tdc --data "out/play,$o/rollouts" --out "$o/train-tdc" --seed 0
"$BELT" train task-model --config models/train-task-model.toml --data "$o/rollouts" --out "$o/train-task-model" --seed 0
"$BELT" goals --data "$o/rollouts" --count 2500 --seed 0 --out "$o/goals.json"
