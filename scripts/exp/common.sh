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
