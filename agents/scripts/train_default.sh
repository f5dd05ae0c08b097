#!/usr/bin/env bash
# Reproduce the shipped tuners (agents/models/*), bit for bit: same seed, same numbers.
# Each run takes 2.5-3 minutes on 2 cores; run from the repository root.
set -euo pipefail
rovtune train --algo ppo --seed 0 --hyperparams agents/hyperparams/ppo.yml \
    --init-gains agents/hyperparams/ppo_init_gains.json \
    --val-every 200000 --val-episodes 500 --checkpoint-every 0 --no-tensorboard \
    --out agents/models/ppo_fuzzy_tuner
rovtune train --algo ppo --seed 0 --hyperparams agents/hyperparams/ppo.yml --action-mode extended \
    --init-gains agents/hyperparams/ppo_init_gains.json \
    --val-every 200000 --val-episodes 500 --checkpoint-every 0 --no-tensorboard \
    --out agents/models/ppo_extended_tuner
# the validation-selected policy is model.zip; the run also leaves best_*/last_* copies
rm -f agents/models/ppo_*_tuner/best_* agents/models/ppo_*_tuner/last_*
