#!/usr/bin/env bash
# The book's evaluation on several cores: every shipped policy's 100-episode part of the table, the rule
# driver, the chapter-7 scenario evaluations and episodes, then the merge (evaluate-all skips the parts
# that are up to date) and every figure. Run it in the tree whose data/ it should update.
#
#   JOBS=2 scripts/evaluate_parallel.sh            # about 20 min on 2 cores
#   RERUN_RULE=1 scripts/evaluate_parallel.sh      # also re-evaluate rule (and with RERUN_BC=1 every bc_rho
#                                                  # artefact: table, curve line, chapter-7 JSON and episodes)
#   METHODS="proposed rl_rho" scripts/evaluate_parallel.sh   # only these methods' parts (evaluate-all still
#                                                  # re-evaluates any other part whose policy changed)
set -uo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
[ -x "$PY" ] || { echo "no Python at $PY: set PY=/path/to/.venv/bin/python (a git worktree has no .venv)" >&2; exit 2; }
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MPLBACKEND=Agg SDL_VIDEODRIVER=offscreen
unset SELFEVO_QUICK
JOBS=${JOBS:-2}
EP=${EPISODES:-100}
mkdir -p data/results/parts
cmds=()
for m in ${METHODS:-proposed rl_rho rl}; do  # METHODS="proposed rl_rho": leave the other parts as they are
  for s in 0 1 2; do
    pol=data/runs/$m/$s/policy.pt
    [ -e "$pol" ] || continue
    cmds+=("$PY -m selfevo_lite evaluate --method $m --policy $pol --json data/results/parts/eval_${m}_s$s.json --episodes $EP --seed 1000 --trace 2 --no-progress")
  done
done
[ "${RERUN_RULE:-0}" = 1 ] && rm -f data/results/eval_rule.json
[ "${RERUN_BC:-0}" = 1 ] && rm -f data/results/eval_bc_rho.json
if [ "${RERUN_BC:-0}" = 1 ]; then  # bc_rho runs today's RHO defaults: every bc_rho artefact follows them
  cmds+=("$PY -m selfevo_lite evaluate --method bc_rho --episodes 5 --seed 500000 --json data/results/curve_ref_bc_rho.json --no-progress")
  cmds+=("$PY -m selfevo_lite evaluate --method bc_rho --scenario real_vehicle_test --episodes 30 --seed 0 --json data/results/real_vehicle_test_bc_rho.json --no-progress")
  cmds+=("$PY -m selfevo_lite evaluate --method bc_rho --scenario real_vehicle_test --episodes 30 --seed 0 --rho static_detour=false --rho-on-trained --json data/results/real_vehicle_test_bc_rho_no_detour.json --no-progress")
  cmds+=("$PY -m selfevo_lite record-episodes --scenario real_vehicle_test --methods bc_rho --seed 0")
  cmds+=("$PY -m selfevo_lite record-episodes --scenario mixed_traffic --methods bc_rho --seed 0")
fi
for m in rule bc_rho; do
  [ -e data/results/eval_$m.json ] || cmds+=("$PY -m selfevo_lite evaluate --method $m --json data/results/eval_$m.json --episodes $EP --seed 1000 --trace 2 --no-progress")
done
pols=$(ls data/runs/proposed/*/policy.pt 2>/dev/null | tr '\n' ' ')
cmds+=("$PY -m selfevo_lite evaluate --method proposed --scenario real_vehicle_test --episodes 30 --seed 0 --policy $pols --json data/results/real_vehicle_test_proposed.json --no-progress")
# chapter 7: the same course without the RHO's static detour (each policy's own RHO, detour off)
cmds+=("$PY -m selfevo_lite evaluate --method proposed --scenario real_vehicle_test --episodes 30 --seed 0 --policy $pols --rho static_detour=false --rho-on-trained --json data/results/real_vehicle_test_proposed_no_detour.json --no-progress")
cmds+=("$PY -m selfevo_lite record-episodes --scenario real_vehicle_test --methods proposed --seed 0 --policy-seed 0")
cmds+=("$PY -m selfevo_lite record-episodes --scenario mixed_traffic --methods proposed --seed 0 --policy-seed 0")
printf '%s\n' "${cmds[@]}" | xargs -P "$JOBS" -I{} bash -c 'echo "[$(date +%H:%M:%S)] {}"; {} || echo "FAILED: {}"'
$PY -m selfevo_lite evaluate-all --episodes "$EP"
$PY -m selfevo_lite figures
