#!/usr/bin/env bash
# The book's 9 training runs (rl, rl_rho, proposed x seeds 0 1 2), in stages of 5k/10k/25k/50k/100k/200k
# decisions, each resuming its checkpoint under runs_local/ (so any session continues where the last one
# stopped), then the evaluation table and the figures. Low priority, one run at a time, torch threads 1.
#
#   scripts/train_all.sh                 # everything (about 3.3 h per 200k-decision RHO run on 1 core)
#   STAGES="5000 10000" scripts/train_all.sh
#   nohup nice -n 10 scripts/train_all.sh > runs_local/train_all.log 2>&1 &
set -uo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MPLBACKEND=Agg SDL_VIDEODRIVER=offscreen
mkdir -p runs_local
STAGES=${STAGES:-"5000 10000 25000 50000 100000 200000"}
$PY -m selfevo_lite train-all --stages $STAGES --no-progress
rc=$?
if [ "${EVALUATE:-1}" = "1" ]; then
  $PY -m selfevo_lite evaluate-all --episodes "${EPISODES:-100}" || rc=1
  for m in rule bc_rho; do  # the learning curve's reference lines, on the curve's own 5 evaluation episodes
    $PY -m selfevo_lite evaluate --method "$m" --episodes 5 --seed 500000 \
      --json "data/results/curve_ref_${m}.json" --no-progress || rc=1
  done
  $PY -m selfevo_lite figures || rc=1
fi
exit $rc
