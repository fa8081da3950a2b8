#!/usr/bin/env bash
# One device call: the side-by-side GPU throughput of docs/results/throughput/gpu.md. One process per
# implementation and terrain (so that each one's memory is its own): physics alone, env-only, full PPO
# and the PPO iteration's rollout / update split, at ENVS (default 8,192, 16,384 and 32,768) envs.
# Then the matched package set (stage_warp.sh's ALT_SITE, unpacked in $SITE-alt) beside the pinned one,
# MJX-Warp on the demo at 16,384 envs. A step that would start after DEADLINE_S (default 570) seconds
# is skipped, and each step's figures are written as it goes (/tmp/throughput/, copied to $OUT/throughput/ with its log when the step ends).
# One step takes most of a call on one H100 (2026-12-22: warp:demo's env build, six env-only/physics
# compilations and the 8,192-env PPO took 240 s; the matched set's first Warp compilation > 120 s),
# so give each call one STEPS entry: STEPS=warp:demo, then alt:demo, warp:flat, jax:demo, jax:flat.
# copies:demo is the A/B of the state-field copies (2026-12-23) against the whole-data copies before them;
# parts:demo the env's own share part by part (env-only, each variant without one group of its terms).
# Only ~8 files come back from a call: the logs of a step are its .json and .log.
set -uo pipefail
source benchmarks/device_env.sh
export XLA_PYTHON_CLIENT_PREALLOCATE=false  # memory as used, not as preallocated
start=$(date +%s)
mkdir -p "$OUT/throughput" /tmp/throughput
envs=${ENVS:-8192 16384 32768}
step() {  # step NAME SECONDS_LIMIT [PYTHONPATH] -- ARGS...
  local name=$1 limit=$2 path=$3; shift 3
  local left=$(( ${DEADLINE_S:-570} - ($(date +%s) - start) ))
  if (( left < 30 )); then echo "skipped $name: ${left} s left"; return; fi
  (( limit > left )) && limit=$left
  echo "=== $name (up to $limit s)"
  PYTHONPATH=$path timeout "$limit" python benchmarks/train_throughput.py "$@" --json "/tmp/throughput/$name.json" \
    2>&1 | grep -v "^Module \|cpu_aot_loader\|^Warp\|^   " | tee "$OUT/throughput/$name.log" | grep -v "^\s*$"
  cp "/tmp/throughput/$name.json" "$OUT/throughput/" 2>/dev/null
}
site=${SITE:-/tmp/site}
# shellcheck disable=SC2086
for spec in ${STEPS:-warp:demo}; do
  impl=${spec%%:*} task=${spec##*:}
  case $impl in
    warp) step "warp_$task" 560 "$site:$PWD" --physics warp --tasks "$task" --envs $envs --physics-alone \
            --ppo-envs $envs --ppo-iterations 6 --breakdown ;;
    alt) [[ -d $site-alt ]] || { echo "no $site-alt: stage ALT_SITE"; continue; }
         step "matched_warp_$task" 330 "$site-alt:$PWD" --physics warp --tasks "$task" --envs 16384 --physics-alone \
            --ppo-envs 16384 --ppo-iterations 6
         step "pinned_warp_$task" 230 "$site:$PWD" --physics warp --tasks "$task" --envs 16384 --physics-alone \
            --ppo-envs 16384 --ppo-iterations 6 ;;
    jax) step "jax_$task" 560 "$site:$PWD" --physics jax --tasks "$task" --envs $envs --physics-alone \
            --ppo-envs 8192 --ppo-iterations 2 --breakdown ;;
    copies) step "copies_$task" 560 "$site:$PWD" --physics warp --tasks "$task" --envs 8192 16384 \
            --variants default whole-data-copies --ppo-envs 8192 --ppo-iterations 6 ;;
    parts) step "parts_$task" 560 "$site:$PWD" --physics warp --tasks "$task" --envs 8192 --skip-ppo \
            --variants default no-height-scan no-contact-terms one-reward-term ;;
  esac
done
PYTHONPATH=$site-alt python -c "import mujoco, mujoco.mjx, warp; print('matched set:', mujoco.__version__, warp.__version__)" 2>&1 | tail -1
echo "done in $(( $(date +%s) - start )) s"
