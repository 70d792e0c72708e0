#!/usr/bin/env bash
# The same RHO policies, two RHOs: the table's episodes (100 per training seed, seeds 1000+i) of the
# shipped proposed and RL+RHO policies, driven once with the RHO they were trained with (the merge of their
# shipped table parts) and once with today's (re-check inside the decision, merge guard: rho.PRE_RECHECK is
# what they were before). Session 5 ran it on the 60k policies, before they trained on under the new RHO.
#
#   PY=.venv/bin/python scripts/rho_ablation.sh      # ~15 min on one core
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MPLBACKEND=Agg SDL_VIDEODRIVER=offscreen
unset SELFEVO_QUICK
mkdir -p data/results/ablation
for m in proposed rl_rho; do
  steps=$($PY -c "import json; print(json.load(open('data/runs/$m/0/policy.json'))['num_timesteps'] // 1000)")k
  $PY -m selfevo_lite evaluate --merge data/results/parts/eval_${m}_s0.json data/results/parts/eval_${m}_s1.json \
      data/results/parts/eval_${m}_s2.json --json data/results/ablation/${m}_${steps}_trained_rho.json
  $PY -m selfevo_lite evaluate --method $m --policy data/runs/$m/0/policy.pt data/runs/$m/1/policy.pt \
      data/runs/$m/2/policy.pt --episodes 100 --seed 1000 --rho recheck=true merge_guard_mps=2.0 \
      --json data/results/ablation/${m}_${steps}_recheck_guard.json --no-progress
done
