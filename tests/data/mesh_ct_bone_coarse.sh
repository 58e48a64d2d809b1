#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# `mesh --profile ct-bone` of the ct-bone mask of the shared CT resampled to 4.5 mm (volume
# --spacing 4.5, segment, mesh: about 10 s). Remeshed to the default edge, 2 voxels (9 mm), the
# surface spans plates of bone one or two voxels thick and the mesh leaves the bar (2.96-173.23
# degrees); mesh then remeshes to the shorter edges of PIPE_EDGE_RETRY (pipe.h) and keeps the first
# mesh within the bar. It must meet [18, 160] without --allow-degraded (exit 0, degraded false)
# after more than one surface (edge_tries > 1, edge_mm below 9), the surface within the remesher's
# bound (dist_max_mm <= 0.45 voxel), and `meshinfo --surface` must pass every check against the
# surface mesh wrote: the VTU and --surface-out are of the same, kept, attempt. The retries run
# inside the check stage: its progress on stderr must move ("check NN %" lines) between the check's
# start and its end, not sit silent through them.
. "$(dirname "$0")/../lib.sh"
W=$TP_BIN/tetrapacs-worker
tp_check "volume --spacing 4.5" "$W" volume "$TP_SHARED/ct-abdomen/dicom" -o "$TP_TMP/ct.nii.gz" -q --spacing 4.5
tp_check "segment ct-bone" "$W" segment "$TP_TMP/ct.nii.gz" --profile ct-bone -o "$TP_TMP/bone.nii.gz" -q
tp_log "mesh ct-bone 4.5 mm (no --allow-degraded: a degraded mesh exits 106)"
"$W" mesh "$TP_TMP/bone.nii.gz" --profile ct-bone -o "$TP_TMP/bone.vtu" --surface-out "$TP_TMP/bone.off.gz" \
  > "$TP_TMP/bone.json" 2> "$TP_TMP/bone.err" || tp_fail "mesh ct-bone exited $? ($(head -c 300 "$TP_TMP/bone.json"))"
grep ' check ' "$TP_TMP/bone.err"
sed -n '/\] check \.\.\./,/\] check done/p' "$TP_TMP/bone.err" | grep -Eq '\] check +[0-9]+ %' ||
  tp_fail "no progress line of the check stage between its start and its end (the retries ran silent)"
"$TP_PY" -c 'import json, sys
j = json.load(open(sys.argv[1]))
print("tets %d, dihedral %.3f..%.3f, degraded %s, edge %.3f mm after %d surfaces, dist_max %.3f mm" % (
      j["tets"], j["min_dihedral"], j["max_dihedral"], j["degraded"], j["edge_mm"], j["edge_tries"],
      j["remesh"]["dist_max_mm"]))
sys.exit(0 if j["min_dihedral"] >= 18 and j["max_dihedral"] <= 160 and j["degraded"] is False
         and j["quality_bar"]["met"] is True and j["edge_tries"] > 1 and j["edge_mm"] < 9
         and j["remesh"]["dist_max_mm"] <= 0.45 * 4.5 + 1e-9 else 1)' "$TP_TMP/bone.json" ||
  tp_fail "ct-bone 4.5 mm mesh outside [18, 160], not retried, or off the distance bound"
tp_check_mesh_valid "$TP_TMP/bone.vtu" "$TP_TMP/bone.off.gz"
tp_log "ok: ct-bone 4.5 mm within [18, 160]"
