#!/usr/bin/env bash
# Regenerate the default models from fixed seeds: play data -> Play-LMP policy (+ the GCBC
# ablation) -> D_pi rollouts -> temporal distance classifier. Outputs: out/play (data, not committed), out/train-{lmp,gcbc} (training runs, losses,
# checkpoints; an interrupted run resumes when this script is rerun), models/policy{,-gcbc}
# (the final policies, committed), out/rollouts + out/train-tdc -> models/tdc, out/rollouts-big +
# out/train-{task,action}-model -> models/{task,action}-model.
set -euo pipefail
cd "$(dirname "$0")/.."
BELT=./target/release/belt
MINUTES=${MINUTES:-180}
cargo build --release -p belt
if [ ! -f out/play/play.json ]; then
  "$BELT" play --minutes "$MINUTES" --seed 0 --out out/play
fi
"$BELT" train policy --arch gcbc --config models/train-gcbc.toml --data out/play --out out/train-gcbc --seed 0
"$BELT" train policy --arch lmp --config models/train-lmp.toml --data out/play --out out/train-lmp --seed 0
# D_pi from the default policy, then the temporal distance classifier on play + D_pi.
if [ ! -f out/rollouts/rollouts.json ]; then
  "$BELT" rollouts --policy out/train-lmp/policy --play out/play --count 3000 --seed 0 --out out/rollouts
fi
"$BELT" train tdc --data out/play,out/rollouts --out out/train-tdc --seed 0
rm -rf models/policy models/policy-gcbc models/tdc
cp -r out/train-lmp/policy models/policy
cp -r out/train-gcbc/policy models/policy-gcbc
cp out/train-lmp/losses.csv models/policy/losses.csv
cp out/train-gcbc/losses.csv models/policy-gcbc/losses.csv
cp -r out/train-tdc/tdc models/tdc
cp out/train-tdc/losses.csv models/tdc/losses.csv
# World models: 20,000 D_pi rollouts (seed 0; rollout k is RNG stream k + 1, so the first 3,000
# are out/rollouts), the task model on them and the action model on play + those rollouts.
if [ ! -f out/rollouts-big/rollouts.json ]; then
  "$BELT" rollouts --policy out/train-lmp/policy --play out/play --count 20000 --seed 0 --out out/rollouts-big
fi
"$BELT" train task-model --config models/train-task-model.toml --data out/rollouts-big --out out/train-task-model --seed 0
"$BELT" train action-model --config models/train-action-model.toml --data out/play,out/rollouts-big --out out/train-action-model --seed 0
rm -rf models/task-model models/action-model
cp -r out/train-task-model/task-model models/task-model
cp out/train-task-model/losses.csv models/task-model/losses.csv
cp -r out/train-action-model/action-model models/action-model
cp out/train-action-model/losses.csv models/action-model/losses.csv
