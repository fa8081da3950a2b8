#!/usr/bin/env bash
# A trained run as a result folder to commit (docs/results/...): its records, its newest checkpoint
# xz-compressed and split into parts under 5 MiB (egohtr_rl/train/checkpoint.py reads step_N.msgpack.xz.part0,
# .part1, ... as one), then, from that folder alone, the ONNX export (parity and latency), the
# plain-MuJoCo replay as MP4 and the viewer recording (its self-contained page), each command's output kept
# beside it (export.log, play.log, view.log). 74 s for the demo on this project's 2-core CPU.
#   bash benchmarks/publish_run.sh RUN_DIR DEST
# RUN_DIR: a run directory (checkpoints/step_N.msgpack), one that a device call sent back
# (main_job_gpu.sh's main_job.tar: step_N.msgpack.xz beside the records), or a result folder.
set -euo pipefail
run=${1:?usage: publish_run.sh RUN_DIR DEST}
dest=${2:?usage: publish_run.sh RUN_DIR DEST}
[[ -f $run/config.json ]] || { echo "$run: no config.json: not a run directory" >&2; exit 2; }
# the checkpoint training and eval would read (egohtr_rl.train.checkpoint.latest_checkpoint)
newest=$(python -c "import sys; from pathlib import Path; from egohtr_rl.train.checkpoint import latest_checkpoint
print(latest_checkpoint(Path(sys.argv[1])) or '')" "$run")
[[ -n $newest ]] || { echo "$run: no checkpoint (checkpoints/step_N.msgpack or step_N.msgpack.xz)" >&2; exit 2; }
[[ $newest != *.pkl ]] || { echo "$newest: a legacy pickle checkpoint; resume the run once to write msgpack" >&2; exit 2; }
mkdir -p "$dest"
for name in config.json spec.json metrics.csv curve.png eval.json eval_bins.csv eval_bins.png eval_steps.csv \
  eval_feet.csv eval_qpos.npy; do
  [[ -f $run/$name ]] && cp "$run/$name" "$dest/"
done
stem=$(basename "$newest")
stem=${stem%%.msgpack*}.msgpack.xz
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
case $newest in
  *.msgpack) xz -T0 -9 -c "$newest" >"$tmp/$stem" ;;
  *.xz) cp "$newest" "$tmp/$stem" ;;
  *.part0) cat $(ls "${newest%0}"* | sort -V) >"$tmp/$stem" ;;  # a result folder's parts, joined
esac
rm -f "$dest"/step_*.msgpack.xz*
split -b 4M -d -a 1 "$tmp/$stem" "$tmp/$stem.part"
mv "$tmp/$stem".part* "$dest/"
echo "checkpoint: $(ls "$dest/$stem".part* | wc -l) part(s) of $(du -b "$tmp/$stem" | cut -f1) bytes, sha256 $(sha256sum "$tmp/$stem" | cut -c1-16)..."
egohtr-rl export "$dest" 2>&1 | tee "$dest/export.log" | tail -n 4
egohtr-rl play "$dest/policy.onnx" --video "$dest/play.mp4" 2>&1 | tee "$dest/play.log" | tail -n 3
egohtr-rl view "$dest" --html "$dest/viewer" 2>&1 | tee "$dest/view.log" | tail -n 2
# the self-contained page only: client.html and recording.viser hold the same recording again (~4 MB of
# the demo's ~9 MB), for serving the folder statically; the committed tree must leave room for the
# device calls' staging parts (64 MiB a call)
rm -f "$dest/viewer/client.html" "$dest/viewer/recording.viser"
du -sh "$dest"
