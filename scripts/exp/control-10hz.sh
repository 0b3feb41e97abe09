#!/usr/bin/env bash
# The shipped GCBC recipe and BELT-task's planning models at a 10 Hz control rate, not shipped
# (docs/results.md, "The control rate"). Run it in a separate worktree with the patch applied:
#   git worktree add --detach ../exp10 && cd ../exp10
#   git apply scripts/exp/control-10hz.patch && make setup && cargo build --release -p belt
#   BELT=target/release/belt scripts/exp/control-10hz.sh
# The patch holds each action for 24 physics substeps instead of 8 (1/10 s), triples the
# per-step action bounds and the commanded pose's lead, so the gripper moves as fast as at
# 30 Hz, and scales the skills' holds, their step limits and play's pauses and free reaches to
# the same time. Every length the planner counts in steps (T, d_cutoff, D_pi's horizon, the
# training windows) is left in steps, so each step covers three times as much of a task.
# The data record control_hz = 10, and the policies and action models the tripled action
# bounds, so a 30 Hz build refuses them, naming the bounds (and a 10 Hz build the shipped
# models/: give `belt eval` and `belt plan` every model folder, e.g. --action-model out/10hz/none
# where no action model is used).
#
# The steps are make-models.sh's, with its paths under this worktree's out/: play (900 min),
# GCBC round 0, two corrective rounds (scripts/exp/common.sh), the GCBC on all of it to
# GCBC_STEPS, its second phase, installed with noise scale 0.25 as out/10hz/policy-gcbc; then
# D_pi, the TDC, the task model and the goal bank in out/10hz. STAGE=reduced stops after
# round 0 and makes the planning models from it instead (out/10hz-r0), the reduced pipeline.
# Finished steps are skipped and interrupted ones resume, so rerun it after a stop.
set -euo pipefail
cd "$(dirname "$0")/../.."
if ! grep -q 'CONTROL_HZ: f64 = 10.0' crates/playground/src/scene.rs; then
  echo "control-10hz.sh: crates/playground/src/scene.rs is at 30 Hz; apply scripts/exp/control-10hz.patch in a separate worktree first (see the header)" >&2
  exit 2
fi
BELT=${BELT:-target/release/belt}
GCBC_STEPS=${GCBC_STEPS:-80000}
STAGE=${STAGE:-full}
# shellcheck source=scripts/exp/common.sh
source scripts/exp/common.sh
mkdir -p out
if [ "$STAGE" = reduced ]; then
  ROUNDS=0 # play and round 0 (out/train-gcbc-r0)
  corrective_data models/train-gcbc.toml out
  "$BELT" train policy --arch gcbc --config models/train-gcbc.toml --data "$data" --out "$gcbc" --seed 0
  install_policy "$gcbc" out/10hz-r0/policy-gcbc
  planning_models out/10hz-r0
  exit 0
fi
corrective_data models/train-gcbc.toml out
# The long run straight from scratch: its first 20,000 steps are round 2's (make-models.sh).
"$BELT" train policy --arch gcbc --config models/train-gcbc.toml --steps "$GCBC_STEPS" --data "$data" --out out/train-gcbc --seed 0
"$BELT" train policy --arch gcbc --config models/train-gcbc-phase2.toml --data "$data" --out out/train-gcbc-phase2 --seed 0
install_policy out/train-gcbc-phase2 out/10hz/policy-gcbc
planning_models out/10hz
