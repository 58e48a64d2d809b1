#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# `mesh --profile ct-bone` on a block of the ct-bone mask of the shared 20-slice CT (voxels 237-326
# x 318-407, every slice, the geometry kept; volume, segment, mesh: about 15 s). The remeshed bone
# surface has surface edges whose fold (the region's angle there) is 33-35 degrees, below twice
# the 18-degree goal: two tets sharing such an edge cannot both reach 18 wherever their interior
# vertex goes, and the one tet on its two subfaces is bad too; the quality stage's subface split
# (tetq.c) gets them there. The block's surface has one such edge, folded at 34.8 degrees. Its
# mesh must meet the quality bar [18, 160] without --allow-degraded (exit 0, degraded false), and
# `meshinfo --surface` must pass every check: the split keeps the boundary a subdivision of the
# meshed surface and the volume the surface's. The whole mask (a minute more) is bench-mesh's
# `bone` row.
. "$(dirname "$0")/../lib.sh"
W=$TP_BIN/tetrapacs-worker
tp_check "volume" "$W" volume "$TP_SHARED/ct-abdomen/dicom" -o "$TP_TMP/ct.nii.gz" -q
tp_check "segment ct-bone" "$W" segment "$TP_TMP/ct.nii.gz" --profile ct-bone -o "$TP_TMP/bone.nii.gz" -q
"$TP_PY" - "$TP_TMP/bone.nii.gz" "$TP_TMP/blk.nii.gz" <<'PY'
import sys, numpy as np, nibabel as nib
im = nib.load(sys.argv[1]); d = np.asarray(im.dataobj)
lo = np.array([237, 318, 0])
blk = d[237:327, 318:408, :].astype(np.uint8)
aff = im.affine.copy(); aff[:3, 3] = im.affine[:3, :3] @ lo + im.affine[:3, 3]
nib.save(nib.Nifti1Image(blk, aff), sys.argv[2])
PY
for m in blk; do
  tp_log "mesh ct-bone, $m (no --allow-degraded: a degraded mesh exits 106)"
  "$W" mesh "$TP_TMP/$m.nii.gz" --profile ct-bone -o "$TP_TMP/$m.vtu" --surface-out "$TP_TMP/$m.off.gz" -q \
    > "$TP_TMP/$m.json" || tp_fail "mesh ct-bone $m exited $? ($(head -c 300 "$TP_TMP/$m.json"))"
  "$TP_PY" -c 'import json, sys
j = json.load(open(sys.argv[1]))
print("tets %d, dihedral %.3f..%.3f, degraded %s, remesh min fold %.2f" % (j["tets"], j["min_dihedral"],
      j["max_dihedral"], j["degraded"], j["remesh"]["min_fold"]))
sys.exit(0 if j["min_dihedral"] >= 18 and j["max_dihedral"] <= 160 and j["degraded"] is False
         and j["quality_bar"]["met"] is True else 1)' "$TP_TMP/$m.json" || tp_fail "ct-bone $m mesh outside [18, 160]"
  tp_check_mesh_valid "$TP_TMP/$m.vtu" "$TP_TMP/$m.off.gz"
done
