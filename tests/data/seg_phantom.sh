#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# Regression check of the mr-brain profile's accuracy (not its time) on the group-1 phantom
# (BrainWeb-style T1, 3 % noise, no INU), through the real DICOM loader and the real commands:
# LBF "whole" (mean of the GM and WM AOM, eq. 26) must stay at or above the issue's bar 0.95
# (measured 0.961 when this test was written) and above K-means on the same input; the mask
# must be in the series' own grid and geometry (compared with `volume`'s NIfTI by nibabel); the
# report says which start the LBF took and why (seg.c's rule: K-means at 3 % noise, where noise
# alone mixes no classes; the Potts-MRF at 9 %, group 4, with the MRF's run figures).
. "$(dirname "$0")/../lib.sh"
W=$TP_BIN/tetrapacs-worker
G=$TP_SHARED/phantom/group1_n3_rf0/dicom
T=$TP_SHARED/phantom/truth/labels.nii.gz
[ -d "$G" ] || tp_fail "missing $G"
whole() { "$W" aom "$T" "$1" --labels 2,3 | "$TP_PY" -c 'import json, sys
l = json.load(sys.stdin)["labels"]; print("%.4f" % (sum(x["aom"] for x in l) / len(l)))'; }
tp_check "lbf segment" "$W" segment "$G" -o "$TP_TMP/lbf.nii.gz" --profile mr-brain --report "$TP_TMP/lbf.json"
tp_check "kmeans segment" "$W" segment "$G" -o "$TP_TMP/km.nii.gz" --profile mr-brain --method kmeans
tp_check "volume" "$W" volume "$G" -o "$TP_TMP/vol.nii.gz"
lw=$(whole "$TP_TMP/lbf.nii.gz")
kw=$(whole "$TP_TMP/km.nii.gz")
tp_log "whole AOM: lbf $lw, kmeans $kw"
"$W" aom "$T" "$TP_TMP/lbf.nii.gz" --labels 1,2,3
tp_check "lbf whole >= 0.95" awk -v a="$lw" 'BEGIN {exit !(a >= 0.95)}'
tp_check "lbf whole > kmeans whole" awk -v a="$lw" -v b="$kw" 'BEGIN {exit !(a > b)}'
tp_check "mask grid and labels" "$TP_PY" - "$TP_TMP/lbf.nii.gz" "$TP_TMP/vol.nii.gz" "$TP_TMP/lbf.json" <<'PY'
import json, sys
import nibabel as nib, numpy as np
m, v = nib.load(sys.argv[1]), nib.load(sys.argv[2])
assert m.shape == v.shape[:3], (m.shape, v.shape)
assert np.allclose(m.affine, v.affine, atol=1e-4), (m.affine, v.affine)
d = np.asarray(m.dataobj)
assert d.dtype == np.uint8 and set(np.unique(d)) == {0, 1, 2, 3}, np.unique(d)
r = json.load(open(sys.argv[3]))
assert r["ok"] and r["lbf"]["converged"], r["lbf"]
# the LBF's start: K-means, since at 3 % noise the closest classes are far apart in noise s.d.
s = r["lbf_start"]
assert s["method"] == "kmeans" and s["noise_error"] < 0.01 and s["separation"] > 4.65 and s["noise_sd"] > 0, s
assert "mrf" not in r, r.get("mrf")
print("grid", m.shape, "iterations", r["lbf"]["iterations"], "start", s)
PY
G4=$TP_SHARED/phantom/group4_n9_rf40/dicom
tp_check "lbf segment, group 4" "$W" segment "$G4" -o "$TP_TMP/lbf4.nii.gz" --profile mr-brain --report "$TP_TMP/lbf4.json"
tp_log "whole AOM group 4: lbf $(whole "$TP_TMP/lbf4.nii.gz")"
tp_check "group 4: the MRF start and its figures" "$TP_PY" - "$TP_TMP/lbf4.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
assert r["ok"], r
# at 9 % noise the classes mix: the Potts-MRF starts, its run figures in the report (EM
# iterations, 2 sweeps each, one s.d. per class, a bias field of mean 1 on its block grid)
s = r["lbf_start"]
assert s["method"] == "mrf" and s["noise_error"] > 0.01, s
f = r["mrf"]
assert f["iterations"] >= 1 and f["sweeps"] == 2 * f["iterations"] and len(f["sd"]) == 3, f
assert f["bias_fwhm_mm"] > 0 and all(n >= 1 for n in f["bias_grid"]) and f["bias_min"] <= 1 <= f["bias_max"], f
print("start", s, "mrf", f["iterations"], "iterations, converged", f["converged"])
PY
