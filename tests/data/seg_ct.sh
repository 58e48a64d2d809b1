#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# ct-organ and ct-bone on the real 20-slice abdominal CT (JPEG 2000, through the real loader).
# ct-organ: the liver and the spleen, each seeded at the point deepest inside TotalSegmentator's
# organ (iterated erosion, anisotropic spacing respected), given in LPS mm; Dice against
# TotalSegmentator's organ (liver label 5, spleen label 1) >= 0.90 through both geometries; two
# seeds whose first growth leaked (a spleen seed at 2 mm, a liver seed on every second slice)
# grown adaptively after the cut, Dice >= 0.93 and >= 0.85.
# ct-bone: label 1 only, in the series' grid, covering the reference's dense bone (vertebrae and
# ribs at >= 300 HU). A seed outside the volume is refused (TP_ESEED); a seed in fat grows no organ
# and is refused as implausible (TP_ESEG).
. "$(dirname "$0")/../lib.sh"
W=$TP_BIN/tetrapacs-worker
C=$TP_SHARED/ct-abdomen/dicom
R=$TP_SHARED/ct-abdomen/reference/totalsegmentator.nii.gz
# liver (label 5) and spleen (label 1): the spleen's region growing runs through the hilum into
# the stomach wall (same HU); the leak cut of organ.c must take that off
for o in "liver 5" "spleen 1"; do
  set -- $o
  seed=$("$TP_PY" "$TP_ROOT/tests/bench/seg_seed.py" "$R" "$2")
  tp_log "$1 seed (LPS mm): $seed"
  tp_check "ct-organ $1" "$W" segment "$C" -o "$TP_TMP/$1.nii.gz" --profile ct-organ --seed-mm "$seed" \
    --report "$TP_TMP/$1.json"
  # the report says what the leak cut did: an opening radius scanned, the opened region inside the
  # grown one, the anchor at least as deep as the seed; stage 4 gives back at most what the LBF took
  tp_check "$1 report: leak cut figures" "$TP_PY" -c 'import json,sys
g=json.load(open(sys.argv[1]))["organ"]; print(g)
sys.exit(0 if g["radii_scanned"] >= 1 and g["open_mm"] > 0 and 0 < g["opened_voxels"] <= g["grown_voxels"]
         and g["anchor_depth_mm"] >= g["seed_depth_mm"] - 1e-6 and 0 <= g["leak_drop"] < 1
         and 0 <= g["pv_restored"] <= g["lbf_removed"] < g["opened_voxels"] else 1)' "$TP_TMP/$1.json"
  d=$("$TP_PY" "$TP_ROOT/tests/bench/seg_seed.py" --dice "$R" "$2" "$TP_TMP/$1.nii.gz")
  tp_log "$1 Dice vs TotalSegmentator: $d"
  tp_check "$1 Dice >= 0.90" awk -v a="$d" 'BEGIN {exit !(a >= 0.90)}'
done
# seeds away from the deepest point whose first growth leaked and was cut (organ.c stage 1: grown
# again with the adaptive trend outside what the cut took off): a spleen seed 10 mm deep (random
# seed 3 of bench-seg-seeds), and a liver seed 11.3 mm deep on every second slice (4 mm), whose
# one-mean growth took one perfusion territory only (region Dice 0.79 there)
"$W" volume "$C" -o "$TP_TMP/ct2.nii.gz" -q > /dev/null
"$TP_PY" "$TP_ROOT/tests/bench/seg_seeds.py" skip2 "$TP_TMP/ct2.nii.gz" "$TP_TMP/ct4.nii.gz"
for c in "spleen 1 95.21,-126.96,-774.50 $C 0.93" "liver 5 -126.46,-114.27,-776.50 $TP_TMP/ct4.nii.gz 0.85"; do
  set -- $c
  tp_check "ct-organ $1 seed $3" "$W" segment "$4" -o "$TP_TMP/s.nii.gz" --profile ct-organ --seed-mm "$3" \
    --report "$TP_TMP/s.json" -q
  tp_check "$1 seed $3: adapted after a leak cut" "$TP_PY" -c 'import json,sys
g=json.load(open(sys.argv[1]))["organ"]; print(g)
sys.exit(0 if g["adapted"] else 1)' "$TP_TMP/s.json"
  d=$("$TP_PY" "$TP_ROOT/tests/bench/seg_seed.py" --dice "$R" "$2" "$TP_TMP/s.nii.gz")
  tp_log "$1 seed $3 Dice vs TotalSegmentator: $d"
  tp_check "$1 seed $3 Dice >= $5" awk -v a="$d" -v b="$5" 'BEGIN {exit !(a >= b)}'
done
rc=0; "$W" segment "$C" -o "$TP_TMP/x.nii.gz" --profile ct-organ --seed-mm 0,0,5000 2> "$TP_TMP/err" || rc=$?
tp_check "seed outside refused with TP_ESEED's exit status 81" test "$rc" -eq 81
grep -q "outside the volume" "$TP_TMP/err" || tp_fail "no clear message: $(cat "$TP_TMP/err")"
# inside the volume but in the air beside the body (10 mm in from the first slice's corner): no organ
corner=$(tp_dcm_tag "$(ls "$C"/*.dcm | head -n1)" 0020,0032)
air=$(echo "$corner" | awk -F'\\' '{printf "%.2f,%.2f,%.2f", $1 + 10, $2 + 10, $3}')
rc=0; "$W" segment "$C" -o "$TP_TMP/x.nii.gz" --profile ct-organ --seed-mm "$air" 2> "$TP_TMP/err" || rc=$?
tp_check "seed in the air outside the body ($air) refused with TP_ESEED's exit status 81" test "$rc" -eq 81
grep -q "soft-tissue window" "$TP_TMP/err" || tp_fail "no clear message: $(cat "$TP_TMP/err")"
tp_check "ct-bone" "$W" segment "$C" -o "$TP_TMP/bone.nii.gz" --profile ct-bone --report "$TP_TMP/bone.json"
tp_check "volume (HU)" "$W" volume "$C" -o "$TP_TMP/ct.nii.gz"
# a seed in fat (the deepest point of the largest smooth region at -100 +- 20 HU) is soft tissue by
# the seed check, but what grows from it is no organ: refused as implausible (TP_ESEG, exit 80)
fat=$("$TP_PY" - "$TP_TMP/ct.nii.gz" <<'PY'
import sys
import nibabel as nib, numpy as np
from scipy import ndimage as ndi
c = nib.load(sys.argv[1]); d = np.asarray(c.dataobj).astype(float)
m = ndi.uniform_filter(d, (7, 7, 3)); v = ndi.uniform_filter(d * d, (7, 7, 3)) - m * m
fat = (np.abs(m + 100) < 20) & (v < 400)
lab, n = ndi.label(fat)
big = lab == 1 + np.argmax(ndi.sum(fat, lab, range(1, n + 1)))
p = np.unravel_index(np.argmax(ndi.distance_transform_edt(big)), d.shape)
print("%.2f,%.2f,%.2f" % tuple((c.affine @ [*p, 1])[:3]))
PY
)
tp_log "seed in fat (RAS mm): $fat"
rc=0; "$W" segment "$C" -o "$TP_TMP/x.nii.gz" --profile ct-organ --seed-ras "$fat" 2> "$TP_TMP/err" || rc=$?
tp_check "seed in fat refused with TP_ESEG's exit status 80" test "$rc" -eq 80
grep -q "implausible organ" "$TP_TMP/err" || tp_fail "no clear message: $(cat "$TP_TMP/err")"
tp_log "$(cat "$TP_TMP/err")"
tp_check "bone mask" "$TP_PY" - "$TP_TMP/bone.nii.gz" "$R" "$TP_TMP/ct.nii.gz" <<'PY'
import sys
import nibabel as nib, numpy as np
m, r, c = nib.load(sys.argv[1]), nib.load(sys.argv[2]), nib.load(sys.argv[3])
assert m.shape == c.shape and np.allclose(m.affine, c.affine, atol=1e-4)
M = np.asarray(m.dataobj)
assert set(np.unique(M)) == {0, 1}
# the reference's dense bone: vertebrae and ribs (labels.json: 25..50, 92..115) at >= 300 HU
R = np.asarray(r.dataobj)
A = np.linalg.inv(c.affine) @ r.affine
ijk = np.indices(R.shape).reshape(3, -1)
q = np.rint(A[:3, :3] @ ijk + A[:3, 3:]).astype(int)
hu = np.asarray(c.dataobj)[q[0], q[1], q[2]].reshape(R.shape)
B = M[q[0], q[1], q[2]].reshape(R.shape) > 0
bone = (((R >= 25) & (R <= 50)) | ((R >= 92) & (R <= 115))) & (hu >= 300)
cov = (B & bone).sum() / bone.sum()
print("dense-bone coverage %.3f of %d voxels" % (cov, bone.sum()))
assert cov > 0.9, cov
PY
