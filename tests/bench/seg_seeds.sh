#!/usr/bin/env bash
# make bench-seg-seeds: how much ct-organ's Dice depends on where the seed is clicked (issue 17,
# "Segmentation that generalises"). Seeds are drawn at random (fixed RNG seed, printed) among the
# voxels of TotalSegmentator's liver (label 5) and spleen (label 1) at least 8 mm from the organ's
# surface (Euclidean, through the spacing; the field of view's end counts as surface), plus the
# deepest point (tests/bench/seg_seed.py, the seed of tests/bench/seg.sh). Each seed runs the
# ct-organ profile (region growing, leak cut, clipped LBF, the partial-volume rim given back, the layer
# outside the region added where the voxel is the organ's) and
# its baseline `--method region` on the shared CT at its own 2 mm slices and at other slice
# spacings made from it: every second slice (4 mm) and `volume --spacing 3` (trilinear, 3 mm);
# on request any other `volume --spacing X` as "Xmm" (5mm, 2.5mm, 4.5mm, ...).
# Prints the Dice of every run, min / median / max per series, organ and method, and the bars of
# the issue as "met / NOT MET". Nothing here is a pass/fail test.
#   SEG_SEEDS_N=12        random seeds per organ
#   SEG_SEEDS_RNG=17      numpy default_rng seed of the draw
#   SEG_SEEDS_MIN_MM=8    minimum depth of a seed
#   SEG_SEEDS_SERIES="2mm 4mm 3mm"  the series to run (2mm, 4mm: these; Xmm: volume --spacing X)
#   SEG_SEEDS_JOBS=2      segmentations run at once
#   SEG_SEEDS_METHODS="lbf region"  the methods (region alone: stages 1-2, a quick look)
#   SEG_SEEDS_KEEP=1      keep the masks and reports (the directory is printed)
set -euo pipefail
cd "$(dirname "$0")/../.."
TP_BUILD=${TP_BUILD:-build}
case "$TP_BUILD" in /*) ;; *) TP_BUILD=$PWD/$TP_BUILD ;; esac
TP_SHARED=${TP_SHARED:-$PWD/../shared/data}
W=$TP_BUILD/bin/tetrapacs-worker
PY=/usr/bin/python3
H=$PWD/tests/bench/seg_seeds.py
N=${SEG_SEEDS_N:-12}
RNG=${SEG_SEEDS_RNG:-17}
MIN_MM=${SEG_SEEDS_MIN_MM:-8}
SERIES=${SEG_SEEDS_SERIES:-"2mm 4mm 3mm"}
JOBS=${SEG_SEEDS_JOBS:-2}
METHODS=${SEG_SEEDS_METHODS:-"lbf region"}
TS=$TP_SHARED/ct-abdomen/reference/totalsegmentator.nii.gz
TMP=$(mktemp -d /tmp/tp-bench-seg-seeds.XXXXXX)
[ -n "${SEG_SEEDS_KEEP:-}" ] && echo "runs kept in $TMP" || trap 'rm -rf "$TMP"' EXIT
echo "tetrapacs bench-seg-seeds, $(date -u +%Y-%m-%dT%H:%MZ), $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg)"
echo "seeds: the deepest point + $N drawn at random at depth >= $MIN_MM mm per organ (numpy default_rng($RNG))"

# the series: the shared CT through `volume` (the same HU as segmenting the DICOM folder, loaded once)
"$W" volume "$TP_SHARED/ct-abdomen/dicom" -o "$TMP/2mm.nii.gz" -q > /dev/null
for s in $SERIES; do
  case $s in
    2mm) ;;
    4mm) "$PY" "$H" skip2 "$TMP/2mm.nii.gz" "$TMP/4mm.nii.gz" ;;
    [0-9]mm | [0-9].[0-9]mm | [0-9].[0-9][0-9]mm)
      "$W" volume "$TP_SHARED/ct-abdomen/dicom" -o "$TMP/$s.nii.gz" --spacing "${s%mm}" -q > /dev/null ;;
    *) echo "unknown series $s (2mm, 4mm, or Xmm for volume --spacing X)" >&2; exit 2 ;;
  esac
done
declare -A DESC=([2mm]="the shared CT, 2 mm slices (20)" [4mm]="every second slice, 4 mm (10)")
for s in $SERIES; do
  [ -n "${DESC[$s]:-}" ] || DESC[$s]="volume --spacing ${s%mm}, ${s%mm} mm (trilinear)"
done

# the seeds: "organ label index x,y,z depth" lines; index 0 is the deepest point
: > "$TMP/seeds"
for o in "liver 5" "spleen 1"; do
  set -- $o
  echo "$1 $2 0 $("$PY" tests/bench/seg_seed.py "$TS" "$2") deepest" >> "$TMP/seeds"
  i=0
  while read -r xyz dep; do
    i=$((i + 1))
    echo "$1 $2 $i $xyz $dep" >> "$TMP/seeds"
  done < <("$PY" "$H" draw "$N" "$MIN_MM" "$RNG" "$TS" "$2")
done

# the runs: one line "name input method seed" each, $JOBS at a time
: > "$TMP/jobs"
for s in $SERIES; do
  while read -r organ lab i xyz dep; do
    for m in $METHODS; do echo "$s.$organ.$i.$m $TMP/$s.nii.gz $m $xyz" >> "$TMP/jobs"; done
  done < "$TMP/seeds"
done
one() {
  /usr/bin/time -f "%e" -o "$TMP/$1.time" "$W" segment "$2" -o "$TMP/$1.nii.gz" --report "$TMP/$1.json" \
    --profile ct-organ --method "$3" --seed-mm "$4" -q > /dev/null 2> "$TMP/$1.err" || true
}
export -f one
export W TMP
t0=$(date +%s)
xargs -P "$JOBS" -L 1 bash -c 'one "$@"' _ < "$TMP/jobs"
echo "$(wc -l < "$TMP/jobs") segmentations in $(( $(date +%s) - t0 )) s"

# the Dice of every run, and the table
for s in $SERIES; do
  for o in "liver 5" "spleen 1"; do
    set -- $o
    names=$(awk -v o="$1" -v s="$s" -v ms="$METHODS" '$1 == o {n = split(ms, m, " "); for (k = 1; k <= n; k++) print s "." o "." $3 "." m[k]}' "$TMP/seeds")
    paste <(echo "$names") <("$PY" "$H" dice "$TS" "$2" $(for n in $names; do echo "$TMP/$n.nii.gz"; done))
  done
done > "$TMP/dice"
declare -A D
while read -r n d; do D[$n]=$d; done < "$TMP/dice"
# grown / opened voxels and status of a run
info() {
  "$PY" - "$TMP/$1.json" <<'PY'
import json, sys
try:
    r = json.load(open(sys.argv[1]))
except (OSError, ValueError):
    print("- - failed"); sys.exit()
g = r.get("organ") or {}
st = "ok" if r.get("ok") else "failed:" + r.get("error", "?")
print(g.get("grown_voxels", "-"), g.get("opened_voxels", "-"), "%.1f" % g["open_mm"] if "open_mm" in g else "-", st)
PY
}
for s in $SERIES; do
  echo
  echo "${DESC[$s]}: Dice against TotalSegmentator"
  printf '%-7s %-4s %-24s %-6s %-8s %-8s %-9s %-9s %-5s %s\n' organ seed "seed LPS mm" "depth" ct-organ region grown opened "r mm" status
  while read -r organ lab i xyz dep; do
    # grown / opened / radius of the region run (the same stages 1-2 as ct-organ's)
    read -r gv ov r rst < <(info "$s.$organ.$i.${METHODS##* }")
    stt=$(info "$s.$organ.$i.${METHODS%% *}" | awk '{print $4}')
    [ "$rst" = ok ] || stt="$stt ${METHODS##* }:$rst"
    printf '%-7s %-4s %-24s %-6s %-8s %-8s %-9s %-9s %-5s %s\n' "$organ" "$i" "$xyz" "$dep" \
      "${D[$s.$organ.$i.lbf]:--}" "${D[$s.$organ.$i.region]:--}" "$gv" "$ov" "$r" "$stt"
  done < "$TMP/seeds"
done

# summaries and bars
echo
echo "summary over the $N random seeds (the deepest point excluded): min / median / max Dice"
printf '%-6s %-7s %-22s %-22s %s\n' series organ ct-organ region "ct-organ < region"
bars=()
for s in $SERIES; do
  for organ in liver spleen; do
    lbf=$(for i in $(seq 1 "$N"); do echo "${D[$s.$organ.$i.lbf]:-0}"; done)
    reg=$(for i in $(seq 1 "$N"); do echo "${D[$s.$organ.$i.region]:-0}"; done)
    stat() { sort -g | awk '{a[NR] = $1} END {m = NR % 2 ? a[(NR + 1) / 2] : (a[NR / 2] + a[NR / 2 + 1]) / 2;
      printf "%.4f / %.4f / %.4f", a[1], m, a[NR]}'; }
    below=$(paste <(echo "$lbf") <(echo "$reg") | awk '$1 < $2 {n++} END {print n + 0}')
    printf '%-6s %-7s %-22s %-22s %s of %s\n' "$s" "$organ" "$(echo "$lbf" | stat)" "$(echo "$reg" | stat)" "$below" "$N"
    min=$(echo "$lbf" | sort -g | head -n1)
    deep=${D[$s.$organ.0.lbf]:-0}
    deepr=${D[$s.$organ.0.region]:-0}
    want=0.85; [ "$s" = 2mm ] && want=0.90
    bars+=("$s $organ deepest point Dice $deep >= $want|$(awk -v a="$deep" -v b="$want" 'BEGIN {print (a >= b)}')")
    bars+=("$s $organ deepest point ct-organ $deep >= region $deepr|$(awk -v a="$deep" -v b="$deepr" 'BEGIN {print (a >= b)}')")
    bars+=("$s $organ every seed >= $MIN_MM mm deep ct-organ >= region ($below of $N below)|$([ "$below" = 0 ] && echo 1 || echo 0)")
    bars+=("$s $organ every seed >= $MIN_MM mm deep Dice >= 0.85 (min $min)|$(awk -v a="$min" 'BEGIN {print (a >= 0.85)}')")
  done
done
echo
for b in "${bars[@]}"; do
  printf 'bar %s: %s\n' "${b%|*}" "$([ "${b##*|}" = 1 ] && echo met || echo "NOT MET")"
done
