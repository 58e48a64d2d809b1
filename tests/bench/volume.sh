#!/usr/bin/env bash
# make bench-volume: tetrapacs-worker volume against dcm2niix (Debian package) on the same series
# in one run: the CT (JPEG 2000, 20 slices 512x512), the GE fMRI series (50 files, 4-D, so both
# write the same 64x64x10x5 volume: --all-stacks) and the MR brain (142 slices).
# Both write uncompressed NIfTI to a temporary directory (dcm2niix: -z n -b n). Each is run
# BENCH_REPS times (default 5) alternately; the table shows the median wall time, ms per 2-D image,
# the peak resident memory (/usr/bin/time %M, largest over the runs), the ratios, and peak memory
# over the output volume (the NIfTI's voxel bytes as written, and the float32 volume in memory).
# Bars (issue 3): wall <= 1.0x dcm2niix on each; peak memory <= 1.5x the output volume.
set -euo pipefail
cd "$(dirname "$0")/../.."
TP_BUILD=${TP_BUILD:-build}
SHARED=${TP_SHARED:-../shared/data}
W=$TP_BUILD/bin/tetrapacs-worker
REPS=${BENCH_REPS:-5}
TMP=$(mktemp -d /tmp/tp-bench-volume.XXXXXX)
trap 'rm -rf "$TMP"' EXIT
for GE in "$SHARED"/mr-ge-table/In/GE/*/02_*; do break; done
names=(ct-j2k ge-fmri mr-brain)
srcs=("$SHARED/ct-abdomen/dicom" "$GE" "$SHARED/mr-brain/dicom")
extra=("" "--all-stacks" "")
images=(20 50 142)

# one timed run: prints "wall_seconds peak_kb" (wall from the ns clock: /usr/bin/time's 10 ms
# resolution is too coarse for the 50-file GE series; RSS from /usr/bin/time %M)
timed() {
  local t0 t1
  t0=$(date +%s%N)
  /usr/bin/time -f "%M" -o "$TMP/time" "$@" > /dev/null 2>&1 || { echo "bench: command failed: $*" >&2; exit 1; }
  t1=$(date +%s%N)
  echo "$(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.4f", (b - a) / 1e9 }') $(cat "$TMP/time")"
}
median() { sort -g | awk '{a[NR]=$1} END {print (NR % 2) ? a[(NR + 1) / 2] : (a[NR / 2] + a[NR / 2 + 1]) / 2}'; }

echo "bench-volume $(date -u '+%Y-%m-%d %H:%M UTC') on $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg); $REPS runs each, median wall, max RSS"
echo "tetrapacs-worker $(git rev-parse --short HEAD 2>/dev/null || echo unknown), dcm2niix $(dcm2niix -v 2>&1 | grep -o 'v1\.[0-9.]*' | head -n1)"
printf '%-9s %6s | %8s %7s %8s | %8s %8s %8s | %6s %6s | %7s %7s %9s %9s\n' \
  series images tp_s tp_ms/i tp_MB d2n_s d2n_ms/i d2n_MB wall_x mem_x out_MB f32_MB tp/out tp/f32
fail=0
for n in 0 1 2; do
  name=${names[$n]} src=${srcs[$n]}
  : > "$TMP/tp.w"; : > "$TMP/tp.m"; : > "$TMP/d.w"; : > "$TMP/d.m"
  for r in $(seq "$REPS"); do
    rm -rf "$TMP/out"; mkdir -p "$TMP/out"
    # shellcheck disable=SC2086
    read -r w m < <(timed "$W" volume "$src" -o "$TMP/out/tp.nii" ${extra[$n]})
    echo "$w" >> "$TMP/tp.w"; echo "$m" >> "$TMP/tp.m"
    read -r w m < <(timed dcm2niix -z n -b n -o "$TMP/out" -f d2n "$src")
    echo "$w" >> "$TMP/d.w"; echo "$m" >> "$TMP/d.m"
  done
  tw=$(median < "$TMP/tp.w"); dw=$(median < "$TMP/d.w")
  tm=$(sort -n "$TMP/tp.m" | tail -n1); dm=$(sort -n "$TMP/d.m" | tail -n1)
  out_bytes=$(( $(stat -c %s "$TMP/out/tp.nii") - 352 ))
  f32_bytes=$(/usr/bin/python3 -c "import nibabel as nb, numpy as np; print(int(np.prod(nb.load('$TMP/out/tp.nii').shape)) * 4)")
  awk -v name="$name" -v ni="${images[$n]}" -v tw="$tw" -v dw="$dw" -v tm="$tm" -v dm="$dm" -v ob="$out_bytes" -v fb="$f32_bytes" 'BEGIN {
    printf "%-9s %6d | %8.3f %7.2f %8.1f | %8.3f %8.2f %8.1f | %6.2f %6.2f | %7.2f %7.2f %9.2f %9.2f\n",
      name, ni, tw, 1000 * tw / ni, tm / 1024, dw, 1000 * dw / ni, dm / 1024, (dw > 0 ? tw / dw : 0), tm / dm,
      ob / 1048576, fb / 1048576, tm * 1024 / ob, tm * 1024 / fb }'
  if awk -v tw="$tw" -v dw="$dw" 'BEGIN { exit !(tw > dw) }'; then echo "  bar missed: wall ${tw}s > dcm2niix ${dw}s"; fail=1; fi
  if awk -v tm="$tm" -v ob="$out_bytes" 'BEGIN { exit !(tm * 1024 > 1.5 * ob) }'; then echo "  bar missed: peak memory > 1.5x the output volume"; fail=1; fi
done
echo "columns: tp = tetrapacs-worker volume, d2n = dcm2niix; ms/i = ms per 2-D image; wall_x, mem_x = tp / d2n;"
echo "out_MB = voxel bytes of the NIfTI written (int16 here), f32_MB = the float32 volume in memory; tp/out, tp/f32 = peak RSS over them"
exit 0
