#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# ingest_restart: the index outlives the process. tetrapacsd starts on an index that tp_idxfill
# pre-filled through schema.sql (20,000 synthetic instances, series already stable) and counts it;
# a series still 'receiving' when the server stops becomes stable after a restart (stable-series
# detection lives in SQLite and is re-armed at start-up), without touching the other series.
set -euo pipefail
. "$(dirname "$0")/../lib.sh"

[ -x "$TP_TOOLS/tp_idxfill" ] || tp_fail "$TP_TOOLS/tp_idxfill not built"
DATA=$TP_TMP/data
CT=$TP_SHARED/ct-abdomen/dicom
tp_check "tp_idxfill pre-fills 20000 instances" "$TP_TOOLS/tp_idxfill" "$DATA" 20000
stable0=$(tp_sql "$DATA" "SELECT count(*) FROM series WHERE state = 'stable'")
[ "$stable0" = 200 ] || tp_fail "tp_idxfill made $stable0 stable series, expected 200"

tp_start_server "$DATA" --stable-age-s 30
[ "$(tp_health_field instances)" = 20000 ] || tp_fail "health does not count the 20000 pre-filled instances"
tp_check "storescu -xv pushes the CT onto the pre-filled index" storescu -xv -aec TETRAPACS 127.0.0.1 "$TP_DICOM_PORT" "$CT"/*.dcm
[ "$(tp_health_field instances)" = 20020 ] || tp_fail "health does not count 20020"
ct_series=$(tp_dcm_tag "$CT/001.dcm" 0020,000e)
q="SELECT state FROM series WHERE series_uid = '$ct_series'"
[ "$(tp_sql "$DATA" "$q")" = receiving ] || tp_fail "the CT series is not receiving right after the push"
tp_stop_server_checked
[ "$(tp_sql "$DATA" "$q")" = receiving ] || tp_fail "the CT series turned stable before its 30 s (stopped after a few)"

# Restart with a short stable age: the series left receiving is picked up from SQLite.
tp_start_server "$DATA" --stable-age-s 1
ct_stable() { [ "$(tp_sql "$DATA" "$q")" = stable ]; }
tp_check "after a restart the CT series becomes stable (detection re-armed from SQLite)" tp_wait_for 15 ct_stable
[ "$(tp_sql "$DATA" "SELECT count(*) FROM series WHERE state = 'stable'")" = 201 ] || tp_fail "not 201 stable series"
[ "$(tp_sql "$DATA" "SELECT count(*) FROM series WHERE state = 'stable' AND stable_at IS NULL")" = 0 ] || tp_fail "a stable series without stable_at"
[ "$(tp_health_field instances)" = 20020 ] || tp_fail "health does not count 20020 after the restart"
# The pushed instances are intact (the synthetic rows have no files, so tp_check_store does not apply).
declare -A SENT=()
while read -r f sop _rest; do SENT[$sop]=$f; done < <("$TP_PY" "$TP_INGEST_HELPERS/dcm_compare.py" --tags "$CT"/*.dcm)
: > "$TP_TMP/pairs"
while IFS='|' read -r sop path hash; do
  f=${SENT[$sop]:-}
  [ -n "$f" ] || tp_fail "row $sop matches no CT file"
  echo "$f $DATA/$path" >> "$TP_TMP/pairs"
  [ "$(xxhsum -H2 "$DATA/$path" | cut -d' ' -f1)" = "$hash" ] ||
    tp_fail "$path: hash differs from the index"
done < <(tp_sql "$DATA" "SELECT i.sop_uid, i.path, i.hash FROM instances i JOIN series s ON s.pk = i.series_pk WHERE s.series_uid = '$ct_series'")
[ "$(wc -l < "$TP_TMP/pairs")" = 20 ] || tp_fail "not 20 CT rows"
tp_check "the 20 CT instances equal the files sent" "$TP_PY" "$TP_INGEST_HELPERS/dcm_compare.py" "$TP_TMP/pairs"
[ "$(tp_sql "$DATA" 'PRAGMA integrity_check')" = ok ] || tp_fail "integrity_check"
tp_stop_server_checked
tp_log "PASS ingest_restart"
