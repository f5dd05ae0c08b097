#!/usr/bin/env bash
# rl-zoo3 on rovtune: the zoo's own training loop over single Gymnasium envs
# (`python -m rl_zoo3.train ...`), with the hyperparameters shipped in the package
# (rovtune/data/hyperparams/{algo}.yml; rl_zoo3 evaluates their policy_kwargs strings itself).
# Usage: agents/scripts/zoo_train.sh [ALGO] [extra rl_zoo3 args, e.g. -n 100000]
set -euo pipefail
algo="${1:-ppo}"
shift || true
conf="$(python -c "import rovtune.zoo as z; print(z.hyperparams_file('${algo}'))")"
exec python -m rl_zoo3.train --gym-packages rovtune --env rovtune/FuzzyPidTuning-v0 \
    --algo "$algo" -conf "$conf" --log-folder logs/zoo "$@"
