#!/usr/bin/env bash
# One device call: `python train.py` (TASK, default the demo) from a fresh start, or resuming the run
# that .warp-stage/extra/run.tar holds, for BUDGET_MIN minutes of training wall-clock, with EXTRA
# options; the run comes back in $OUT/run.tar, its newest checkpoint xz'd beside config.json
# (benchmarks/device_env.sh's pack_run, as the other device scripts send theirs).
set -uo pipefail
source benchmarks/device_env.sh
run=/tmp/runs/${RUN_NAME:-demo}
mkdir -p /tmp/runs
[[ -f .warp-stage/extra/run.tar && ! -d $run ]] && tar -xf .warp-stage/extra/run.tar -C /tmp/runs && checkpoint_in "$run"
python train.py ${TASK:+--task "$TASK"} --out "$run" --time-budget-min "${BUDGET_MIN:-8}" ${EXTRA:-} 2>&1 \
  | tee "$OUT/train.log" | grep -v "^Module \|cpu_aot_loader" | tail -n 12
python benchmarks/run_summary.py "$run"
pack_run "$run" "$OUT/run.tar"
