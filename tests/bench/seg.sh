#!/usr/bin/env bash
# make bench-seg: the segmentation accuracy table in the layout of the source paper's Tables 13
# and 14 (AOM of eq. 26 for WM, GM and "whole" = their mean, per phantom group and per method),
# the real T1 against FSL FAST, the CT liver and spleen against TotalSegmentator (seed at the
# organ's deepest interior point), variable against constant time step (iterations, seconds,
# AOM side by side), and the speed figures (seconds per iteration at 256^3, mr-brain end to end,
# ct-bone on a 512x512x300 CT, peak memory / input volume in float). Everything runs through the
# real commands on the shared data; nothing here is a pass/fail test.
#   SEG_BENCH_QUICK=1   phantom groups 1 and 4 only
#   SEG_BENCH_BONE_ITERS=N  iteration cap of the 512x512x300 ct-bone run (default: none)
#   SEG_BENCH_PART=speed    only the "Speed and memory" part (runs the T1 mr-brain segmentation
#                           itself; the accuracy tables are skipped)
#   SEG_BENCH_PART=ct       only the CT liver/spleen table against TotalSegmentator
set -euo pipefail
cd "$(dirname "$0")/../.."
TP_BUILD=${TP_BUILD:-build}
case "$TP_BUILD" in /*) ;; *) TP_BUILD=$PWD/$TP_BUILD ;; esac
TP_SHARED=${TP_SHARED:-$PWD/../shared/data}
W=$TP_BUILD/bin/tetrapacs-worker
PY=/usr/bin/python3
SEED=$PWD/tests/bench/seg_seed.py
TMP=$(mktemp -d /tmp/tp-bench-seg.XXXXXX)
trap 'rm -rf "$TMP"' EXIT
TRUTH=$TP_SHARED/phantom/truth/labels.nii.gz
FAST=$TP_SHARED/mr-brain/reference/fast_crisp_labels.nii.gz
TS=$TP_SHARED/ct-abdomen/reference/totalsegmentator.nii.gz
echo "tetrapacs bench-seg, $(date -u +%Y-%m-%dT%H:%MZ), $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg)"

# run NAME INPUT [segment options...]: segments, records wall seconds, peak RSS (KB), CPU seconds
# (user + sys) and the report
run() {
  local name=$1 in=$2; shift 2
  /usr/bin/time -f "%e %M %U %S" -o "$TMP/$name.time" "$W" segment "$in" -o "$TMP/$name.nii.gz" \
    --report "$TMP/$name.json" "$@" > /dev/null
}
cpu() { awk '{printf "%.1f", $3 + $4}' "$TMP/$1.time"; }
# seconds per iteration of the loop (stages 1-4 summed over iterations / iterations) and the
# one-off setup of the engine (its wall time minus the loop's)
loop_spi() { field "$1" "(r['lbf']['seconds_box']+r['lbf']['seconds_fit']+r['lbf']['seconds_step'])/max(1,r['lbf']['iterations'])"; }
setup_s() { field "$1" "round(r['lbf']['seconds']-r['lbf']['seconds_box']-r['lbf']['seconds_fit']-r['lbf']['seconds_step'],2)"; }
PART=${SEG_BENCH_PART:-all}
# aom2 NAME REF: "WM GM whole" of labels 3, 2
aom2() {
  "$W" aom "$2" "$TMP/$1.nii.gz" --labels 2,3 | "$PY" -c 'import json, sys
d = {x["label_a"]: x["aom"] for x in json.load(sys.stdin)["labels"]}
print("%.4f %.4f %.4f" % (d[3], d[2], (d[3] + d[2]) / 2), end="")'
}
field() { "$PY" -c "import json,sys; r=json.load(open(sys.argv[1])); print(eval(sys.argv[2]))" "$TMP/$1.json" "$2"; }

if [ "$PART" = all ]; then
groups="group1_n3_rf0 group2_n9_rf0 group3_n3_rf40 group4_n9_rf40"
[ -n "${SEG_BENCH_QUICK:-}" ] && groups="group1_n3_rf0 group4_n9_rf40"
methods="lbf lbf-const kmeans fcm kfcm otsu kapur"
declare -A A IT SEC
for g in $groups; do
  for m in $methods; do
    run "$g.$m" "$TP_SHARED/phantom/$g/dicom" --profile mr-brain --method "$m"
    A[$g.$m]=$(aom2 "$g.$m" "$TRUTH")
    case $m in lbf*) IT[$g.$m]=$(field "$g.$m" "r['lbf']['iterations']")
                     SEC[$g.$m]=$(field "$g.$m" "round(r['lbf']['seconds'],1)") ;; esac
  done
  # the constant step at the variable step's base tau0 (lbf-const alone takes the whole bound,
  # 3 tau0: g <= 3 leaves the variable step a third of it)
  t0=$(field "$g.lbf" "r['lbf']['tau0']")
  run "$g.lbf-const1" "$TP_SHARED/phantom/$g/dicom" --profile mr-brain --method lbf-const --tau0 "$t0"
  A[$g.lbf-const1]=$(aom2 "$g.lbf-const1" "$TRUTH")
  IT[$g.lbf-const1]=$(field "$g.lbf-const1" "r['lbf']['iterations']")
  SEC[$g.lbf-const1]=$(field "$g.lbf-const1" "round(r['lbf']['seconds'],1)")
done

echo
echo "Table 13/14 layout - phantoms (BrainWeb-style T1; truth: phantom/truth/labels.nii.gz), AOM (eq. 26)"
printf '%-22s' "method"
for g in $groups; do printf '| %-26s' "$g"; done; echo
printf '%-22s' ""
for g in $groups; do printf '| %-8s %-8s %-8s' WM GM whole; done; echo
for m in lbf lbf-const1 lbf-const kmeans fcm kfcm otsu kapur; do
  case $m in lbf) lab="LBF var. step (eq.24)";; lbf-const1) lab="LBF const. tau0";;
    lbf-const) lab="LBF const. 3tau0=bound";; *) lab=$m;; esac
  printf '%-22s' "$lab"
  for g in $groups; do read -r w gm wh <<< "${A[$g.$m]}"; printf '| %-8s %-8s %-8s' "$w" "$gm" "$wh"; done; echo
done

echo
echo "Real T1 (mr-brain/dicom, 142x178x142) against FSL FAST (fast_crisp_labels), mr-brain profile"
printf '%-22s %-8s %-8s %-8s %-6s %-8s %-8s\n' method WM GM whole iters "lbf s" "total s"
for m in lbf lbf-const kmeans fcm kfcm; do
  run "t1.$m" "$TP_SHARED/mr-brain/dicom" --profile mr-brain --method "$m"
  read -r w gm wh <<< "$(aom2 "t1.$m" "$FAST")"
  its=-; ls=-
  case $m in lbf*) its=$(field "t1.$m" "r['lbf']['iterations']"); ls=$(field "t1.$m" "round(r['lbf']['seconds'],1)");; esac
  printf '%-22s %-8s %-8s %-8s %-6s %-8s %-8s\n' "$m" "$w" "$gm" "$wh" "$its" "$ls" "$(cut -d' ' -f1 "$TMP/t1.$m.time")"
done

echo
echo "Variable (eq. 24, tau = tau0 g, g <= 3) against constant step, same convergence rule;"
echo "lbf-const1 = constant tau0 (the variable step's base), lbf-const = constant 3 tau0 (the bound)"
printf '%-16s %-22s %-6s %-8s %-8s\n' input variant iters "lbf s" whole
for g in $groups; do
  for m in lbf lbf-const1 lbf-const; do
    read -r w gm wh <<< "${A[$g.$m]}"
    printf '%-16s %-22s %-6s %-8s %-8s\n' "$g" "$m" "${IT[$g.$m]}" "${SEC[$g.$m]}" "$wh"
  done
done
t1b=$(field "t1.lbf" "r['lbf']['tau0']")
run "t1.lbf-const1" "$TP_SHARED/mr-brain/dicom" --profile mr-brain --method lbf-const --tau0 "$t1b"
for m in lbf lbf-const1 lbf-const; do
  read -r w gm wh <<< "$(aom2 "t1.$m" "$FAST")"
  printf '%-16s %-22s %-6s %-8s %-8s\n' "T1 vs FAST" "$m" "$(field "t1.$m" "r['lbf']['iterations']")" \
    "$(field "t1.$m" "round(r['lbf']['seconds'],1)")" "$wh"
done

fi # PART = all

if [ "$PART" = all ] || [ "$PART" = ct ]; then
echo
echo "CT (ct-abdomen/dicom, 512x512x20) against TotalSegmentator, seed = deepest point of the organ"
echo "(region = region growing + leak cut, no LBF; cpu s = user + sys)"
printf '%-8s %-12s %-8s %-8s %-8s %-6s\n' organ method Dice seconds "cpu s" iters
for o in "liver 5" "spleen 1"; do
  set -- $o
  seed=$("$PY" "$SEED" "$TS" "$2")
  for m in lbf lbf-const region kmeans; do
    run "ct.$1.$m" "$TP_SHARED/ct-abdomen/dicom" --profile ct-organ --seed-mm "$seed" --method "$m"
    d=$("$PY" "$SEED" --dice "$TS" "$2" "$TMP/ct.$1.$m.nii.gz")
    its=-; case $m in lbf*) its=$(field "ct.$1.$m" "r['lbf']['iterations']");; esac
    printf '%-8s %-12s %-8s %-8s %-8s %-6s\n' "$1" "$m" "$d" "$(cut -d' ' -f1 "$TMP/ct.$1.$m.time")" \
      "$(cpu "ct.$1.$m")" "$its"
  done
done
# the seed elsewhere in the organ: six interior points at least 8 mm deep, spread out (farthest
# point sampling from the deepest one), default method
echo
echo "CT, six seeds per organ (>= 8 mm inside the reference organ, spread out), default method (lbf)"
printf '%-8s %-26s %-9s %-8s\n' organ "seed (LPS mm)" "depth mm" Dice
for o in "liver 5" "spleen 1"; do
  set -- $o
  "$PY" "$SEED" --spread 6 8 "$TS" "$2" > "$TMP/seeds.$1"
  k=0; ds=""
  while read -r seed depth; do
    k=$((k + 1))
    run "ct.$1.s$k" "$TP_SHARED/ct-abdomen/dicom" --profile ct-organ --seed-mm "$seed"
    d=$("$PY" "$SEED" --dice "$TS" "$2" "$TMP/ct.$1.s$k.nii.gz")
    ds="$ds $d"
    printf '%-8s %-26s %-9s %-8s\n' "$1" "$seed" "$depth" "$d"
  done < "$TMP/seeds.$1"
  echo "$ds" | awk -v o="$1" '{mn = 1; s = 0; for (i = 1; i <= NF; i++) {s += $i; if ($i < mn) mn = $i}
    printf "%-8s mean %.4f  min %.4f over %d seeds\n", o, s / NF, mn, NF}'
done
fi # PART = all or ct
[ "$PART" = ct ] && exit 0

echo
echo "Speed and memory ($(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg) before this part)"
[ "$PART" = speed ] && run "t1.lbf" "$TP_SHARED/mr-brain/dicom" --profile mr-brain --method lbf
# 256^3 synthetic volume (two regions, noise, a bias field), generic profile, 20 iterations
"$PY" - "$TMP/s256.nii" <<'PY'
import sys, numpy as np, nibabel as nib
n = 256
z, y, x = np.mgrid[0:n, 0:n, 0:n].astype(np.float32)
r = np.sqrt((x - 128) ** 2 + (y - 120) ** 2 / 1.3 + (z - 130) ** 2 / 0.8)
inside = (r < 70 + 12 * np.sin(x / 9.0) * np.cos(y / 11.0))
rng = np.random.default_rng(1)
img = np.where(inside, 160.0, 90.0) * (0.8 + 0.4 * x / n) + rng.normal(0, 12, (n, n, n))
nib.save(nib.Nifti1Image(img.astype(np.float32).transpose(2, 1, 0).copy(), np.diag([1, 1, 1, 1.0])), sys.argv[1])
PY
run s256 "$TMP/s256.nii" --profile generic --max-iter 20
spi=$(field s256 "r['lbf']['seconds_per_iteration']")
printf '256^3 generic LBF, at most 20 iterations (%s ran): %.3f s/iteration (bar 0.1), band voxels %s, peak RSS %s MB = %.1f x the float input; loop %.3f s/iteration + engine setup %s s; %s s end to end, CPU %s s\n' \
  "$(field s256 "r['lbf']['iterations']")" "$spi" "$(field s256 "r['lbf']['band_voxels']")" "$(( $(cut -d' ' -f2 "$TMP/s256.time") / 1024 ))" \
  "$(echo "$(cut -d' ' -f2 "$TMP/s256.time") * 1024 / (256 * 256 * 256 * 4)" | bc -l)" \
  "$(loop_spi s256)" "$(setup_s s256)" "$(cut -d' ' -f1 "$TMP/s256.time")" "$(cpu s256)"
for m in lbf; do
  t=$(cut -d' ' -f1 "$TMP/t1.$m.time"); kb=$(cut -d' ' -f2 "$TMP/t1.$m.time")
  crop=$(field "t1.$m" "'x'.join(str(h-l) for l,h in zip(r['crop_lo'],r['crop_hi']))")
  cv=$(field "t1.$m" "(lambda d: d[0]*d[1]*d[2])([h-l for l,h in zip(r['crop_lo'],r['crop_hi'])])")
  spi=$(field "t1.$m" "r['lbf']['seconds_per_iteration']")
  printf 'mr-brain end to end on the 142x178x142 T1: %s s (bar 20), %s iterations, %.3f s/iteration on the %s crop = %.3f s at 256^3-equivalent, peak RSS %s MB = %.1f x the float input; CPU %s s\n' \
    "$t" "$(field "t1.$m" "r['lbf']['iterations']")" "$spi" "$crop" "$(echo "$spi * 16777216 / $cv" | bc -l)" \
    "$((kb / 1024))" "$(echo "$kb * 1024 / (142 * 178 * 142 * 4)" | bc -l)" "$(cpu "t1.$m")"
done
# ct-bone on 512x512x300: the shared CT's 20 slices repeated 15 times at shifted positions
"$W" volume "$TP_SHARED/ct-abdomen/dicom" -o "$TMP/ct20.nii.gz" > /dev/null
"$PY" - "$TMP/ct20.nii.gz" "$TMP/ct300.nii" <<'PY'
import sys, numpy as np, nibabel as nib
im = nib.load(sys.argv[1])
d = np.asarray(im.dataobj)
nib.save(nib.Nifti1Image(np.concatenate([d] * 15, axis=2), im.affine), sys.argv[2])
PY
bone_opts=()
[ -n "${SEG_BENCH_BONE_ITERS:-}" ] && bone_opts=(--max-iter "$SEG_BENCH_BONE_ITERS")
run bone300 "$TMP/ct300.nii" --profile ct-bone "${bone_opts[@]}"
kb=$(cut -d' ' -f2 "$TMP/bone300.time")
printf 'ct-bone on 512x512x300: %s s end to end (bar 60)%s, %s iterations (converged %s), %.3f s/iteration, peak RSS %s MB = %.1f x the float input; CPU %s s\n' \
  "$(cut -d' ' -f1 "$TMP/bone300.time")" "${SEG_BENCH_BONE_ITERS:+ with at most $SEG_BENCH_BONE_ITERS iterations}" \
  "$(field bone300 "r['lbf']['iterations']")" "$(field bone300 "r['lbf']['converged']")" \
  "$(field bone300 "r['lbf']['seconds_per_iteration']")" "$((kb / 1024))" \
  "$(echo "$kb * 1024 / (512 * 512 * 300 * 4)" | bc -l)" "$(cpu bone300)"
