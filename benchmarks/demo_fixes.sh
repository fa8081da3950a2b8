#!/usr/bin/env bash
# One device call of the demo's one-variable comparison (docs/results/demo_fixes/README.md): the tasks
# VARIANTS (names in tasks/demo_fixes/, default all) fine-tuned at once on one GPU from the checkpoint
# in .warp-stage/extra/ (the 378 M-step Warp run of the demo, ../shared/results/demo_warp_h100), each
# for BUDGET_MIN of training wall-clock; the runs' records come back in $OUT/demo_fixes.tar.
set -uo pipefail
source benchmarks/device_env.sh
ckpt=$(ls .warp-stage/extra/step_*.msgpack.xz | head -1)
mkdir -p /tmp/init && xz -dc "$ckpt" > "/tmp/init/$(basename "${ckpt%.xz}")"
out=${RUNS:-/tmp/demo_fixes}
tasks=()
for v in ${VARIANTS:-$(ls tasks/demo_fixes | sed 's/.toml$//')}; do tasks+=("tasks/demo_fixes/$v.toml"); done
export XLA_PYTHON_CLIENT_PREALLOCATE=false
python -m egohtr_rl.cli train "${tasks[@]}" --runs-per-device "${#tasks[@]}" \
  --init-from /tmp/init/*.msgpack --steps 2000000000 --time-budget-min "${BUDGET_MIN:-7}" \
  --set ppo.num_evals=5 --set ppo.eval_envs=1024 --out "$out" 2>&1 | tee "$OUT/queue.log" | tail -n 12
nvidia-smi --query-gpu=memory.used --format=csv
python benchmarks/run_summary.py "$out"
tar -cf "$OUT/demo_fixes.tar" -C "$out" --exclude checkpoints --exclude 'events.*' .
