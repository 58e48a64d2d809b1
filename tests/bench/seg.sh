#!/usr/bin/env bash
# make bench-seg: the segmentation accuracy table in the layout of the source paper's Tables 13
# and 14 (AOM of eq. 26 for WM, GM and "whole" = their mean, per phantom group and per method,
# every method of `segment --method` that segments brain tissues, with seconds and peak memory),
# the real T1 against FSL FAST, the fuzzy thresholds in the layout of Table 15 (a, b, c, T1, T2 of
# fwe, cheng and kapur on the shared MR and CT), the CT liver and spleen against TotalSegmentator
# (seed at the organ's deepest interior point; the seeded methods region, watershed, graphcut),
# variable against constant time step (iterations, seconds, AOM side by side), the bars of issues
# 4, 17 and 19 as "bar ... met / NOT MET" lines, and the speed figures (seconds per iteration at 256^3, mr-brain
# end to end, ct-bone on a 512x512x300 CT, peak memory / input volume in float). Everything runs
# through the real commands on the shared data; nothing here is a pass/fail test. A method the
# binary answers "not built yet" for is printed as "not built", a run that fails with its error.
#   SEG_BENCH_QUICK=1   phantom groups 1 and 4 only
#   SEG_BENCH_BONE_ITERS=N  iteration cap of the 512x512x300 ct-bone run (default: none)
#   SEG_BENCH_PART=speed    only the "Speed and memory" part (runs the T1 mr-brain segmentation
#                           itself; the accuracy tables are skipped)
#   SEG_BENCH_PART=ct       only the CT liver/spleen table against TotalSegmentator
#   SEG_BENCH_PART=table15  only the Table 15 layout (fuzzy thresholds on the shared MR and CT)
#   SEG_BENCH_PART=mr       the MR parts only: phantoms, the real T1, Table 15, variable/constant
#                           step and their bars (with SEG_BENCH_PART=ct beside it: the whole
#                           accuracy part in two processes)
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
# (user + sys) and the report; a failing run is recorded (st), not fatal
run() {
  local name=$1 in=$2; shift 2
  rm -f "$TMP/$name.json" "$TMP/$name.nii.gz"
  /usr/bin/time -f "%e %M %U %S" -o "$TMP/$name.time" "$W" segment "$in" -o "$TMP/$name.nii.gz" \
    --report "$TMP/$name.json" "$@" > /dev/null 2> "$TMP/$name.err" || true
}
# st NAME: "ok", "not built" (the method's stage answers 'not built yet') or "failed ERROR"
st() {
  "$PY" - "$TMP/$1.json" <<'PY'
import json, sys
try:
    r = json.load(open(sys.argv[1]))
except (OSError, ValueError):
    print("failed (no report)"); sys.exit()
print("ok" if r.get("ok") else "not built" if "not built" in r.get("message", "") else "failed " + r.get("error", "?"))
PY
}
cpu() { awk '{printf "%.1f", $3 + $4}' "$TMP/$1.time"; }
wall() { cut -d' ' -f1 "$TMP/$1.time"; }
mb() { echo $(( $(cut -d' ' -f2 "$TMP/$1.time") / 1024 )); }
# bar TEXT OK: one line "bar TEXT: met" or "NOT MET"
bar() { printf 'bar %s: %s\n' "$1" "$([ "$2" = 1 ] && echo met || echo "NOT MET")"; }
# ge X Y: 1 when both are numbers and X >= Y
ge() { awk -v x="$1" -v y="$2" 'BEGIN { print (x ~ /^[0-9.]+$/ && y ~ /^[0-9.]+$/ && x + 0 >= y + 0) ? 1 : 0 }'; }
# seconds per iteration of the loop (stages 1-4 summed over iterations / iterations) and the
# one-off setup of the engine (its wall time minus the loop's)
loop_spi() { field "$1" "(r['lbf']['seconds_box']+r['lbf']['seconds_fit']+r['lbf']['seconds_step'])/max(1,r['lbf']['iterations'])"; }
setup_s() { field "$1" "round(r['lbf']['seconds']-r['lbf']['seconds_box']-r['lbf']['seconds_fit']-r['lbf']['seconds_step'],2)"; }
PART=${SEG_BENCH_PART:-all}
# A: "WM GM whole" per run, S: its status (st), IT/SEC: LBF iterations/seconds, DICE: CT organ Dice
declare -A A IT SEC S T1 DICE
# aom2 NAME REF: "WM GM whole" of labels 3, 2
aom2() {
  "$W" aom "$2" "$TMP/$1.nii.gz" --labels 2,3 | "$PY" -c 'import json, sys
d = {x["label_a"]: x["aom"] for x in json.load(sys.stdin)["labels"]}
print("%.4f %.4f %.4f" % (d[3], d[2], (d[3] + d[2]) / 2), end="")'
}
field() { "$PY" -c "import json,sys; r=json.load(open(sys.argv[1])); print(eval(sys.argv[2]))" "$TMP/$1.json" "$2"; }
whole() { echo "${A[$1]:-}" | awk '{print $3}'; }

# Table 15's layout: a, b, c, T1, T2 of fwe, cheng (fuzzy) and kapur (crisp) on the shared MR (the
# mr-brain profile's brain domain; the T1 table's runs when they exist) and CT (ct-bone's body)
table15() {
  echo
  echo "Table 15 layout - thresholds on the shared MR and CT (256 bins of the domain's range): fwe = fuzzy"
  echo "weighted entropy, cheng = Cheng's fuzzy entropy (memberships a < b < c, T1 = (a+b)/2, T2 = (b+c)/2 where"
  echo "they cross 0.5), kapur = crisp two-threshold entropy; MR grey values inside mr-brain's brain domain,"
  echo "CT in HU over ct-bone's body (> -200 HU)"
  printf '%-24s %-7s %-9s %-9s %-9s %-9s %-9s\n' image method a b c T1 T2
  for img in mr ct; do
    for m in fwe cheng kapur; do
      local n="t15.$img.$m"
      if [ "$img" = mr ] && [ -s "$TMP/t1.$m.json" ]; then n="t1.$m"
      elif [ "$img" = mr ]; then run "$n" "$TP_SHARED/mr-brain/dicom" --profile mr-brain --method "$m"
      else run "$n" "$TP_SHARED/ct-abdomen/dicom" --profile ct-bone --method "$m"; fi
      local lab="MR T1 (mr-brain/dicom)"; [ "$img" = ct ] && lab="CT (ct-abdomen/dicom)"
      local s; s=$(st "$n")
      if [ "$s" != ok ]; then printf '%-24s %-7s %s\n' "$lab" "$m" "$s"; continue; fi
      printf '%-24s %-7s %s\n' "$lab" "$m" "$(field "$n" "' '.join('%-9s' % v for v in ([('%.1f' % r['fuzzy'][k]) for k in 'abc'] if 'fuzzy' in r else ['-'] * 3) + [('%.1f' % t) for t in r['thresholds']])")"
    done
  done
}
if [ "$PART" = table15 ]; then table15; exit 0; fi

if [ "$PART" = all ] || [ "$PART" = mr ]; then
groups="group1_n3_rf0 group2_n9_rf0 group3_n3_rf40 group4_n9_rf40"
[ -n "${SEG_BENCH_QUICK:-}" ] && groups="group1_n3_rf0 group4_n9_rf40"
# every method of mr-brain's three tissues (the seeded region, watershed, graphcut segment one organ)
methods="lbf lbf-const kmeans fcm kfcm flicm aco mrf otsu kapur fwe cheng"
for g in $groups; do
  for m in $methods; do
    run "$g.$m" "$TP_SHARED/phantom/$g/dicom" --profile mr-brain --method "$m"
    S[$g.$m]=$(st "$g.$m")
    [ "${S[$g.$m]}" = ok ] || continue
    A[$g.$m]=$(aom2 "$g.$m" "$TRUTH")
    case $m in lbf*) IT[$g.$m]=$(field "$g.$m" "r['lbf']['iterations']")
                     SEC[$g.$m]=$(field "$g.$m" "round(r['lbf']['seconds'],1)") ;; esac
  done
  # the constant step at the variable step's base tau0 (lbf-const alone takes the whole bound,
  # 3 tau0: g <= 3 leaves the variable step a third of it)
  t0=$(field "$g.lbf" "r['lbf']['tau0']")
  run "$g.lbf-const1" "$TP_SHARED/phantom/$g/dicom" --profile mr-brain --method lbf-const --tau0 "$t0"
  S[$g.lbf-const1]=$(st "$g.lbf-const1")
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
label() { case $1 in lbf) echo "LBF var. step (eq.24)";; lbf-const1) echo "LBF const. tau0";;
  lbf-const) echo "LBF const. 3tau0=bound";; *) echo "$1";; esac; }
for m in lbf lbf-const1 lbf-const ${methods#lbf lbf-const }; do
  printf '%-22s' "$(label "$m")"
  for g in $groups; do
    if [ "${S[$g.$m]}" = ok ]; then read -r w gm wh <<< "${A[$g.$m]}"; printf '| %-8s %-8s %-8s' "$w" "$gm" "$wh"
    else printf '| %-26s' "${S[$g.$m]}"; fi
  done; echo
done
echo
echo "Seconds (the whole command, wall) and peak memory (MB) of the runs above"
printf '%-22s' "method"
for g in $groups; do printf '| %-14s' "$g"; done; echo
for m in lbf lbf-const1 lbf-const ${methods#lbf lbf-const }; do
  printf '%-22s' "$(label "$m")"
  for g in $groups; do
    if [ "${S[$g.$m]}" = ok ]; then printf '| %-14s' "$(wall "$g.$m") s $(mb "$g.$m")"; else printf '| %-14s' "-"; fi
  done; echo
done

echo
echo "Real T1 (mr-brain/dicom, 142x178x142) against FSL FAST (fast_crisp_labels), mr-brain profile"
printf '%-22s %-8s %-8s %-8s %-6s %-8s %-8s %-8s %-8s\n' method WM GM whole iters "lbf s" "total s" "cpu s" "peak MB"
for m in $methods; do
  run "t1.$m" "$TP_SHARED/mr-brain/dicom" --profile mr-brain --method "$m"
  S[t1.$m]=$(st "t1.$m")
  if [ "${S[t1.$m]}" != ok ]; then printf '%-22s %s\n' "$m" "${S[t1.$m]}"; continue; fi
  T1[$m]=$(aom2 "t1.$m" "$FAST")
  read -r w gm wh <<< "${T1[$m]}"
  its=-; ls=-
  case $m in lbf*) its=$(field "t1.$m" "r['lbf']['iterations']"); ls=$(field "t1.$m" "round(r['lbf']['seconds'],1)");; esac
  printf '%-22s %-8s %-8s %-8s %-6s %-8s %-8s %-8s %-8s\n' "$m" "$w" "$gm" "$wh" "$its" "$ls" "$(wall "t1.$m")" \
    "$(cpu "t1.$m")" "$(mb "t1.$m")"
done

table15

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

fi # PART = all or mr

if [ "$PART" = all ] || [ "$PART" = ct ]; then
echo
echo "CT (ct-abdomen/dicom, 512x512x20) against TotalSegmentator, seed = deepest point of the organ"
echo "(region = region growing + leak cut, no LBF; cpu s = user + sys)"
printf '%-8s %-12s %-8s %-8s %-8s %-8s %-6s\n' organ method Dice seconds "cpu s" "peak MB" iters
for o in "liver 5" "spleen 1"; do
  set -- $o
  seed=$("$PY" "$SEED" "$TS" "$2")
  for m in lbf lbf-const region watershed graphcut kmeans; do
    run "ct.$1.$m" "$TP_SHARED/ct-abdomen/dicom" --profile ct-organ --seed-mm "$seed" --method "$m"
    S[ct.$1.$m]=$(st "ct.$1.$m")
    if [ "${S[ct.$1.$m]}" != ok ]; then printf '%-8s %-12s %s\n' "$1" "$m" "${S[ct.$1.$m]}"; continue; fi
    d=$("$PY" "$SEED" --dice "$TS" "$2" "$TMP/ct.$1.$m.nii.gz")
    DICE[$1.$m]=$d
    its=-; case $m in lbf*) its=$(field "ct.$1.$m" "r['lbf']['iterations']");; esac
    printf '%-8s %-12s %-8s %-8s %-8s %-8s %-6s\n' "$1" "$m" "$d" "$(wall "ct.$1.$m")" \
      "$(cpu "ct.$1.$m")" "$(mb "ct.$1.$m")" "$its"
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
    d=$(st "ct.$1.s$k")
    if [ "$d" = ok ]; then d=$("$PY" "$SEED" --dice "$TS" "$2" "$TMP/ct.$1.s$k.nii.gz"); ds="$ds $d"; fi
    printf '%-8s %-26s %-9s %-8s\n' "$1" "$seed" "$depth" "$d"
  done < "$TMP/seeds.$1"
  echo "$ds" | awk -v o="$1" '{mn = 1; s = 0; for (i = 1; i <= NF; i++) {s += $i; if ($i < mn) mn = $i}
    if (NF) printf "%-8s mean %.4f  min %.4f over %d seeds\n", o, s / NF, mn, NF}'
done
fi # PART = all or ct

# the bars of issues 4, 17 and 19, from the runs above
if [ "$PART" != speed ]; then
echo
echo "Bars (issues 4, 17, 19)"
if [ "$PART" != ct ]; then
  # issue 4: LBF whole >= 0.95 on group 1 and >= 0.90 on group 4, above K-means, FCM and KFCM in
  # every group; issue 17: at or above the Potts-MRF in every group
  for gb in "group1_n3_rf0 0.95" "group4_n9_rf40 0.90"; do
    set -- $gb
    case " $groups " in *" $1 "*) ;; *) continue;; esac
    l=$(whole "$1.lbf")
    bar "LBF whole AOM >= $2 on $1 (${l:-${S[$1.lbf]}})" "$(ge "$l" "$2")"
  done
  for g in $groups; do
    l=$(whole "$g.lbf")
    for m in kmeans fcm kfcm; do
      o=$(whole "$g.$m")
      bar "LBF whole AOM > $m's on $g (${l:-${S[$g.lbf]}} vs ${o:-${S[$g.$m]}})" \
        "$(awk -v x="$l" -v y="$o" 'BEGIN { print (x ~ /^[0-9.]+$/ && y ~ /^[0-9.]+$/ && x + 0 > y + 0) ? 1 : 0 }')"
    done
    o=$(whole "$g.mrf")
    bar "LBF whole AOM >= mrf's on $g (${l:-${S[$g.lbf]}} vs ${o:-${S[$g.mrf]}})" "$(ge "$l" "$o")"
  done
  l=$(echo "${T1[lbf]:-}" | awk '{print $3}')
  bar "LBF whole AOM >= 0.92 on the real T1 against FAST (${l:-${S[t1.lbf]}})" "$(ge "$l" 0.92)"
  if [ "${S[t1.lbf]}" = ok ]; then
    x=$(awk -v kb="$(cut -d' ' -f2 "$TMP/t1.lbf.time")" 'BEGIN { printf "%.2f", kb * 1024 / (142 * 178 * 142 * 4) }')
    bar "mr-brain peak memory <= 8x the float input on the real T1 (${x}x)" "$(awk -v x="$x" 'BEGIN { print x <= 8 ? 1 : 0 }')"
  else
    bar "mr-brain peak memory <= 8x the float input on the real T1 (${S[t1.lbf]})" 0
  fi
  for g in group2_n9_rf0 group4_n9_rf40; do
    case " $groups " in *" $g "*) ;; *) continue;; esac
    f=$(whole "$g.flicm"); c=$(whole "$g.fcm")
    bar "flicm whole AOM > fcm's on $g (${f:-${S[$g.flicm]}} vs ${c:-${S[$g.fcm]}})" \
      "$(awk -v x="$f" -v y="$c" 'BEGIN { print (x != "" && y != "" && x + 0 > y + 0) ? 1 : 0 }')"
  done
  for g in $groups; do
    a=$(whole "$g.aco"); k=$(whole "$g.kmeans")
    bar "aco whole AOM >= kmeans's on $g (${a:-${S[$g.aco]}} vs ${k:-${S[$g.kmeans]}})" "$(ge "$a" "$k")"
  done
  slow=""; nb=""
  for m in $methods; do
    if [ "${S[t1.$m]}" != ok ]; then nb="$nb $m"; continue; fi
    awk -v t="$(wall "t1.$m")" 'BEGIN { exit !(t > 60) }' && slow="$slow $m ($(wall "t1.$m") s)"
  done
  mx=$(for m in $methods; do if [ "${S[t1.$m]}" = ok ]; then echo "$(wall "t1.$m") s (cpu $(cpu "t1.$m") s) $m"; fi; done | sort -n | tail -1)
  bar "every method <= 60 s on the shared MR brain (slowest: ${mx:-none}${slow:+; over:$slow}${nb:+; not run:$nb})" \
    "$([ -z "$slow$nb" ] && echo 1 || echo 0)"
fi
if [ "$PART" != mr ]; then
  for o in liver spleen; do
    for m in graphcut watershed; do
      d=${DICE[$o.$m]:-}; r=${DICE[$o.region]:-}
      bar "$m Dice >= region's on the shared CT $o (${d:-${S[ct.$o.$m]}} vs ${r:-${S[ct.$o.region]}})" "$(ge "$d" "$r")"
    done
  done
fi
fi # the bars
if [ "$PART" = ct ] || [ "$PART" = mr ]; then exit 0; fi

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
bar "256^3 generic LBF <= 0.1 s per iteration ($(printf '%.3f' "$spi") s)" "$(awk -v t="$spi" 'BEGIN { print t <= 0.1 ? 1 : 0 }')"
x=$(awk -v kb="$(cut -d' ' -f2 "$TMP/s256.time")" 'BEGIN { printf "%.2f", kb * 1024 / (256 * 256 * 256 * 4) }')
bar "256^3 generic LBF peak memory <= 8x the float input (${x}x)" "$(awk -v x="$x" 'BEGIN { print x <= 8 ? 1 : 0 }')"
for m in lbf; do
  t=$(cut -d' ' -f1 "$TMP/t1.$m.time"); kb=$(cut -d' ' -f2 "$TMP/t1.$m.time")
  crop=$(field "t1.$m" "'x'.join(str(h-l) for l,h in zip(r['crop_lo'],r['crop_hi']))")
  cv=$(field "t1.$m" "(lambda d: d[0]*d[1]*d[2])([h-l for l,h in zip(r['crop_lo'],r['crop_hi'])])")
  spi=$(field "t1.$m" "r['lbf']['seconds_per_iteration']")
  printf 'mr-brain end to end on the 142x178x142 T1: %s s (bar 20), %s iterations, %.3f s/iteration on the %s crop = %.3f s at 256^3-equivalent, peak RSS %s MB = %.1f x the float input; CPU %s s\n' \
    "$t" "$(field "t1.$m" "r['lbf']['iterations']")" "$spi" "$crop" "$(echo "$spi * 16777216 / $cv" | bc -l)" \
    "$((kb / 1024))" "$(echo "$kb * 1024 / (142 * 178 * 142 * 4)" | bc -l)" "$(cpu "t1.$m")"
  bar "mr-brain end to end <= 20 s on the real T1 ($t s)" "$(awk -v t="$t" 'BEGIN { print t <= 20 ? 1 : 0 }')"
  x=$(awk -v kb="$kb" 'BEGIN { printf "%.2f", kb * 1024 / (142 * 178 * 142 * 4) }')
  bar "mr-brain peak memory <= 8x the float input (${x}x)" "$(awk -v x="$x" 'BEGIN { print x <= 8 ? 1 : 0 }')"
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
bt=$(cut -d' ' -f1 "$TMP/bone300.time")
bar "ct-bone on 512x512x300 <= 60 s end to end ($bt s)" "$(awk -v t="$bt" 'BEGIN { print t <= 60 ? 1 : 0 }')"
x=$(awk -v kb="$kb" 'BEGIN { printf "%.2f", kb * 1024 / (512 * 512 * 300 * 4) }')
bar "ct-bone peak memory <= 8x the float input (${x}x)" "$(awk -v x="$x" 'BEGIN { print x <= 8 ? 1 : 0 }')"
