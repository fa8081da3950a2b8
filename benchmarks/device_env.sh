# Sourced at the start of a device call (see benchmarks/stage_warp.sh): receives this call's part; once
# every part is there, installs the site, warp-lang and the extra files; sets the environment the
# project runs in there. SITE (default /tmp/site) persists on a warm machine between calls.
site=${SITE:-/tmp/site}
bash benchmarks/stage_warp.sh receive
if [[ ! -f $site/.installed ]]; then
  bash benchmarks/stage_warp.sh install "$site" && touch "$site/.installed" || echo "not installed yet"
fi
export PYTHONPATH=$site:$PWD PYTHONUNBUFFERED=1 MUJOCO_GL=${MUJOCO_GL:-disable} PATH=$PATH:$site/bin
export EGOHTR_RL_CACHE=/tmp/ecache
# Warp's compiled CUDA kernels live under WARP_CACHE_PATH. A fresh machine compiles them (77 s of the
# first call's start-up on one H100, 2026-12-23; 0.4 s once cached): extra/warp_kernels.tar.xz, an
# earlier machine's cache packed as an extra file, spares it that. KEEP_KERNELS=1 sends the cache back
# as $OUT/warp_kernels.tar.xz when the call's script ends (stage_warp.sh's header says how to pack it).
export WARP_CACHE_PATH=/tmp/warp_cache
if [[ -f .warp-stage/extra/warp_kernels.tar.xz && ! -d $WARP_CACHE_PATH ]]; then
  mkdir -p "$WARP_CACHE_PATH" && tar -xJf .warp-stage/extra/warp_kernels.tar.xz -C "$WARP_CACHE_PATH"
fi
if [[ ${KEEP_KERNELS:-0} == 1 ]]; then
  trap 'tar -cJf "$OUT/warp_kernels.tar.xz" -C "$WARP_CACHE_PATH" . && ls -l "$OUT/warp_kernels.tar.xz"' EXIT
fi
mkdir -p /tmp/ecache
# the scene cache travels as extra/scenes* (a copy of $EGOHTR_RL_CACHE/scenes)
for d in .warp-stage/extra/scenes*; do [[ -d $d && ! -d /tmp/ecache/scenes ]] && cp -r "$d" /tmp/ecache/scenes; done
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
python -c "import jax, mujoco, warp; print(\"jax\", jax.__version__, jax.devices(), \"mujoco\", mujoco.__version__, \"warp\", warp.__version__)" 2>&1 | grep -v "^Warp\|^   " || true

# A device call lasts at most CALL_LIMIT_S (the device's 600 s). follow_pid PID MAX_S RESERVE_S returns
# once PID has ended, MAX_S seconds have passed, or only RESERVE_S seconds of the call are left, so that
# what the script sends back after it still fits the call (SECONDS counts from the script's start).
CALL_LIMIT_S=${CALL_LIMIT_S:-600}
follow_pid() {
  local t0=$SECONDS
  while kill -0 "$1" 2>/dev/null && ((SECONDS - t0 < $2 && SECONDS + $3 < CALL_LIMIT_S)); do sleep 2; done
}

# Runs that outlive their machine (one device call lasts 10 min; a machine can be taken back between
# calls). pack_run RUN TAR: RUN's records (no checkpoints/, no TensorBoard events) and its newest
# checkpoint, xz'd beside config.json (~9 MB; a file that comes back holds at most 16 MiB), as one tar.
# send_runs ROOT [unfinished]: that for each run folder under ROOT, as $OUT/run-K.tar, K numbered on over
# the call's send_runs (with
# `unfinished`, only the runs without eval.json yet: train writes it when it ends; at most 8 files come
# back from a call, so six runs beside a tar and a log). checkpoint_in RUN:
# such a run unpacked, its checkpoint where train keeps its own, so that it resumes and its next
# checkpoint replaces that one. seed_runs FROM DEST: the run-K.tar files in FROM (carried to a fresh
# machine) unpacked into DEST, each run ready to resume.
pack_run() {
  local back=/tmp/back/$(basename "$1") newest try
  rm -rf /tmp/back && mkdir -p "$back"
  for try in 1 2; do  # a running train may replace its checkpoint between ls and xz: look again
    newest=$(ls "$1"/checkpoints/step_*.msgpack 2>/dev/null | tail -1)
    [[ -z $newest ]] && break
    xz -T0 -3 -c "$newest" >"$back/$(basename "$newest").xz" && break
    rm -f "$back/$(basename "$newest").xz"
  done
  tar -cf "$2" -C "$(dirname "$1")" --exclude checkpoints --exclude 'events.*' "$(basename "$1")" -C /tmp/back .
}
SENT=0  # run-K.tar files this call has written: send_runs numbers on from there
send_runs() {
  local run
  for run in "$1"/*/; do
    [[ -f ${run}config.json ]] || continue
    [[ ${2:-} == unfinished && -f ${run}eval.json ]] && continue
    pack_run "${run%/}" "$OUT/run-$SENT.tar" && SENT=$((SENT + 1))
  done
}
checkpoint_in() {
  local f
  mkdir -p "$1/checkpoints"
  for f in "$1"/step_*.msgpack.xz; do
    [[ -f $f ]] && xz -dc "$f" >"$1/checkpoints/$(basename "$f" .xz)" && rm "$f"
  done
  return 0
}
seed_runs() {
  local t f
  mkdir -p "$2"
  for t in "$1"/run-*.tar; do [[ -f $t ]] && { tar -xf "$t" -C "$2" || return 2; }; done
  for f in "$2"/*/config.json; do [[ -f $f ]] && checkpoint_in "$(dirname "$f")"; done
  return 0
}
