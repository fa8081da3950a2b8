#!/usr/bin/env bash
# Gets warp-lang (MJX's Warp implementation, pyproject's `warp` extra) onto the device machine,
# which reaches no package registry and takes at most 64 MiB per call. The manylinux wheel is
# ~149 MB (warp.so ~298 MB unpacked); packed with xz -9e it is cut into parts that travel one per
# call to a warm machine and wait there in .warp-stage/ (ignored by git, kept between calls), until
# `install` joins them into the device's site directory. The 64 MiB of a call hold the tracked tree
# too (~29 MB in 2026-12), so a part is 30 MiB (PART_MB), and the parts live outside .device/ so that
# carry [".device"] stays under the limit.
#
#   bash benchmarks/stage_warp.sh pack               # here: .warp-parts/part-00, part-01, ... + SHA256SUMS
#   # device call k (warm machine, a call soon after the last: idle machines go back after ~30 s):
#   #   carry [".warp-parts/part-0k", ".warp-parts/SHA256SUMS"], command
#   bash benchmarks/stage_warp.sh receive            # device: moves the carried part into .warp-stage/
#   bash benchmarks/stage_warp.sh install [SITE]     # device: all parts there? check, join, unpack into SITE
#                                                    # (default /tmp/site, where gpu_session.sh puts the rest)
# Each call prints how many parts are staged, so a lost machine (a fresh one has none) shows at once.
set -euo pipefail
cd "$(dirname "$0")/.."
VERSION=${WARP_VERSION:-1.18.0}  # as pyproject.toml's `warp` extra
PART_MB=${PART_MB:-30}
parts=.warp-parts
stage=.warp-stage
case ${1:-} in
  pack)
    work=$(mktemp -d)
    trap 'rm -rf "$work"' EXIT
    pip download -q --no-deps --only-binary=:all: --platform manylinux_2_28_x86_64 --python-version 3.12 \
      -d "$work" "warp-lang==$VERSION" 2>&1 | grep -v "^WARNING: Location" || true
    mkdir -p "$work/site"
    python3 -m zipfile -e "$work"/warp_lang-*.whl "$work/site"
    mkdir -p "$parts"
    rm -f "$parts"/part-*
    tar -C "$work/site" -cf - . | xz -9e -T1 | split -b "${PART_MB}m" -d - "$parts"/part-
    (cd "$parts" && sha256sum part-* > SHA256SUMS)
    ls -l "$parts"
    ;;
  receive)
    mkdir -p "$stage"
    for part in "$parts"/part-*; do
      [[ -f $part ]] && mv "$part" "$stage/"
    done
    [[ -f $parts/SHA256SUMS ]] && cp "$parts"/SHA256SUMS "$stage/"
    echo "staged: $(ls "$stage" | grep -c '^part-') part(s) of $(wc -l < "$stage/SHA256SUMS" 2>/dev/null || echo '?')"
    ;;
  install)
    site=${2:-/tmp/site}
    (cd "$stage" && sha256sum -c --quiet SHA256SUMS) || { echo "missing or damaged parts in $stage"; exit 1; }
    mkdir -p "$site"
    start=$(date +%s)
    cat "$stage"/part-* | xz -d | tar -C "$site" -xf -
    PYTHONPATH=$site python3 -c "import warp; print('warp', warp.__version__, 'installed in $site')"
    echo "unpacked in $(( $(date +%s) - start )) s"
    ;;
  *)
    sed -n '2,18p' "$0"
    exit 2
    ;;
esac
