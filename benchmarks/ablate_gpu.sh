#!/usr/bin/env bash
# One device call of the paper's ablations (issue 53, docs/ablations.md) on the atomic tasks, after
# benchmarks/stage_warp.sh has staged the site and warp-lang. The suite's atomic tasks are built on the
# machine (tasks/suite is not tracked; 12 s on a CPU).
#
#   MODE=calibrate TASKS="..." BUDGET_MIN=M bash benchmarks/ablate_gpu.sh
#       one pi1 run per task (the task's own settings), all at once on the GPU, each for M minutes of
#       training wall-clock (summed over calls: a second call resumes the runs in /tmp/calibrate); each
#       run also comes back with its newest checkpoint as $OUT/run-K.tar (benchmarks/device_env.sh), so
#       that a lost machine's runs go on on a fresh one: put those files in a folder here (mkdir -p
#       runs/cal && cp run-*.tar runs/cal/), carry it and add FROM=runs/cal
#   MODE=contact-reward TASK=T SEEDS=N STEPS=S [RUNS_PER_DEVICE=K] [ENVS=E] bash benchmarks/ablate_gpu.sh
#   MODE=root-noise TASK=T SEEDS=N STEPS=S [SIGMAS=0.025,0.05,0.1,0.2] bash benchmarks/ablate_gpu.sh
#       `egohtr-rl ablate` into a store under /tmp/store (docs/results/ablations/contact/TASK/ or
#       root_noise/TASK/ here, TASK the task file's name); cells already in the store that came with this
#       checkout are skipped. TASK="T1 T2" STEPS="S1 S2": one sweep after the other, each task its budget;
#       SEEDS and NUM_EVALS are one value for every task or one per task too (SEEDS="3 1": the second
#       task's seed 0 of each arm first; a later SEEDS=3 skips it in the store and adds seeds 1 and 2),
#       and so is MODE (MODE="contact-reward root-noise" TASK="T T": the task's contact table, then its
#       root-noise cells, each into its own store; a carried run resumes in the sweep of its arm's ablation);
#       ABLATE_ARGS: more options for each `egohtr-rl ablate` (--set KEY=VALUE ...); DRY_RUN=1 prints
#       the sweeps' commands and stops
#       BACKGROUND=1 [WAIT_S=540]: the sweeps run in a process session of their own (setsid), which a warm
#       machine keeps between calls, and this call follows them for WAIT_S seconds; then
#   MODE=wait WAIT_S=560 bash benchmarks/ablate_gpu.sh   # the next call, back to back: follows them again
#       every call sends back the store as it stands (finished cells), the queue's log (a line per run's
#       start and end) and the combined env steps/s of what trained on this machine, and each run still
#       training with its newest checkpoint ($OUT/run-K.tar); following stops in time for that to fit
#       the call's CALL_LIMIT_S (600). If the machine is lost mid-sweep, commit the store, put those
#       files in a folder (mkdir -p runs/sweep && cp run-*.tar runs/sweep/) and start the sweep again on
#       the fresh machine with FROM=DIR: the cells in the store are skipped and those runs resume from
#       their checkpoints, each in the sweep of its own task. Three or more run-K.tar (~9 MB each) no
#       longer fit a call beside the tree: pack the folder into the staging parts instead
#       (bash benchmarks/stage_warp.sh pack /tmp/scenes runs/sweep) and give FROM=.warp-stage/extra/sweep
#   MODE=packing [TASK=T] [PACKS="1 2 4"] [PACK_ENVS=4096] [PACK_SECONDS=45] bash benchmarks/ablate_gpu.sh
#       benchmarks/packing.py: the combined PPO env steps/s of K runs at once on the GPU, each K in turn
# What came back: $OUT/ablate.tar (run records without checkpoints, or the store), the queue's log, run-K.tar.
set -uo pipefail
# per_task NAME VALUES N: VALUES (one word, or one per task) as N words, one per task; else an error
per_task() {
  local -a words
  local k
  read -ra words <<< "$2"
  if ((${#words[@]} == 1)); then for ((k = 0; k < $3; k++)); do echo "${words[0]}"; done
  elif ((${#words[@]} == $3)); then printf '%s\n' "${words[@]}"
  else echo "$1=\"$2\" names ${#words[@]} value(s) for the ${3} task(s) of TASK: give one, or one per task" >&2; return 2; fi
}
# MODE="contact-reward root-noise": one ablation per task of TASK, as the lists below
sweep_modes() { local m; for m in $1; do [[ $m == contact-reward || $m == root-noise ]] || return 1; done; [[ -n $1 ]]; }
kind=${MODE:-}
if sweep_modes "${MODE:-}"; then  # the lists, before any work
  kind=sweeps
  read -ra tasks <<< "${TASK:?}"
  list=$(per_task MODE "$MODE" "${#tasks[@]}") && mapfile -t modes <<< "$list" || exit 2
  list=$(per_task STEPS "${STEPS:?}" "${#tasks[@]}") && mapfile -t budgets <<< "$list" || exit 2
  list=$(per_task SEEDS "${SEEDS:-3}" "${#tasks[@]}") && mapfile -t seeds <<< "$list" || exit 2
  # 20 evaluations of 1,024 episodes (SR over the 512 noisy whole-clip ones from the first frame, the
  # rest over the start bins): at the calibrated budgets (80-100 M env steps) they are ~5 M apart, which
  # is Conv's resolution (the calibration runs' spacing; one takes ~2 s of a 4.6 s clip)
  list=$(per_task NUM_EVALS "${NUM_EVALS:-20}" "${#tasks[@]}") && mapfile -t num_evals <<< "$list" || exit 2
fi
dry=${DRY_RUN:-0}
[[ $dry == 1 ]] || source benchmarks/device_env.sh
[[ ${MODE:-} == wait || $dry == 1 ]] ||  # the running sweep reads the tasks built by the call that started it
  python -m egohtr_rl.cli suite build --only atomic_flat_jumps atomic_beam_jumps atomic_stones_jumps | tail -n 1
export XLA_PYTHON_CLIENT_PREALLOCATE=false
evals=(--set ppo.eval_envs="${EVAL_ENVS:-1024}")
# ENVS=N trains each run with N envs (default 4,096, as the calibration runs that fixed each task's
# budget, docs/results/ablations/calibrate/; ENVS=task: the task's own 8,192): smaller runs packed
# RUNS_PER_DEVICE to a GPU take more PPO updates per env step (the first-step task: 35.6 M env steps to
# SR 0.8 with 256 envs on the CPU, 94-110 M with 8,192 on one GPU)
ENVS=${ENVS:-4096}
[[ $ENVS != task ]] && evals+=(--set ppo.num_envs="$ENVS")
# A call lasts at most CALL_LIMIT_S (benchmarks/device_env.sh): following a sweep stops early enough
# that the store, the log and each unfinished run's checkpoint (~6 s each to pack while runs train) go
# back before then, whatever WAIT_S asks for; the reserve grows with the runs still training
unfinished_runs() {  # run folders under the sweeps that have begun and not ended
  local n=0 run sweep
  for sweep in "$@"; do
    for run in "$sweep"/*/; do [[ -f ${run}config.json && ! -f ${run}eval.json ]] && n=$((n + 1)); done
  done
  echo "$n"
}
follow_sweep() {  # the background sweep until it ends or $1 seconds pass; then the store as it is
  local pid t0=$SECONDS names sweeps started sweep reserve
  [[ -f /tmp/sweep/vars ]] || { echo "no background sweep on this machine (a fresh one?): start it again with BACKGROUND=1"; exit 1; }
  source /tmp/sweep/vars
  pid=$(cat /tmp/sweep/pid)
  while kill -0 "$pid" 2>/dev/null && ((SECONDS - t0 < $1)); do
    reserve=$((30 + 10 * $(unfinished_runs $sweeps)))
    ((SECONDS + reserve >= CALL_LIMIT_S)) && { echo "stopped following at ${SECONDS}s of the call, to send what there is"; break; }
    sleep 5
  done
  kill -0 "$pid" 2>/dev/null && echo "the sweep is still running after $((SECONDS - t0))s (pid $pid)" || echo "the sweep ended"
  cp /tmp/sweep/queue.log "$OUT/queue.log"
  grep -v "^Module \|cpu_aot_loader\|it/s\]$" /tmp/sweep/queue.log | tail -n 12
  for sweep in $sweeps; do [[ -d $sweep ]] && python benchmarks/sweep_throughput.py "$sweep" --since-utc "$started"; done
  send_stores $names
  for sweep in $sweeps; do [[ -d $sweep ]] && send_runs "$sweep" unfinished; done  # benchmarks/device_env.sh
}

send_stores() {  # the stores of these ablations (contact, root_noise) as they stand, as $OUT/ablate.tar
  local n have=()
  for n in "$@"; do [[ -d /tmp/store/$n ]] && have+=("$n"); done
  ((${#have[@]})) && tar -cf "$OUT/ablate.tar" -C /tmp/store "${have[@]}"
}

: "${MODE:?MODE=calibrate|contact-reward|root-noise|wait|packing}"
case $kind in
  calibrate)
    read -ra tasks <<< "${TASKS:-tasks/climb_box_up_first_step.toml tasks/suite/atomic_flat_jumps.toml tasks/suite/atomic_beam_jumps.toml tasks/suite/atomic_stones_jumps.toml}"
    out=/tmp/calibrate
    [[ -n ${FROM:-} && ! -d $out ]] && { seed_runs "$FROM" "$out" || exit 2; }  # benchmarks/device_env.sh
    python -m egohtr_rl.cli train "${tasks[@]}" --runs-per-device "${#tasks[@]}" --steps "${STEPS:-300000000}" \
      --time-budget-min "${BUDGET_MIN:?}" --set ppo.num_evals="${NUM_EVALS:-20}" "${evals[@]}" --out "$out" 2>&1 | tee "$OUT/queue.log" | tail -n 12
    python benchmarks/run_summary.py "$out"
    tar -cf "$OUT/ablate.tar" -C "$out" --exclude checkpoints --exclude 'events.*' .
    send_runs "$out"
    ;;
  sweeps)
    # TASK may name several tasks (MODE, STEPS, SEEDS, NUM_EVALS: one each, or one for all): one sweep
    # after another in the same call (or background session), each into its own store, so that the GPU
    # does not wait between them
    store_name() { [[ $1 == contact-reward ]] && echo contact || echo root_noise; }  # docs/results/ablations/<name>
    names=$(for m in "${modes[@]}"; do store_name "$m"; done | sort -u | tr '\n' ' ')
    read -ra ablate_args <<< "${ABLATE_ARGS:-}"  # more `ablate` options (a CPU smoke: ABLATE_ARGS=--smoke)
    if [[ ${BACKGROUND:-0} == 1 && $dry != 1 ]]; then  # before the chain file: a running sweep reads it
      [[ -f /tmp/sweep/pid ]] && kill -0 "$(cat /tmp/sweep/pid)" 2>/dev/null && { echo "a sweep is running"; exit 1; }
      rm -rf /tmp/sweep && mkdir -p /tmp/sweep
    fi
    if [[ $dry != 1 ]]; then
      for name in $names; do mkdir -p "/tmp/store/$name"; done
      # runs a lost machine had begun (FROM's run-K.tar files): each goes to the sweep of its spec's
      # ablation (egohtr_rl.ablate.sweeps.ablation_of its arm) and task, read once per run here
      [[ -n ${FROM:-} ]] && { rm -rf /tmp/from && seed_runs "$FROM" /tmp/from || exit 2; }
      declare -A carried=()  # run folder -> "ABLATION TASK_NAME"
      specs=(/tmp/from/*/spec.json)
      [[ -f ${specs[0]} ]] && while IFS=$'\t' read -r run what; do carried[$run]=$what; done < <(python - "${specs[@]}" <<'PY'
import json, pathlib, sys
from egohtr_rl.ablate.sweeps import ablation_of
for path in map(pathlib.Path, sys.argv[1:]):
    spec = json.loads(path.read_text())
    try:
        print(f"{path.parent}\t{ablation_of(spec['arm'])} {pathlib.Path(spec['task']).stem}")
    except ValueError as err:  # a run of no ablation (a calibration run, say): left where it is
        print(f"{path}: {err}: not resumed", file=sys.stderr)
PY
      )
    fi
    chain=$([[ $dry == 1 ]] && mktemp || echo /tmp/sweep_chain.sh) sweeps=""
    echo 'status=0' >"$chain"
    for i in "${!tasks[@]}"; do
      mode=${modes[$i]} name=$(store_name "${modes[$i]}") task_name=$(basename "${tasks[$i]}" .toml) extra=()
      # sigma = 0 is the contact table's pi1 (`egohtr-rl ablate compare root-noise` takes it from there):
      # the same task, STEPS, ENVS and evaluations make it the same run, so the default leaves it out
      [[ $mode == root-noise ]] && extra=(--sigmas "${SIGMAS:-0.025,0.05,0.1,0.2}")
      store=/tmp/store/$name/$task_name  # one task per store: run names are arms and seeds, not tasks
      sweep=/tmp/sweeps/$mode/$task_name
      sweeps+="$sweep "
      if [[ $dry != 1 ]]; then
        [[ -d docs/results/ablations/$name/$task_name && ! -d $store ]] && cp -r "docs/results/ablations/$name/$task_name" "$store"
        for run in "${!carried[@]}"; do
          [[ ${carried[$run]} == "$mode $task_name" && ! -d $sweep/$(basename "$run") ]] || continue
          mkdir -p "$sweep" && mv "$run" "$sweep/" && echo "resumes $(basename "$run") in $sweep"
        done
      fi
      cmd=(python -m egohtr_rl.cli ablate "$mode" --task "${tasks[$i]}" --seeds "${seeds[$i]}" --steps "${budgets[$i]}"
        --runs-per-device "${RUNS_PER_DEVICE:-4}" --set ppo.num_evals="${num_evals[$i]}" "${evals[@]}" "${extra[@]}"
        "${ablate_args[@]}" --store "$store" --out "$sweep")
      printf '%q ' "${cmd[@]}" >>"$chain"
      echo '|| status=1' >>"$chain"
    done
    echo 'exit $status' >>"$chain"
    [[ $dry == 1 ]] && { grep "^python" "$chain" | sed "s/ || status=1$//"; rm -f "$chain"; exit 0; }
    if [[ ${BACKGROUND:-0} == 1 ]]; then  # a sweep longer than one call: it goes on between calls
      printf 'names=%q\nsweeps=%q\nstarted=%q\n' "$names" "$sweeps" "$(date -u +%Y-%m-%dT%H:%M:%S+00:00)" >/tmp/sweep/vars
      setsid bash "$chain" >/tmp/sweep/queue.log 2>&1 < /dev/null &
      echo $! >/tmp/sweep/pid
      follow_sweep "${WAIT_S:-540}"
    else
      started=$(date -u +%Y-%m-%dT%H:%M:%S+00:00)
      bash "$chain" 2>&1 | tee "$OUT/queue.log" | tail -n 20
      for sweep in $sweeps; do [[ -d $sweep ]] && python benchmarks/sweep_throughput.py "$sweep" --since-utc "$started"; done
      send_stores $names
    fi
    ;;
  wait) follow_sweep "${WAIT_S:-560}" ;;
  packing)  # what packing runs on the GPU buys, before a sweep picks RUNS_PER_DEVICE (benchmarks/packing.py)
    read -ra packs <<< "${PACKS:-1 2 4}"
    read -ra pack_envs <<< "${PACK_ENVS:-4096}"
    python benchmarks/packing.py --task "${TASK:-tasks/suite/atomic_flat_jumps.toml}" --packs "${packs[@]}" \
      --envs "${pack_envs[@]}" --seconds "${PACK_SECONDS:-45}" 2>&1 | grep -v "pjrt_executable" | tee "$OUT/packing.log" | tail -n 8
    ;;
  *) echo "MODE must be calibrate, contact-reward, root-noise, wait or packing (or one of the two ablations per task of TASK), not $MODE"; exit 2 ;;
esac
nvidia-smi --query-gpu=memory.used --format=csv
