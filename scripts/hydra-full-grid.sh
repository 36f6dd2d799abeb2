#!/usr/bin/env bash
# The full HYDRA grid of docs/hydra.md, for a machine with a GPU (training on CUDA through
# TrainerConfig.device="auto"; the robosuite episodes run on the CPUs): Lift, Stack and
# PickPlaceCan, 25/50/100/200 demonstrations, 5 training seeds x 50 paired test episodes,
# 30k steps, robomimic's LSTM (400 x 2) for HYDRA and BC-RNN, from state and from the two
# cameras + proprio. Every run is resumable: rerun with RESUME_STATE=RUN_DIR and/or
# RESUME_PIXELS=RUN_DIR to finish an interrupted one.
#
#   bash scripts/hydra-full-grid.sh            # run (WORKERS=8 by default)
#   bash scripts/hydra-full-grid.sh --print    # print the commands, run nothing
set -euo pipefail
WORKERS="${WORKERS:-8}"
COMMON="--tasks Lift Stack PickPlaceCan --demonstrations 25 50 100 200 --training-seeds 5 \
--evaluation-episodes 50 --steps 30000 --hydra.rnn-hidden 400 \
--hydra.rnn-layers 2 --methods bc-gmm-relabelled bc-rnn hydra-no-history hydra \
--workers ${WORKERS}"
STATE="mimetic run hydra-robosuite --observation state ${COMMON} --batch-size 100${RESUME_STATE:+ --resume ${RESUME_STATE}}"
PIXELS="mimetic run hydra-robosuite --observation pixels ${COMMON} --batch-size 64${RESUME_PIXELS:+ --resume ${RESUME_PIXELS}}"
if [ "${1:-}" = "--print" ]; then
    printf '%s\n' "${STATE}" "${PIXELS}"
    exit 0
fi
export MUJOCO_GL="${MUJOCO_GL:-egl}"
${STATE}
${PIXELS}
