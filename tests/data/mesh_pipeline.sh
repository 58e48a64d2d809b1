#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# `tetrapacs-worker mesh` end to end on a real mask without the quality stage (constrained
# Delaunay only: --radius-edge 0 --min-dihedral 0; degraded, exit 106 unless --allow-degraded,
# and meshinfo says so), on a block of the CT liver cut with nibabel
# (the geometry kept), then `meshinfo --surface`: every validity check must pass (positive,
# conforming, closed boundary equal to the meshed surface or a subdivision of it, volume equal to
# the surface's to 1e-9), VTK and meshio load the file without a warning, and damaged or wrong
# input is refused with the right exit status.
. "$(dirname "$0")/../lib.sh"
W=$TP_BIN/tetrapacs-worker
"$TP_PY" - "$TP_SHARED/ct-abdomen/reference/totalsegmentator.nii.gz" "$TP_TMP/liver_blk.nii.gz" <<'PY'
import sys, numpy as np, nibabel as nib
im = nib.load(sys.argv[1]); d = np.asarray(im.dataobj)
idx = np.argwhere(d == 5); c = (idx.min(0) + idx.max(0)) // 2
lo = np.maximum(c - [40, 40, 10], 0)
blk = d[lo[0]:lo[0] + 80, lo[1]:lo[1] + 80, :].astype(np.uint8)
aff = im.affine.copy(); aff[:3, 3] = im.affine[:3, :3] @ lo + im.affine[:3, 3]
nib.save(nib.Nifti1Image(blk, aff), sys.argv[2])
PY
tp_log "mesh (no quality stage) of a liver block: degraded, so exit 106 without --allow-degraded"
set +e
"$W" mesh "$TP_TMP/liver_blk.nii.gz" -o "$TP_TMP/l0.vtu" --label 5 --radius-edge 0 --min-dihedral 0 \
  > "$TP_TMP/mesh0.json" 2> "$TP_TMP/mesh0.err"; rc=$?
set -e
[ "$rc" -eq 106 ] || tp_fail "a mesh outside the quality bar: exit $rc, expected 106 (TP_EDEGRADED)"
grep -q "allow-degraded" "$TP_TMP/mesh0.err" || tp_fail "no line on stderr naming --allow-degraded"
[ -s "$TP_TMP/l0.vtu" ] || tp_fail "the degraded mesh was not written"
"$W" mesh "$TP_TMP/liver_blk.nii.gz" -o "$TP_TMP/l.vtu" --label 5 --radius-edge 0 --min-dihedral 0 --allow-degraded \
  --surface-out "$TP_TMP/l.off.gz" > "$TP_TMP/mesh.json" || tp_fail "mesh --allow-degraded exited $?"
cat "$TP_TMP/mesh.json"
cmp "$TP_TMP/l0.vtu" "$TP_TMP/l.vtu" || tp_fail "--allow-degraded changed the mesh"
# degraded exactly when an angle leaves [18, 160], with the reason; meshinfo says the same, and
# calls the mesh valid (validity is not quality)
"$TP_PY" -c 'import json, sys
j = json.load(open(sys.argv[1]))
out = j["min_dihedral"] < 18 or j["max_dihedral"] > 160
print("dihedral %.2f..%.2f degraded %s: %s" % (j["min_dihedral"], j["max_dihedral"], j["degraded"], j.get("degraded_reason")))
assert out and j["degraded"] is True and "quality bar [18, 160]" in j["degraded_reason"], j
assert j["quality_bar"]["met"] is False and j["quality_bar"]["min_dihedral"] == 18' "$TP_TMP/mesh.json" ||
  tp_fail "mesh JSON: degraded not said"
"$W" meshinfo "$TP_TMP/l.vtu" --text > "$TP_TMP/info.txt" || tp_fail "meshinfo --text exited $?"
grep -q "^quality: DEGRADED: dihedral angles" "$TP_TMP/info.txt" || tp_fail "meshinfo --text: no DEGRADED line"
grep -q "^result: valid, DEGRADED$" "$TP_TMP/info.txt" || tp_fail "meshinfo --text: result line $(tail -1 "$TP_TMP/info.txt")"
"$W" meshinfo "$TP_TMP/l.vtu" --surface "$TP_TMP/l.off.gz" > "$TP_TMP/info.json" || { cat "$TP_TMP/info.json"; tp_fail "meshinfo: invalid"; }
"$TP_PY" -c 'import json, sys
j = json.load(open(sys.argv[1]))
for c in j["checks"]: print("  %s %s: %s" % ("ok  " if c["ok"] else "FAIL", c["name"], c["detail"]))
sys.exit(0 if j["valid"] and all(c["ok"] for c in j["checks"]) and j["degraded"] is True and j["degraded_reason"] else 1)' "$TP_TMP/info.json" ||
  tp_fail "meshinfo did not say valid and degraded"
# the remesher never folds the surface: its smallest adjacent-face angle is at least
# min(30 degrees, the marching-tetrahedra surface's)
"$TP_PY" -c 'import json,sys; r=json.load(open(sys.argv[1]))["remesh"]
need=min(30.0, r["min_fold_in"]); print("adjacent-face angle: input", r["min_fold_in"], "remeshed", r["min_fold"])
sys.exit(0 if r["min_fold"] >= need - 1e-9 and r["min_fold_in"] > 0 else 1)' "$TP_TMP/mesh.json" ||
  tp_fail "the remeshed surface folds below min(30, the input's) degrees"
read -r NV NT < <("$TP_PY" -c 'import json,sys; f=json.load(open(sys.argv[1])); print(f["vertices"], f["tets"])' "$TP_TMP/mesh.json")
"$TP_PY" "$TP_ROOT/tests/data/mesh_vtu_readers.py" "$TP_TMP/l.vtu" "$NV" "$NT" || tp_fail "VTK/meshio check"
# the VTU points are LPS: the mesh's bounding box must match the mask's voxels mapped through the
# NIfTI affine and RAS->LPS (x, y negated), to within the 0.5 voxel the surface stays within
"$TP_PY" - "$TP_TMP/liver_blk.nii.gz" "$TP_TMP/l.vtu" <<'PY' || tp_fail "mesh not in LPS millimetres"
import sys, numpy as np, nibabel as nib, meshio
im = nib.load(sys.argv[1]); d = np.asarray(im.dataobj)
ijk = np.argwhere(d == 5)
ras = ijk @ im.affine[:3, :3].T + im.affine[:3, 3]
lps = ras * [-1, -1, 1]
m = meshio.read(sys.argv[2])
lo, hi = m.points.min(0), m.points.max(0)
vlo, vhi = lps.min(0), lps.max(0)
sp = np.abs(np.diag(im.affine[:3, :3]))
# surface passes half way between inside and outside voxel centres
ok = np.all(np.abs(lo - (vlo - sp / 2)) <= 0.5 * sp + 1e-6) and np.all(np.abs(hi - (vhi + sp / 2)) <= 0.5 * sp + 1e-6)
print("mesh box", lo, hi, "voxel box", vlo, vhi)
sys.exit(0 if ok else 1)
PY
tp_log "refusals"
set +e
"$W" meshinfo "$TP_TMP/nonexistent.vtu" > /dev/null 2>&1; rc=$?
[ "$rc" -eq 5 ] || tp_fail "missing file: exit $rc, expected 5 (TP_ENOENT)"
head -c 2000 "$TP_TMP/l.vtu" > "$TP_TMP/trunc.vtu"
"$W" meshinfo "$TP_TMP/trunc.vtu" > /dev/null 2>&1; rc=$?
[ "$rc" -eq 104 ] || tp_fail "truncated VTU: exit $rc, expected 104 (TP_EVTU)"
"$W" mesh "$TP_TMP/liver_blk.nii.gz" -o "$TP_TMP/x.vtu" --label 77 > /dev/null 2>&1; rc=$?
[ "$rc" -eq 82 ] || tp_fail "absent label: exit $rc, expected 82 (TP_EEMPTY)"
"$W" mesh "$TP_TMP/liver_blk.nii.gz" -o "$TP_TMP/x.vtu" --edge-mm -3 > /dev/null 2>&1; rc=$?
[ "$rc" -eq 2 ] || tp_fail "bad option: exit $rc, expected 2 (TP_EINVAL)"
"$W" meshinfo "$TP_TMP/l.vtu" --surface "$TP_SHARED/surfaces/heart_s2.off.gz" > "$TP_TMP/wrong.json"; rc=$?
[ "$rc" -eq 102 ] || tp_fail "meshinfo against another surface: exit $rc, expected 102 (TP_EMESH)"
grep -q '"valid":false' "$TP_TMP/wrong.json" || tp_fail "meshinfo did not say invalid against another surface"
set -e
tp_log "mesh pipeline ok"
