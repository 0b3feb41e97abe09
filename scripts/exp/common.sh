# Steps shared by the scripts/exp candidate scripts, sourced from the repository root once
# BELT is set. Finished steps are skipped, as in scripts/make-models.sh.

# corrective_data CONFIG DIR (scripts/recipe.sh): make-models.sh's data with CONFIG.
# shellcheck source=scripts/recipe.sh
. scripts/recipe.sh

# install_policy RUN DEST: the policy of the training run RUN as DEST, drawing actions with
# NOISE_SCALE (scripts/recipe.sh) times the learned noise, as make-models.sh installs it.
# Skipped when DEST exists; an install cut off before `policy configure` is redone.
install_policy() {
  if [ ! -d "$2" ]; then
    rm -rf "$2.partial"
    mkdir -p "$(dirname "$2")"
    cp -r "$1/policy" "$2.partial"
    "$BELT" policy configure --model "$2.partial" --noise-scale "$NOISE_SCALE"
    mv "$2.partial" "$2"
  fi
}

# planning_models DIR: from the policy DIR/policy-gcbc, the models BELT-task plans with, as
# make-models.sh makes them: D_pi (DIR/rollouts), the TDC, the task model and the goal bank.
planning_models() {
  local o=$1
  if [ ! -f "$o/rollouts/rollouts.json" ]; then
    "$BELT" rollouts --policy "$o/policy-gcbc" --play out/play --count 20000 --seed 0 --out "$o/rollouts"
  fi
  "$BELT" train tdc --data "out/play,$o/rollouts" --out "$o/train-tdc" --seed 0
  "$BELT" train task-model --config models/train-task-model.toml --data "$o/rollouts" --out "$o/train-task-model" --seed 0
  "$BELT" goals --data "$o/rollouts" --count 2500 --seed 0 --out "$o/goals.json"
}

# dpi_variant DIR ROLLOUTS-FLAGS...: a D_pi of the shipped GCBC collected with the extra
# `belt rollouts` flags into DIR/rollouts, and from it all three of BELT-task's learned parts:
# the task model (DIR/tm), the goal bank (DIR/goals.json, with goal_fit's measure of it in
# DIR/goal_fit.md) and the TDC (DIR/tdc). BELT-task on the 100 Chain-4 chains of seed 1 runs
# twice: with the new task model and bank and the shipped TDC (DIR/tm-goals.jsonl), then with
# all three (DIR/all.jsonl); each has its report. About 10 min on 2 cores after `belt play`.
# A rerun skips the recorded data and goal_fit's measure, retrains the models (a resumed
# training finds its run done) and skips the recorded pairs.
dpi_variant() {
  local o=$1
  shift
  [ -f out/play/play.json ] || "$BELT" play --minutes 900 --seed 0 --out out/play
  [ -f "$o/rollouts/rollouts.json" ] ||
    "$BELT" rollouts --policy models/policy-gcbc --play out/play --count 20000 "$@" --seed 0 --out "$o/rollouts"
  "$BELT" train task-model --config models/train-task-model.toml --data "$o/rollouts" --out "$o/tm" --seed 0
  "$BELT" goals --data "$o/rollouts" --count 2500 --seed 0 --out "$o/goals.json"
  # goal_fit is an example, so cargo builds it (once) even where BELT is given.
  [ -s "$o/goal_fit.md" ] ||
    cargo run --release -p belt-eval --example goal_fit -- --chains 100 --seed 1 --goals "$o/goals.json" > "$o/goal_fit.md"
  # The task model and the goal bank from it, the shipped TDC:
  "$BELT" eval --methods belt-task,belt-task:uniform --chains 100 --seed 1 \
    --task-model "$o/tm/task-model" --goals "$o/goals.json" --out "$o/tm-goals.jsonl"
  # All three:
  "$BELT" train tdc --data "out/play,$o/rollouts" --out "$o/tdc" --seed 0
  "$BELT" eval --methods belt-task,belt-task:uniform --chains 100 --seed 1 \
    --task-model "$o/tm/task-model" --goals "$o/goals.json" --tdc "$o/tdc/tdc" --out "$o/all.jsonl"
  "$BELT" report "$o/tm-goals.jsonl" --out "$o/report-tm-goals"
  "$BELT" report "$o/all.jsonl" --out "$o/report-all"
}
