#!/usr/bin/env bash
# Gets what the device machine lacks onto it in as few calls as the 64 MiB per call allow: the packed
# site (../shared/device/pack-site.sh's .device/site.tar.xz), warp-lang (MJX's Warp implementation,
# pyproject's `gpu` extra) and any extra files (a checkpoint to start from, the scene cache), as one
# byte stream cut into parts. Each part travels alone beside the tracked tree, one per call to a warm
# machine (idle machines go back after ~30 s), and waits there in .warp-stage/ (ignored by git, kept
# between calls) until `install` joins them.
#
# warp-lang's wheel is ~149 MB; the device runs CUDA kernels only, so the pack leaves out warp-clang.so
# (LLVM for CPU kernels: Warp runs without it and reports no CPU device; warp/_src/context.py loads it
# only if present), the examples and the tests: 79 MB with xz -9 (2026-12-22). The part size is what
# 64 MiB leaves beside the tracked tree, less MARGIN_MB (the tree grows as results are committed).
#
#   bash benchmarks/stage_warp.sh pack [EXTRA_FILE ...]   # here: .warp-parts/part-00, ... + SHA256SUMS
#   bash benchmarks/stage_warp.sh check                   # here, before a window: each part still fits a call
#   # device call k (carry [".warp-parts/part-0k", ".warp-parts/SHA256SUMS"]):
#   bash benchmarks/stage_warp.sh receive                 # device: moves the carried part into .warp-stage/
#   bash benchmarks/stage_warp.sh install [SITE]          # device, after the last part: check, join, unpack
#                                                         # site and warp into SITE (default /tmp/site), the
#                                                         # extra files into .warp-stage/extra/
# Each call prints how many parts are staged, so a lost machine (a fresh one has none) shows at once.
# Warp's compiled kernels travel as an extra file too: a work call with KEEP_KERNELS=1 sends back
# warp_kernels.tar.xz (benchmarks/device_env.sh); keep it as it came in .warp-kernels/ (ignored; xz'd, 12 MB
# against 33 MB unpacked on 2026-12-23) and pack with it, so that the next machine loads the kernels
# instead of compiling them (the same GPU architecture: H100 and H200 are both sm_90):
#   mkdir -p .warp-kernels && cp warp_kernels.tar.xz .warp-kernels/
#   bash benchmarks/stage_warp.sh pack /tmp/scenes .warp-kernels/warp_kernels.tar.xz
# A second package set to compare against travels too when pack is given ALT_SITE (a pack-site.sh
# archive built with other PACKAGES) and ALT_WARP_VERSION; install unpacks it into SITE-alt:
#   PACKAGES="mujoco==4.1.0 ..." ../shared/device/pack-site.sh .device41
#   ALT_SITE=.device41/site.tar.xz ALT_WARP_VERSION=1.19.0 bash benchmarks/stage_warp.sh pack [EXTRA ...]
set -euo pipefail
cd "$(dirname "$0")/.."
VERSION=${WARP_VERSION:-1.18.0}  # as pyproject.toml's `gpu` extra
MARGIN_MB=${MARGIN_MB:-2}
parts=.warp-parts
stage=.warp-stage
# the parts this pack is made of, in order (its SHA256SUMS): a part-* an earlier pack left is not one
listed_parts() { awk '{print $2}' "$stage/SHA256SUMS" 2>/dev/null; }
# what a device call carries beside a part: the tracked files and the untracked ones git does not ignore
tree_bytes() { (git ls-files -z; git ls-files -z --others --exclude-standard) | xargs -0 du -cb 2>/dev/null | tail -1 | cut -f1; }
case ${1:-} in
  pack)
    shift
    [[ -f .device/site.tar.xz ]] || { echo "no .device/site.tar.xz: run ../shared/device/pack-site.sh first"; exit 1; }
    work=$(mktemp -d)
    trap 'rm -rf "$work"' EXIT
    # warp_tar VERSION OUT: warp-lang's wheel without what a CUDA-only run never loads, xz -9
    warp_tar() {
      local dl="$work/dl-$1" unz="$work/unz-$1"
      pip download -q --no-deps --only-binary=:all: --platform manylinux_2_28_x86_64 --python-version 3.12 \
        -d "$dl" "warp-lang==$1" 2>&1 | grep -v "^WARNING: Location" || true
      mkdir -p "$unz"
      python3 -m zipfile -e "$dl"/warp_lang-*.whl "$unz"
      rm -rf "$unz/warp/bin/warp-clang.so" "$unz/warp/examples" "$unz/warp/tests"
      tar -C "$unz" -cf - . | xz -9 -T0 > "$2"
    }
    mkdir -p "$work/bundle/extra"
    warp_tar "$VERSION" "$work/bundle/warp.tar.xz"
    cp .device/site.tar.xz "$work/bundle/site.tar.xz"
    if [[ -n ${ALT_SITE:-} ]]; then
      mkdir -p "$work/bundle/alt"
      cp "$ALT_SITE" "$work/bundle/alt/site.tar.xz"
      warp_tar "${ALT_WARP_VERSION:?ALT_WARP_VERSION with ALT_SITE}" "$work/bundle/alt/warp.tar.xz"
    fi
    for f in "$@"; do cp -r "$f" "$work/bundle/extra/"; done
    tree=$(tree_bytes)
    part=$(( 64 * 1048576 - tree - MARGIN_MB * 1048576 ))
    mkdir -p "$parts"
    rm -f "$parts"/part-*
    tar -C "$work/bundle" -cf - . | split -b "$part" -d - "$parts"/part-
    (cd "$parts" && sha256sum part-* > SHA256SUMS)
    ls -l "$parts"
    echo "tracked tree $((tree / 1048576)) MiB; parts of up to $((part / 1048576)) MiB"
    ;;
  check)  # here, before a window: does each part still fit one call beside today's tree?
    tree=$(tree_bytes)
    largest=$(ls -l "$parts"/part-* 2>/dev/null | awk '{print $5}' | sort -n | tail -1)
    [[ -n $largest ]] || { echo "no parts in $parts: run pack first"; exit 1; }
    left=$(( 64 * 1048576 - tree - largest - $(wc -c < "$parts/SHA256SUMS") ))
    echo "tree $tree bytes + largest part $largest bytes: $(( left / 1024 )) KiB left of a call's 64 MiB"
    ((left > 0)) || { echo "a part no longer fits beside the tree: pack again (MARGIN_MB=... bash $0 pack ...)"; exit 1; }
    ;;
  receive)
    mkdir -p "$stage"
    for part in "$parts"/part-*; do  # a copy: a smoke test of the device scripts here keeps the parts
      [[ -f $part ]] && cp "$part" "$stage/"
    done
    [[ -f $parts/SHA256SUMS ]] && cp "$parts"/SHA256SUMS "$stage/"
    listed=$(listed_parts || true)
    n=0
    for part in $listed; do [[ -f $stage/$part ]] && n=$((n + 1)); done
    echo "staged: $n part(s) of $(wc -w <<< "$listed")"
    ;;
  install)
    site=${2:-/tmp/site}
    (cd "$stage" && sha256sum -c --quiet SHA256SUMS) || { echo "missing or damaged parts in $stage"; exit 1; }
    mkdir -p "$site" "$stage/bundle"
    start=$(date +%s)
    for part in $(listed_parts); do cat "$stage/$part"; done | tar -C "$stage/bundle" -xf -
    tar -xJf "$stage/bundle/site.tar.xz" -C "$site"
    xz -dc "$stage/bundle/warp.tar.xz" | tar -C "$site" -xf -
    rm -rf "$stage/extra" && mv "$stage/bundle/extra" "$stage/extra"
    PYTHONPATH=$site python3 -c "import warp; print('warp', warp.__version__, 'installed in $site')"
    if [[ -d $stage/bundle/alt ]]; then
      mkdir -p "$site-alt"
      tar -xJf "$stage/bundle/alt/site.tar.xz" -C "$site-alt"
      xz -dc "$stage/bundle/alt/warp.tar.xz" | tar -C "$site-alt" -xf -
      PYTHONPATH=$site-alt python3 -c "import warp; print('warp', warp.__version__, 'installed in $site-alt')"
    fi
    rm -rf "$stage/bundle"
    echo "unpacked in $(( $(date +%s) - start )) s; extra files: $(ls "$stage/extra" | tr '\n' ' ')"
    ;;
  *)
    sed -n '2,26p' "$0"
    exit 2
    ;;
esac
