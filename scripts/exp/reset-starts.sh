#!/usr/bin/env bash
# D_pi whose rollouts start from fresh resets (`belt rollouts --reset-start-fraction F`, F = 1
# by default), as a chain's start is drawn, for all three of BELT-task's learned parts: the
# task model, the goal bank and the TDC, with the shipped GCBC. The paper does not say where
# D_pi's rollouts start; the shipped D_pi starts from play states, and docs/results.md
# (2026-12-22) finds only 1.3-1.6% of its goal bank within one task of a chain's states.
# Everything goes to out/exp/rs-F; the shipped models are not touched. About 9 min on 2 cores
# after `belt play` (docs/results.md, 2026-12-25, eleventh session).
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${BELT:-}" ]; then
  BELT=./target/release/belt
  cargo build --release -p belt
fi
# shellcheck source=scripts/exp/common.sh
. scripts/exp/common.sh
dpi_variant "out/exp/rs-${FRACTION:-1}" --reset-start-fraction "${FRACTION:-1}"
