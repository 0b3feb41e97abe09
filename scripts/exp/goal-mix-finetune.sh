#!/usr/bin/env bash
# A third training phase from the shipped GCBC with `goal_mix` on a quarter of the windows
# (scripts/exp/gcbc-goalmix-finetune.toml), into out/gmft; VARIANT=control trains the same
# phase without the option (scripts/exp/gcbc-finetune-control.toml), into out/gmft-control.
# The data is the shipped GCBC's: play and make-models.sh's two corrective rounds
# (out/corrections-{1,2}; an init_decoder must have been trained on the run's data). If they
# are gone, corrective_data (scripts/exp/common.sh) remakes them byte for byte (about 18 min).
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
. scripts/exp/common.sh
corrective_data models/train-gcbc.toml out
"$BELT" train policy --arch gcbc --config "$cfg" --data "$data" --out "$o/train" --seed 0
install_policy "$o/train" "$o/policy-gcbc"
[ -f "$o/check.json" ] || "$BELT" policy check --model "$o/policy-gcbc" --trials 20 --seed 1 --json > "$o/check.json"
[ "${STAGE:-}" = models ] || exit 0
planning_models "$o"
