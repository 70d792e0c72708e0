#!/usr/bin/env bash
# Everything chapter 6 shows about the shipped runs, measured again after they change (after
# `scripts/stage_runs.py promote`, committed): in a clean git worktree of HEAD, so every file records a
# clean revision, then copied back here with scripts/collect_runs.py. About 50 min on 2 cores:
#   1. scripts/evaluate_parallel.sh: the table's parts, rule/bc_rho where missing, chapter 7, figures (~29 min)
#   2. scripts/rho_ablation.sh for proposed and rl_rho, one core each, with the RHO change in NEW_RHO (~15 min)
#   3. bench/crash_rerun.py for proposed and rl_rho with the same change (+ its MANIFEST line)
#   4. scripts/collect_runs.py TREE (from this tree)
# Commit after reading `git diff --stat`; the chapters' text is not touched.
#
#   scripts/reevaluate.sh /work/eval_tree                 # the tree is made if missing (git worktree add)
#   DRY=1 scripts/reevaluate.sh /work/eval_tree           # print the commands only
#   NEW_RHO="pedestrian_lookahead=yield" TAG=ped_yield RUN= scripts/reevaluate.sh TREE   # (the defaults)
set -euo pipefail
cd "$(dirname "$0")/.."
MAIN=$(pwd)
TREE=${1:?usage: scripts/reevaluate.sh TREE (a clean worktree of HEAD, made if missing)}
PY=${PY:-$MAIN/.venv/bin/python}
NEW_RHO=${NEW_RHO:-pedestrian_lookahead=yield}
TAG=${TAG:-ped_yield}
RUN=${RUN:-}
DRY=${DRY:-0}
[ -x "$PY" ] || { echo "no Python at $PY: run make bootstrap, or set PY" >&2; exit 2; }
say() { echo "[$(date +%H:%M:%S)] $*"; }
run() { say "$*"; [ "$DRY" = 1 ] || "$@"; }

if [ -n "$(git status --porcelain -- data selfevo_lite scripts bench)" ]; then
  echo "commit data/, selfevo_lite/, scripts/ and bench/ first: the tree is made from HEAD" >&2; exit 2
fi
if [ -e "$TREE" ]; then
  [ "$(git -C "$TREE" rev-parse HEAD)" = "$(git rev-parse HEAD)" ] \
    || { echo "$TREE is not at this tree's HEAD $(git rev-parse --short HEAD): remove it or check it out" >&2; exit 2; }
  [ -z "$(git -C "$TREE" status --porcelain --untracked-files=no)" ] \
    || { echo "$TREE has changes: an earlier evaluation's? collect or reset them first" >&2; exit 2; }
else
  run git worktree add --detach "$TREE" HEAD
fi

run env PY="$PY" "$TREE/scripts/evaluate_parallel.sh"
pids=()
for m in proposed rl_rho; do  # one core each
  run env PY="$PY" METHODS=$m RUN="$RUN" NEW_RHO="$NEW_RHO" TAG="$TAG" "$TREE/scripts/rho_ablation.sh" &
  pids+=($!)
done
for p in "${pids[@]}"; do wait "$p" || { echo "rho_ablation.sh failed (see above)" >&2; exit 1; }; done
for m in proposed rl_rho; do
  out=data/results/crash_rerun_$m.json
  sets=${NEW_RHO// /;}  # crash_rerun.py takes one --set "k=v;k=v"
  q=$sets; [[ $sets == *";"* ]] && q="\"$sets\""
  cmd="python bench/crash_rerun.py --method $m --set $q"
  say "(cd $TREE && $cmd > $out)"
  if [ "$DRY" != 1 ]; then
    (cd "$TREE" && OMP_NUM_THREADS=1 MPLBACKEND=Agg SDL_VIDEODRIVER=offscreen \
       "$PY" bench/crash_rerun.py --method "$m" --set "$sets" > "$out.tmp" \
       && mv "$out.tmp" "$out" \
       && "$PY" -c "import sys; sys.path.insert(0, '.'); from selfevo_lite import manifest; manifest.record(*sys.argv[1:])" \
            "$out" "$cmd > $out")
  fi
done
run "$PY" scripts/collect_runs.py "$TREE"
say "done: review git diff --stat, then commit"
