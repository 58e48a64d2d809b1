#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# `mesh` (the profile from the mask's header, which segment wrote) of the ct-organ spleen of the shared 20-slice CT, seeded at the point
# deepest inside TotalSegmentator's spleen (volume, segment, mesh: about 30 s). Where the field of
# view cuts the organ its surface has a rim folded at 38 degrees; a remesher allowed to sharpen it
# to 31 leaves ears there (the tetrahedron on the rim edge's two faces, four surface vertices) at
# 17.2 degrees and a tip at 17.97, so the default edge's mesh left the bar and mesh made it again
# at a shorter edge (edge_tries 2, twice the time). The remesher's fold bound of 36 degrees and its
# cleanup (ears' apexes moved over the edge, tips collapsed, flipped or moved) must give a mesh
# within [18, 160] at the default edge: without --allow-degraded (exit 0, degraded false), one
# surface meshed (edge_tries 1), the surface within the remesher's bound (dist_max_mm <= 0.45
# voxel), and `meshinfo --surface` must pass every check against the surface mesh wrote.
. "$(dirname "$0")/../lib.sh"
W=$TP_BIN/tetrapacs-worker
R=$TP_SHARED/ct-abdomen/reference/totalsegmentator.nii.gz
tp_check "volume" "$W" volume "$TP_SHARED/ct-abdomen/dicom" -o "$TP_TMP/ct.nii.gz" -q
seed=$("$TP_PY" "$TP_ROOT/tests/bench/seg_seed.py" "$R" 1)
tp_log "spleen seed (LPS mm): $seed"
tp_check "segment ct-organ spleen" "$W" segment "$TP_TMP/ct.nii.gz" --profile ct-organ --seed-mm "$seed" \
  -o "$TP_TMP/spleen.nii.gz" -q
tp_log "mesh ct-organ spleen, no --profile (no --allow-degraded: a degraded mesh exits 106)"
"$W" mesh "$TP_TMP/spleen.nii.gz" -o "$TP_TMP/spleen.vtu" --surface-out "$TP_TMP/spleen.off.gz" -q \
  > "$TP_TMP/spleen.json" || tp_fail "mesh ct-organ spleen exited $? ($(head -c 300 "$TP_TMP/spleen.json"))"
"$TP_PY" -c 'import json, sys
j = json.load(open(sys.argv[1]))
vox = min(j["voxel_mm"])
print("tets %d, dihedral %.3f..%.3f, degraded %s, edge %.3f mm after %d surfaces, min fold %.2f, dist_max %.3f mm" % (
      j["tets"], j["min_dihedral"], j["max_dihedral"], j["degraded"], j["edge_mm"], j["edge_tries"],
      j["remesh"]["min_fold"], j["remesh"]["dist_max_mm"]))
sys.exit(0 if j["profile"] == "ct-organ" and j["profile_from"] == "mask header" and j["min_dihedral"] >= 18 and j["max_dihedral"] <= 160 and j["degraded"] is False
         and j["quality_bar"]["met"] is True and j["edge_tries"] == 1
         and j["remesh"]["dist_max_mm"] <= 0.45 * vox + 1e-9 else 1)' "$TP_TMP/spleen.json" ||
  tp_fail "ct-organ spleen: not meshed as ct-organ, the default edge's mesh outside [18, 160] (retried), or off the distance bound"
tp_check_mesh_valid "$TP_TMP/spleen.vtu" "$TP_TMP/spleen.off.gz"
tp_log "ok: ct-organ spleen within [18, 160] at the default edge"
