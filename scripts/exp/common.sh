# Steps shared by the scripts/exp candidate scripts, sourced from the repository root once
# BELT is set. Finished steps are skipped, as in scripts/make-models.sh.

# corrective_data CONFIG DIR (scripts/recipe.sh): make-models.sh's data with CONFIG.
# shellcheck source=scripts/recipe.sh
. scripts/recipe.sh

# install_policy RUN DEST: the policy of the training run RUN as DEST, drawing actions with a
# quarter of the learned noise (make-models.sh's NOISE_SCALE); skipped when DEST holds one.
install_policy() {
  if [ ! -f "$2/policy.json" ]; then
    rm -rf "$2"
    mkdir -p "$(dirname "$2")"
    cp -r "$1/policy" "$2"
    "$BELT" policy configure --model "$2" --noise-scale 0.25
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
