#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# `mesh --profile mr-brain --label 1` (the CSF) of the shared MR brain resampled to 2 mm (volume
# --spacing 2, segment, mesh). Its remeshed surface has a flat subface against an input edge inside
# one input triangle: boundary recovery split the subface's missing interior edges ever nearer to
# that edge until a split point fell on an existing vertex (exit 103, TP_ERECOVER); Ruppert's rule
# for interior edges (cdt.c, split_edge) splits the encroached edge instead. The mesh must be made
# (exit 0 with --allow-degraded), within [18, 160] or flagged degraded, and `meshinfo --surface`
# must pass every check against the surface mesh wrote.
. "$(dirname "$0")/../lib.sh"
W=$TP_BIN/tetrapacs-worker
tp_check "volume --spacing 2" "$W" volume "$TP_SHARED/mr-brain/dicom" -o "$TP_TMP/t1.nii.gz" -q --spacing 2
tp_check "segment mr-brain" "$W" segment "$TP_TMP/t1.nii.gz" --profile mr-brain -o "$TP_TMP/brain.nii.gz" -q
tp_log "mesh mr-brain label 1 (CSF) at 2 mm"
"$W" mesh "$TP_TMP/brain.nii.gz" --profile mr-brain --label 1 -o "$TP_TMP/csf.vtu" \
  --surface-out "$TP_TMP/csf.off.gz" --min-dihedral 0 --allow-degraded -q > "$TP_TMP/csf.json" ||
  tp_fail "mesh mr-brain label 1 exited $? ($(head -c 300 "$TP_TMP/csf.json"))"
"$TP_PY" -c 'import json, sys
j = json.load(open(sys.argv[1]))
print("tets %d, dihedral %.3f..%.3f, degraded %s, edge %.3f mm after %d surfaces" % (
      j["tets"], j["min_dihedral"], j["max_dihedral"], j["degraded"], j["edge_mm"], j["edge_tries"]))
within = j["min_dihedral"] >= 18 and j["max_dihedral"] <= 160
sys.exit(0 if j["tets"] > 0 and (within or j["degraded"] is True) else 1)' "$TP_TMP/csf.json" ||
  tp_fail "CSF mesh outside [18, 160] and not flagged degraded"
"$W" meshinfo "$TP_TMP/csf.vtu" --surface "$TP_TMP/csf.off.gz" > "$TP_TMP/meshinfo.json" ||
  tp_fail "meshinfo: invalid"
"$TP_PY" -c 'import json, sys
j = json.load(open(sys.argv[1]))
for c in j["checks"]: print("  %s %s: %s" % ("ok  " if c["ok"] else "FAIL", c["name"], c["detail"]))
sys.exit(0 if j["valid"] and all(c["ok"] for c in j["checks"]) else 1)' "$TP_TMP/meshinfo.json" ||
  tp_fail "meshinfo did not say valid with every check passed"
tp_log "ok: mr-brain CSF at 2 mm meshed"
