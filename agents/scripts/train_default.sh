#!/usr/bin/env bash
# Reproduce the shipped tuners (rovtune/data/models/*), bit for bit: same seed, same numbers.
# Run from the repository root. The 4-gain tuner takes 5-7 minutes on one core (engine and torch
# on one thread each), the extended one about 6-7 minutes (12 M steps). The hyperparameter files and the warm
# start are package data (rovtune/data/hyperparams); the output is the safe model format.
set -euo pipefail
hp="$(python -c "import rovtune.zoo as z; print(z.HYPERPARAMS_DIR)")"
models="$(python -c "import rovtune.zoo as z; print(z.MODELS_DIR)")"
rovtune train --algo ppo --seed 0 --hyperparams "$hp/ppo.yml" --paired-baseline \
    --init-gains "$hp/ppo_init_gains.json" \
    --val-every 200000 --val-episodes 2000 --checkpoint-every 0 --no-tensorboard --no-progress \
    --threads 1 --torch-threads 1 \
    --out "$models/ppo_fuzzy_tuner"
# the extended tuner keeps the previous recipe (ppo_extended.yml = the old ppo.yml)
rovtune train --algo ppo --seed 0 --hyperparams "$hp/ppo_extended.yml" --action-mode extended --paired-baseline --timesteps 12000000 \
    --init-gains "$hp/ppo_init_gains.json" \
    --val-every 200000 --val-episodes 500 --checkpoint-every 0 --no-tensorboard --no-progress \
    --out "$models/ppo_extended_tuner"
# the validation-selected policy is the folder's model; the run also leaves best_model/ and
# last_model/ copies and the optimiser state, which the package does not ship
rm -rf "$models"/ppo_*_tuner/best_model "$models"/ppo_*_tuner/last_model "$models"/ppo_*_tuner/optimizer.pt
