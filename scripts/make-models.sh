#!/usr/bin/env bash
# shellcheck disable=SC2086 # $TRAIN_ARGS is a list of flags, split on purpose
# Regenerate every default model from fixed seeds (~3 h on 2 cores; GCBC ~55 min, Play-LMP ~65 min):
#   play data (900 simulated minutes)                          -> out/play  (not committed)
#   Play-GCBC round 0 on play; then ROUNDS rounds of corrective play (the scripted skills take
#   over from the latest GCBC policy's own states, `belt corrections`) and GCBC retrained on
#   play + every round's corrections (DAgger-style aggregation, docs/policy.md); the last
#   round's GCBC trained on to GCBC_STEPS steps, then a second phase with goals at most 128
#   steps ahead (~9 min)                                       -> models/policy-gcbc
#   Play-LMP on the same pooled data, its decoder started from that GCBC; one corrective round
#   from that Play-LMP's states, and the Play-LMP trained again with it -> models/policy
#   D_pi: 20,000 rollouts of the GCBC (BELT's default policy)  -> out/rollouts
#   temporal distance classifier (play + D_pi)                 -> models/tdc
#   task model (D_pi) and action model (play + D_pi)           -> models/task-model, models/action-model
#   BELT's 2,500 goal samples drawn from D_pi                  -> models/goals.json
# Each training run resumes when the script is rerun after an interruption; a finished run is
# left as it is, a finished data folder is not recorded again, and an interrupted `belt play`,
# `belt corrections` or `belt rollouts` goes on from what it saved. MINUTES=... changes the
# amount of play, ROUNDS=... the number of correction rounds, CORRECTIONS=... their size,
# GCBC_STEPS=... the shipped GCBC's training length, NOISE_SCALE=... the shipped policies'
# sampling noise scale,
# PLAY_ARGS=... extra `belt play` flags (e.g. "--reach-probability 0.2 --pause-probability 0.1",
# the mix of the models before 2026-12-15).
#
# The GCBC goes into models/ as soon as it is trained (D_pi is its rollouts), the goal samples
# when drawn, and the other models together at the end, so an interrupted run can leave new
# and old models side by side until it is rerun to the end;
# `belt plan` / `belt eval` refuse a task model whose D_pi came from another policy.
#
# WORK=dir puts the data and training runs there instead of out/, and MODELS=dir installs the
# models there instead of models/ (the configurations are read from models/ either way), so a
# retrained set can stand beside the committed one: `belt plan --policy $MODELS/policy-gcbc
# --tdc $MODELS/tdc --task-model $MODELS/task-model --goals $MODELS/goals.json ...`.
# SMALL=1 is the same recipe at toy scale, every step of it (about a minute on 2 cores; the
# models learn little; `make test` runs it): 10 minutes of play, one corrective round of 40
# episodes, 200 steps for every training run (GCBC_STEPS 400), 300 rollouts; each of those
# can still be set (STEPS=... every training run's length, ROLLOUTS=... the size of D_pi).
# Without SMALL or STEPS the training lengths are models/train-*.toml's. Relative WORK and
# MODELS paths are from the repository root.
set -euo pipefail
cd "$(dirname "$0")/.."
WORK=${WORK:-out}
MODELS=${MODELS:-models}
if [ "${SMALL:-0}" = 1 ]; then
  MINUTES=${MINUTES:-10}
  ROUNDS=${ROUNDS:-1}
  CORRECTIONS=${CORRECTIONS:-40}
  STEPS=${STEPS:-200}
  GCBC_STEPS=${GCBC_STEPS:-400}
  ROLLOUTS=${ROLLOUTS:-300}
fi
STEPS=${STEPS:-}
ROLLOUTS=${ROLLOUTS:-20000}
PLAY="$WORK/play"
TRAIN_ARGS=${STEPS:+--steps $STEPS}
# MINUTES, ROUNDS, CORRECTIONS, PLAY_ARGS and NOISE_SCALE: scripts/recipe.sh, sourced below.
GCBC_STEPS=${GCBC_STEPS:-80000}
round_steps=${STEPS:-$(sed -n 's/^steps *= *\([0-9]*\).*/\1/p' models/train-gcbc.toml)}
if [ "$GCBC_STEPS" -lt "$round_steps" ]; then
  echo "error: GCBC_STEPS=$GCBC_STEPS is below the $round_steps steps of each GCBC round (models/train-gcbc.toml or STEPS), which the shipped GCBC continues; give at least $round_steps" >&2
  exit 1
fi
mkdir -p "$WORK" "$MODELS"
# BELT=path runs a binary built before (e.g. a copy, while the tree is being edited).
if [ -z "${BELT:-}" ]; then
  BELT=./target/release/belt
  cargo build --release -p belt
fi
# shellcheck source=scripts/recipe.sh
. scripts/recipe.sh
corrective_data models/train-gcbc.toml "$WORK"
"$BELT" train policy --arch gcbc --config models/train-gcbc.toml --data "$data" --out "$gcbc" --seed 0 $TRAIN_ARGS
# The shipped GCBC (the ablation): the last round's run continued to GCBC_STEPS steps (its
# first 20,000 are the round's, byte for byte; Polyak-averaged GCBCs keep improving with
# length, docs/policy.md).
if [ ! -d "$WORK/train-gcbc" ]; then
  cp -r "$gcbc" "$WORK/train-gcbc.partial"
  mv "$WORK/train-gcbc.partial" "$WORK/train-gcbc"
fi
"$BELT" train policy --arch gcbc --config models/train-gcbc.toml --steps "$GCBC_STEPS" --data "$data" --out "$WORK/train-gcbc" --seed 0
# Its second phase, from $WORK/train-gcbc, with goals at most 128 steps ahead (fewer windows that
# reach back into the skill before the goal's; models/train-gcbc-phase2.toml): 0.739 against
# 0.667 on the goal-reaching benchmark (docs/policy.md).
"$BELT" train policy --arch gcbc --config models/train-gcbc-phase2.toml --data "$data" --out "$WORK/train-gcbc-phase2" --seed 0 --init-decoder "$WORK/train-gcbc/policy" $TRAIN_ARGS
install_model() { # run-folder model-subfolder destination
  rm -rf "$3"
  cp -r "$1/$2" "$3"
  cp "$1/losses.csv" "$3/losses.csv"
}
# The Play-LMP's decoder starts from the shipped GCBC (models/train-lmp.toml `init_decoder`).
# The shipped policies draw their actions with each logistic's scale a quarter of the learned
# one (`belt policy configure`; training and the corrective rounds sample as learned):
# 0.667 / 0.639 on the benchmark for the GCBC / Play-LMP as shipped on 2026-12-15, against
# 0.639 / 0.603 drawing as learned; since 2026-12-17 (the GCBC's second phase, goals at most
# 128 steps ahead) 0.739 / 0.647, and since 2026-12-21 (the Play-LMP's `prior_fraction`)
# 0.739 / 0.694; since the Play-LMP's corrective round 0.739 / 0.731 (docs/policy.md).
install_model "$WORK/train-gcbc-phase2" policy "$MODELS/policy-gcbc"
"$BELT" policy configure --model "$MODELS/policy-gcbc" --noise-scale "$NOISE_SCALE"
"$BELT" train policy --arch lmp --config models/train-lmp.toml --data "$data" --out "$WORK/train-lmp" --seed 0 --init-decoder "$MODELS/policy-gcbc" $TRAIN_ARGS
# One corrective round for the Play-LMP (round ROUNDS+1, from that Play-LMP's own states, drawing
# as learned), then the Play-LMP trained again as above on the data with it. The shipped
# Play-LMP is the second: 0.731 / 0.737 / 0.732 on the benchmark (seeds 1-3) against 0.694 /
# 0.719 / 0.724 for the first (docs/policy.md).
lmp_round=$((ROUNDS + 1))
if [ ! -f "$WORK/corrections-$lmp_round/play.json" ]; then
  "$BELT" corrections --policy "$WORK/train-lmp/policy" --episodes "$CORRECTIONS" --seed "$lmp_round" --out "$WORK/corrections-$lmp_round"
fi
"$BELT" train policy --arch lmp --config models/train-lmp.toml --data "$data,$WORK/corrections-$lmp_round" --out "$WORK/train-lmp-r$lmp_round" --seed 0 --init-decoder "$MODELS/policy-gcbc" $TRAIN_ARGS
# D_pi from the policy BELT plans with by default, the GCBC as installed (goals are its tasks).
if [ ! -f "$WORK/rollouts/rollouts.json" ]; then
  "$BELT" rollouts --policy "$MODELS/policy-gcbc" --play "$WORK/play" --count "$ROLLOUTS" --seed 0 --out "$WORK/rollouts"
fi
"$BELT" train tdc --data "$WORK/play,$WORK/rollouts" --out "$WORK/train-tdc" --seed 0 $TRAIN_ARGS
"$BELT" train task-model --config models/train-task-model.toml --data "$WORK/rollouts" --out "$WORK/train-task-model" --seed 0 $TRAIN_ARGS
"$BELT" train action-model --config models/train-action-model.toml --data "$WORK/play,$WORK/rollouts" --out "$WORK/train-action-model" --seed 0 $TRAIN_ARGS
"$BELT" goals --data "$WORK/rollouts" --count 2500 --seed 0 --out "$MODELS/goals.json"
install_model "$WORK/train-lmp-r$lmp_round" policy "$MODELS/policy"
"$BELT" policy configure --model "$MODELS/policy" --noise-scale "$NOISE_SCALE"
install_model "$WORK/train-tdc" tdc "$MODELS/tdc"
install_model "$WORK/train-task-model" task-model "$MODELS/task-model"
install_model "$WORK/train-action-model" action-model "$MODELS/action-model"
