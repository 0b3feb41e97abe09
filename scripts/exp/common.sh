# Steps shared by the scripts/exp candidate scripts, sourced from the repository root once
# BELT is set. Finished steps are skipped, as in scripts/make-models.sh.

# corrective_data CONFIG DIR: the data of make-models.sh's GCBC recipe with CONFIG. A GCBC
# round 0 on play (DIR/train-gcbc-r0), then two corrective rounds of 20,000 episodes
# (DIR/corrections-1, -2), each from the GCBC trained on everything before it
# (DIR/train-gcbc-r1 on play + corrections-1). Sets $data to the pooled folders; the GCBC
# on all of them is the caller's.
corrective_data() {
  local cfg=$1 dir=$2 r prev
  [ -f out/play/play.json ] || "$BELT" play --minutes 900 --seed 0 --out out/play
  data=out/play
  for r in 1 2; do
    prev=$dir/train-gcbc-r$((r - 1))
    "$BELT" train policy --arch gcbc --config "$cfg" --data "$data" --out "$prev" --seed 0
    [ -f "$dir/corrections-$r/play.json" ] ||
      "$BELT" corrections --policy "$prev/policy" --episodes 20000 --seed "$r" --out "$dir/corrections-$r"
    data="$data,$dir/corrections-$r"
  done
}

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
