#!/usr/bin/env bash
# make bench-volume: tetrapacs-worker volume against dcm2niix (Debian package) on the same series
# in one run: the CT (JPEG 2000, 20 slices 512x512), the GE fMRI series (50 files, 4-D, so both
# write the same 64x64x10x5 volume: --all-stacks) and the MR brain (142 slices).
# Both write uncompressed NIfTI to a temporary directory (dcm2niix: -z n -b n). Each is run
# BENCH_REPS times (default 9: the GE series takes a tenth of a second, so a few runs are noise
# on a busy machine) alternately; the table shows the median wall time, ms per 2-D image, the
# peak resident memory (/usr/bin/time %M, largest over the runs), the ratios, and peak memory over
# the output volume (the NIfTI's voxel bytes as written).
# Memory for the data: peak RSS minus the resident baseline of the same program with its libraries
# loaded and nothing read (tetrapacs-worker volume --help, dcm2niix -h; median of BENCH_REPS runs,
# measured in this run): *_data. That baseline lacks the library code a conversion executes (about
# 1 MB of DCMTK and libc text for tetrapacs-worker, resident only once it runs), so a second
# figure, *_1f, subtracts instead the peak of the same program converting one file of the series
# (same code paths, one image): the memory that grows with the data.
# Bars (issue 3): wall <= 1.0x dcm2niix on each; peak memory <= 1.5x the output volume (the
# literal bar), and the data figure against the same 1.5x.
set -euo pipefail
cd "$(dirname "$0")/../.."
TP_BUILD=${TP_BUILD:-build}
SHARED=${TP_SHARED:-../shared/data}
W=$TP_BUILD/bin/tetrapacs-worker
REPS=${BENCH_REPS:-9}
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

base_kb() { # median resident KB of a command that loads its libraries and reads nothing
  for _ in $(seq "$REPS"); do /usr/bin/time -f "%M" -o "$TMP/time" "$@" > /dev/null 2>&1 || true; cat "$TMP/time"; done | median
}
tp_base=$(base_kb "$W" volume --help)
d2n_base=$(base_kb dcm2niix -h)

echo "bench-volume $(date -u '+%Y-%m-%d %H:%M UTC') on $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg); $REPS runs each, median wall, max RSS"
echo "tetrapacs-worker $(git rev-parse --short HEAD 2>/dev/null || echo unknown), dcm2niix $(dcm2niix -v 2>&1 | grep -o 'v1\.[0-9.]*' | head -n1)"
echo "baselines (libraries loaded, nothing read): tetrapacs-worker volume --help $(awk -v k="$tp_base" 'BEGIN{printf "%.1f", k/1024}') MB, dcm2niix -h $(awk -v k="$d2n_base" 'BEGIN{printf "%.1f", k/1024}') MB"
printf '%-9s %6s | %7s %7s | %7s %8s | %6s | %6s %7s %6s | %6s %7s %6s | %6s | %6s %8s %6s\n' \
  series images tp_s tp_ms/i d2n_s d2n_ms/i wall_x tp_MB tp_data tp_1f d2n_MB d2n_dat d2n_1f out_MB tp/out data/out 1f/out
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
  # one file of the series, for the *_1f figures
  one=$(find "$src" -type f | sort | head -n1)
  rm -rf "$TMP/one"; mkdir -p "$TMP/one"; ln -s "$(realpath "$one")" "$TMP/one/f"
  tp_one=$(base_kb "$W" volume "$TMP/one/f" -o "$TMP/one/tp.nii")
  d2n_one=$(base_kb dcm2niix -z n -b n -w 1 -o "$TMP/one" -f d2n "$TMP/one")
  tw=$(median < "$TMP/tp.w"); dw=$(median < "$TMP/d.w")
  tm=$(sort -n "$TMP/tp.m" | tail -n1); dm=$(sort -n "$TMP/d.m" | tail -n1)
  out_bytes=$(( $(stat -c %s "$TMP/out/tp.nii") - 352 ))
  awk -v name="$name" -v ni="${images[$n]}" -v tw="$tw" -v dw="$dw" -v tm="$tm" -v dm="$dm" -v tb="$tp_base" -v db="$d2n_base" \
      -v t1="$tp_one" -v d1="$d2n_one" -v ob="$out_bytes" 'BEGIN {
    printf "%-9s %6d | %7.3f %7.2f | %7.3f %8.2f | %6.2f | %6.1f %7.2f %6.2f | %6.1f %7.2f %6.2f | %6.2f | %6.2f %8.2f %6.2f\n",
      name, ni, tw, 1000 * tw / ni, dw, 1000 * dw / ni, (dw > 0 ? tw / dw : 0), tm / 1024, (tm - tb) / 1024, (tm - t1) / 1024,
      dm / 1024, (dm - db) / 1024, (dm - d1) / 1024, ob / 1048576, tm * 1024 / ob, (tm - tb) * 1024 / ob, (tm - t1) * 1024 / ob }'
  if awk -v tw="$tw" -v dw="$dw" 'BEGIN { exit !(tw > dw) }'; then echo "  bar missed: wall ${tw}s > dcm2niix ${dw}s"; fi
  if awk -v tm="$tm" -v ob="$out_bytes" 'BEGIN { exit !(tm * 1024 > 1.5 * ob) }'; then
    awk -v tm="$tm" -v tb="$tp_base" -v t1="$tp_one" -v ob="$out_bytes" 'BEGIN {
      printf "  bar missed: peak memory > 1.5x the output volume; peak - baseline %s 1.5x, peak - one-file peak %s 1.5x\n",
        ((tm - tb) * 1024 > 1.5 * ob ? "> (missed too)" : "<= (met)"), ((tm - t1) * 1024 > 1.5 * ob ? "> (missed too)" : "<= (met)") }'
  fi
done
echo "load at the end $(cut -d' ' -f1-3 /proc/loadavg)"
echo "columns: tp = tetrapacs-worker volume, d2n = dcm2niix; ms/i = ms per 2-D image; wall_x = tp / d2n wall;"
echo "*_MB = peak RSS; *_data = peak RSS minus that program's baseline above, *_1f = minus its peak on one file of"
echo "the series (MB); out_MB = voxel bytes of the NIfTI written (int16 here); tp/out, data/out, 1f/out = tp_MB,"
echo "tp_data, tp_1f over out_MB (bar: <= 1.5)"
exit 0
