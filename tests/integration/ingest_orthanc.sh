#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# ingest_orthanc: Orthanc (the Debian package) as a real PACS pushing a study to tetrapacs. The CT is
# uploaded to a private Orthanc through its REST API, then Orthanc is asked to C-STORE the study to
# the modality "tetrapacs" (POST /modalities/tetrapacs/store); all 20 instances must arrive in
# tetrapacs (rows and files) with the same dataset Orthanc holds. Orthanc 1.10 has no bind-address
# option: its HTTP side answers loopback only (RemoteAccessAllowed false) and its DICOM side takes
# nothing from anyone (no echo or store from unknown callers; the only modality is tetrapacs).
set -euo pipefail
. "$(dirname "$0")/../lib.sh"

ORTHANC=${TP_ORTHANC:-/usr/sbin/Orthanc}
[ -x "$ORTHANC" ] || tp_fail "Orthanc not installed ($ORTHANC): run make deps"
DATA=$TP_TMP/data
CT=$TP_SHARED/ct-abdomen/dicom
tp_start_server "$DATA" --allow 'ORTHANC@127.0.0.1'

# tp_start_orthanc DIR: a private Orthanc on fresh loopback ports (sets OR_HTTP, OR_DICOM, OR_PID).
OR_HTTP=$(tp_free_port)
OR_DICOM=$(tp_free_port)
mkdir -p "$TP_TMP/orthanc/db"
cat > "$TP_TMP/orthanc/orthanc.json" <<EOF
{
  "Name": "tetrapacs-test",
  "StorageDirectory": "$TP_TMP/orthanc/db",
  "IndexDirectory": "$TP_TMP/orthanc/db",
  "StorageCompression": false,
  "HttpPort": $OR_HTTP,
  "DicomPort": $OR_DICOM,
  "DicomAet": "ORTHANC",
  "RemoteAccessAllowed": false,
  "AuthenticationEnabled": false,
  "DicomAlwaysAllowEcho": false,
  "DicomAlwaysAllowStore": false,
  "DicomCheckModalityHost": true,
  "DicomModalities": { "tetrapacs": [ "TETRAPACS", "127.0.0.1", $TP_DICOM_PORT ] },
  "Plugins": [],
  "SaveJobs": false
}
EOF
"$ORTHANC" "$TP_TMP/orthanc/orthanc.json" > "$TP_TMP/orthanc/log" 2>&1 &
OR_PID=$!
TP_PIDS+=("$OR_PID")
or_up() { curl -fsS "http://127.0.0.1:$OR_HTTP/system" > /dev/null 2>&1; }
tp_wait_for 30 or_up || { tail -n 20 "$TP_TMP/orthanc/log"; tp_fail "Orthanc did not start"; }

study=
for f in "$CT"/*.dcm; do
  study=$(curl -fsS -X POST "http://127.0.0.1:$OR_HTTP/instances" --data-binary "@$f" |
    "$TP_PY" -c 'import json,sys; print(json.load(sys.stdin)["ParentStudy"])')
done
n_or=$(curl -fsS "http://127.0.0.1:$OR_HTTP/studies/$study/instances" | "$TP_PY" -c 'import json,sys; print(len(json.load(sys.stdin)))')
[ "$n_or" = 20 ] || tp_fail "Orthanc holds $n_or instances, expected 20"
tp_log "ok: 20 instances uploaded to Orthanc (study $study)"

curl -fsS -X POST "http://127.0.0.1:$OR_HTTP/modalities/tetrapacs/store" \
  -d "{\"Resources\": [\"$study\"], \"Synchronous\": true}" > "$TP_TMP/store.json" ||
  { cat "$TP_TMP/store.json" 2>/dev/null; tail -n 20 "$TP_TMP/orthanc/log"; tp_fail "Orthanc's store to tetrapacs failed"; }
cat "$TP_TMP/store.json"; echo
[ "$(tp_sql "$DATA" 'SELECT count(*) FROM instances')" = 20 ] || tp_fail "tetrapacs holds $(tp_sql "$DATA" 'SELECT count(*) FROM instances') instances, expected 20"

# Each instance: what Orthanc holds = what tetrapacs stored (and = the original file).
curl -fsS "http://127.0.0.1:$OR_HTTP/studies/$study/instances" |
  "$TP_PY" -c 'import json,sys; [print(i["ID"], i["MainDicomTags"]["SOPInstanceUID"]) for i in json.load(sys.stdin)]' > "$TP_TMP/ids"
declare -A WHERE=()
while IFS='|' read -r sop path; do WHERE[$sop]=$path; done < <(tp_sql "$DATA" 'SELECT sop_uid, path FROM instances')
mkdir -p "$TP_TMP/or"
: > "$TP_TMP/pairs.or"
while read -r id sop; do
  curl -fsS "http://127.0.0.1:$OR_HTTP/instances/$id/file" -o "$TP_TMP/or/$id.dcm"
  [ -n "${WHERE[$sop]:-}" ] && [ -f "$DATA/${WHERE[$sop]}" ] || tp_fail "$sop: not stored in tetrapacs"
  echo "$TP_TMP/or/$id.dcm $DATA/${WHERE[$sop]}" >> "$TP_TMP/pairs.or"
done < "$TP_TMP/ids"
tp_check "tetrapacs's copies equal Orthanc's (datasets and transfer syntax)" "$TP_PY" "$TP_INGEST_HELPERS/dcm_compare.py" "$TP_TMP/pairs.or"
: > "$TP_TMP/pairs.orig"
while read -r f sop _rest; do echo "$f $DATA/${WHERE[$sop]}" >> "$TP_TMP/pairs.orig"; done < <("$TP_PY" "$TP_INGEST_HELPERS/dcm_compare.py" --tags "$CT"/*.dcm)
tp_check "tetrapacs's copies equal the original files" "$TP_PY" "$TP_INGEST_HELPERS/dcm_compare.py" "$TP_TMP/pairs.orig"
tp_log "ok: all 20 instances in tetrapacs equal Orthanc's (and the originals)"
tp_check "store consistent" tp_check_store "$DATA"
kill "$OR_PID"; wait "$OR_PID" 2>/dev/null || true
tp_stop_server_checked
tp_log "PASS ingest_orthanc"
