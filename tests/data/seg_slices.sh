#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# mr-brain on thick slices, through the real DICOM loader and the real commands: the group-1
# phantom (3 % noise) with every second slice, a 2 mm series of 71 slices, segmented by the LBF
# and by KFCM; each mask is scored against the truth's same slices (the truth mapped onto the
# mask's grid). The LBF's lengths honour the spacing (lbf.h, "Lengths"): its whole AOM (eq. 26)
# must be at or above KFCM's (measured 0.9605 against 0.9595; with every axis taken as 1 mm the
# LBF gave 0.9567) and the mask must keep the series' 2 mm grid.
. "$(dirname "$0")/../lib.sh"
W=$TP_BIN/tetrapacs-worker
G=$TP_SHARED/phantom/group1_n3_rf0/dicom
T=$TP_SHARED/phantom/truth/labels.nii.gz
[ -d "$G" ] || tp_fail "missing $G"
mkdir -p "$TP_TMP/in"
i=0
for f in "$G"/*.dcm; do
  [ $((i % 2)) = 0 ] && ln -s "$f" "$TP_TMP/in/"
  i=$((i + 1))
done
# whole MASK: the mean of the GM and WM AOM, the truth mapped onto the mask's grid
whole() { "$W" aom "$1" "$T" --labels 2,3 -q | "$TP_PY" -c 'import json, sys
l = json.load(sys.stdin)["labels"]; print("%.4f" % (sum(x["aom"] for x in l) / len(l)))'; }
tp_check "lbf segment" "$W" segment "$TP_TMP/in" -o "$TP_TMP/lbf.nii.gz" --profile mr-brain -q
tp_check "kfcm segment" "$W" segment "$TP_TMP/in" -o "$TP_TMP/kfcm.nii.gz" --profile mr-brain --method kfcm -q
lw=$(whole "$TP_TMP/lbf.nii.gz")
kw=$(whole "$TP_TMP/kfcm.nii.gz")
tp_log "2 mm slices, whole AOM: lbf $lw, kfcm $kw"
tp_check "lbf whole >= kfcm whole on 2 mm slices" awk -v a="$lw" -v b="$kw" 'BEGIN {exit !(a >= b)}'
tp_check "lbf whole >= 0.955 on 2 mm slices" awk -v a="$lw" 'BEGIN {exit !(a >= 0.955)}'
tp_check "mask on the 2 mm grid" "$TP_PY" - "$TP_TMP/lbf.nii.gz" <<'PY'
import sys
import nibabel as nib
m = nib.load(sys.argv[1])
z = m.header.get_zooms()
assert m.shape[2] == 71 and abs(z[2] - 2.0) < 1e-3 and abs(z[0] - 1.0) < 1e-3, (m.shape, z)
PY
