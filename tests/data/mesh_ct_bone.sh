#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# `mesh --profile ct-bone` end to end on the ct-bone mask of the shared 20-slice CT (volume,
# segment, mesh: about 70 s). The remeshed bone surface has surface edges whose fold (the region's
# angle there) is about 33 degrees, below twice the 18-degree goal: two tets sharing such an edge
# cannot both reach 18 wherever their interior vertex goes, and the one tet on its two subfaces
# is bad too (16.2 degrees here); the quality stage's subface split (tetq.c) gets it there. The
# mesh must meet the quality bar [18, 160] without --allow-degraded (exit 0, degraded false), and
# `meshinfo --surface` must pass every check: the split keeps the boundary a subdivision of the
# meshed surface and the volume the surface's.
. "$(dirname "$0")/../lib.sh"
W=$TP_BIN/tetrapacs-worker
tp_check "volume" "$W" volume "$TP_SHARED/ct-abdomen/dicom" -o "$TP_TMP/ct.nii.gz" -q
tp_check "segment ct-bone" "$W" segment "$TP_TMP/ct.nii.gz" --profile ct-bone -o "$TP_TMP/bone.nii.gz" -q
tp_log "mesh ct-bone (no --allow-degraded: a degraded mesh exits 106)"
"$W" mesh "$TP_TMP/bone.nii.gz" --profile ct-bone -o "$TP_TMP/bone.vtu" --surface-out "$TP_TMP/bone.off.gz" -q \
  > "$TP_TMP/mesh.json" || tp_fail "mesh ct-bone exited $? ($(head -c 300 "$TP_TMP/mesh.json"))"
"$TP_PY" -c 'import json, sys
j = json.load(open(sys.argv[1]))
print("tets %d, dihedral %.3f..%.3f, degraded %s, remesh min fold %.2f" % (j["tets"], j["min_dihedral"],
      j["max_dihedral"], j["degraded"], j["remesh"]["min_fold"]))
sys.exit(0 if j["min_dihedral"] >= 18 and j["max_dihedral"] <= 160 and j["degraded"] is False
         and j["quality_bar"]["met"] is True else 1)' "$TP_TMP/mesh.json" || tp_fail "ct-bone mesh outside [18, 160]"
"$W" meshinfo "$TP_TMP/bone.vtu" --surface "$TP_TMP/bone.off.gz" > "$TP_TMP/info.json" ||
  { cat "$TP_TMP/info.json"; tp_fail "meshinfo: invalid"; }
"$TP_PY" -c 'import json, sys
j = json.load(open(sys.argv[1]))
for c in j["checks"]: print("  %s %s: %s" % ("ok  " if c["ok"] else "FAIL", c["name"], c["detail"]))
sys.exit(0 if j["valid"] and all(c["ok"] for c in j["checks"]) and j["degraded"] is False else 1)' "$TP_TMP/info.json" ||
  tp_fail "meshinfo did not say valid and not degraded"
