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
