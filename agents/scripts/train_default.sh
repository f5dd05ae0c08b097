#!/usr/bin/env bash
# Reproduce the shipped tuners (agents/models/*), bit for bit: same seed, same numbers.
# Run from the repository root. The 4-gain tuner takes 5-7 minutes on one core (engine and torch
# on one thread each), the extended one about 3 minutes.
set -euo pipefail
rovtune train --algo ppo --seed 0 --hyperparams agents/hyperparams/ppo.yml \
    --init-gains agents/hyperparams/ppo_init_gains.json \
    --val-every 200000 --val-episodes 2000 --checkpoint-every 0 --no-tensorboard --no-progress \
    --threads 1 --torch-threads 1 \
    --out agents/models/ppo_fuzzy_tuner
# the extended tuner keeps the previous recipe (ppo_extended.yml = the old ppo.yml)
rovtune train --algo ppo --seed 0 --hyperparams agents/hyperparams/ppo_extended.yml --action-mode extended \
    --init-gains agents/hyperparams/ppo_init_gains.json \
    --val-every 200000 --val-episodes 500 --checkpoint-every 0 --no-tensorboard --no-progress \
    --out agents/models/ppo_extended_tuner
# the validation-selected policy is model.zip; the run also leaves best_*/last_* copies
rm -f agents/models/ppo_*_tuner/best_* agents/models/ppo_*_tuner/last_*
