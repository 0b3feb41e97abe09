#!/usr/bin/env bash
# D_pi with half its goals drawn anywhere in play (`belt rollouts --any-goal-fraction 0.5`) for
# all three of BELT-task's learned parts: the task model, the goal bank and the TDC, with the
# shipped GCBC. docs/results.md tried it for the task model alone (fifth session of
# 2026-12-15); the pad world (belt_learn::pads, docs/extending.md) makes task-model plans
# replay with it. Everything goes to out/exp/ag; the shipped models are not touched. ~10 min on
# 2 cores after `belt play` (about 4 min, skipped when out/play is recorded); the steps and
# what a rerun skips are scripts/exp/common.sh's dpi_variant, which since 2026-12-25 also
# writes goal_fit's measure of the bank (docs/results.md, 2026-12-24; FRACTION=0.25 ran too).
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${BELT:-}" ]; then
  BELT=./target/release/belt
  cargo build --release -p belt
fi
# shellcheck source=scripts/exp/common.sh
. scripts/exp/common.sh
# FRACTION=f: another any-goal fraction (0.5 by default), into out/exp/ag-f.
dpi_variant "out/exp/ag${FRACTION:+-$FRACTION}" --any-goal-fraction "${FRACTION:-0.5}"
