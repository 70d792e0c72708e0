#!/usr/bin/env bash
# The same RHO policies, two RHOs: the table's episodes (100 per training seed, seeds 1000+i) of the
# shipped proposed and RL+RHO policies, driven once with the RHO they were trained with (the merge of their
# shipped table parts) and once with the RHO given in NEW_RHO (RHOConfig fields; the fields not named take
# today's defaults). Files: data/results/ablation/<method>_<k>k[_$RUN]_{trained_rho,$TAG}.json.
#
#   Session 5 (60k policies, trained with the legacy RHO; re-check + merge guard at 2 m/s, capped at the
#   next lane's centre):
#     NEW_RHO="recheck=true merge_guard_mps=2.0 merge_guard_cap=centre" TAG=recheck_guard scripts/rho_ablation.sh
#   Session 6 (85k policies, trained with session 5's RHO; the guard up to the lane boundary at 4 m/s):
#     NEW_RHO="recheck=true merge_guard_mps=4.0 merge_guard_cap=boundary" TAG=guard_boundary scripts/rho_ablation.sh
#   Session 7 (110k policies, trained with session 6's RHO; walking pedestrians predicted to the ego's
#   stopping time):
#     NEW_RHO="pedestrian_lookahead=stopping" TAG=ped_lookahead scripts/rho_ablation.sh
#   Session 8 (135k policies, trained with session 7's RHO; a crossing pedestrian ahead blocks the rest of
#   its path, so the ego yields instead of passing in front of it):
#     NEW_RHO="pedestrian_lookahead=yield" TAG=ped_yield scripts/rho_ablation.sh
#   Session 13 (the 135k policies of the rerun from zero, trained from step 0 with session 7's RHO; the
#   file names carry RUN so they do not overwrite session 8's 135k lines):
#     RUN=rerun NEW_RHO="pedestrian_lookahead=yield" TAG=ped_yield scripts/rho_ablation.sh
#   (METHODS=proposed / METHODS=rl_rho in two processes: one core each)
#
#   PY=.venv/bin/python scripts/rho_ablation.sh      # ~15 min on one core
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
NEW_RHO=${NEW_RHO:-"recheck=true merge_guard_mps=4.0 merge_guard_cap=boundary"}
TAG=${TAG:-guard_boundary}
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MPLBACKEND=Agg SDL_VIDEODRIVER=offscreen
unset SELFEVO_QUICK
mkdir -p data/results/ablation
for m in ${METHODS:-proposed rl_rho}; do
  steps=$($PY -c "import json; print(json.load(open('data/runs/$m/0/policy.json'))['num_timesteps'] // 1000)")k${RUN:+_$RUN}
  $PY -m selfevo_lite evaluate --merge data/results/parts/eval_${m}_s0.json data/results/parts/eval_${m}_s1.json \
      data/results/parts/eval_${m}_s2.json --json data/results/ablation/${m}_${steps}_trained_rho.json
  # shellcheck disable=SC2086  # NEW_RHO is a list of key=value words
  $PY -m selfevo_lite evaluate --method $m --policy data/runs/$m/0/policy.pt data/runs/$m/1/policy.pt \
      data/runs/$m/2/policy.pt --episodes 100 --seed 1000 --rho $NEW_RHO \
      --json data/results/ablation/${m}_${steps}_${TAG}.json --no-progress
done
