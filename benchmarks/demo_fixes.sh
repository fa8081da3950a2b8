#!/usr/bin/env bash
# One device call of the demo's one-variable comparison (docs/results/demo_fixes/README.md): the tasks
# VARIANTS (names in tasks/demo_fixes/, default all) trained at once on one GPU, each until BUDGET_MIN
# minutes of training wall-clock (summed over calls: a second call with a larger BUDGET_MIN resumes
# the runs it finds in RUNS on the warm machine). FRESH=1 starts them from scratch; otherwise they
# fine-tune the checkpoint in .warp-stage/extra/ (the 378 M-step Warp run of the demo,
# ../shared/results/demo_warp_h100). The runs' records come back in $OUT/demo_fixes.tar, and each run
# with its newest checkpoint (xz) as $OUT/run-K.tar.
set -uo pipefail
source benchmarks/device_env.sh
init=()
if [[ ${FRESH:-0} != 1 ]]; then
  ckpt=$(ls .warp-stage/extra/step_*.msgpack.xz | head -1)
  mkdir -p /tmp/init && xz -dc "$ckpt" > "/tmp/init/$(basename "${ckpt%.xz}")"
  init=(--init-from /tmp/init/*.msgpack)
fi
out=${RUNS:-/tmp/demo_fixes}
tasks=()
for v in ${VARIANTS:-$(ls tasks/demo_fixes | sed 's/.toml$//')}; do tasks+=("tasks/demo_fixes/$v.toml"); done
export XLA_PYTHON_CLIENT_PREALLOCATE=false
python -m egohtr_rl.cli train "${tasks[@]}" --runs-per-device "${#tasks[@]}" "${init[@]}" \
  --steps 2000000000 --time-budget-min "${BUDGET_MIN:-7}" --set ppo.num_evals="${NUM_EVALS:-5}" \
  --set ppo.eval_envs="${EVAL_ENVS:-1024}" --out "$out" 2>&1 | tee "$OUT/queue.log" | tail -n 12
nvidia-smi --query-gpu=memory.used --format=csv
python benchmarks/run_summary.py "$out"
# the records in one tar, and each run with its newest checkpoint (xz) in a file of its own, run-K.tar
# (benchmarks/device_env.sh): a file that comes back holds at most 16 MiB, and two checkpoints together are more
tar -cf "$OUT/demo_fixes.tar" -C "$out" --exclude checkpoints --exclude 'events.*' .
send_runs "$out"
ls -l "$OUT"
