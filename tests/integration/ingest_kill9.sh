#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# ingest_kill9: kill -9 tetrapacsd in the middle of a storescu burst, restart it on the same data
# directory, and check that every instance storescu saw answered Success is indexed, its file exists,
# is readable, holds the dataset sent and has the indexed content hash; tmp/ is empty after the restart,
# the index passes PRAGMA integrity_check, and the rest of the burst can then be sent. Run twice: with
# the default `--sync file` (a new instance's file named and its row committed while its data and
# directory are fsynced, recovery removing a torn one) and with `--sync filesystem` (one syncfs per
# instance, then the row), each on a fresh data directory.
set -euo pipefail
. "$(dirname "$0")/../lib.sh"

N=200
BURST=$TP_TMP/burst
tp_make_copies "$BURST" $N "$TP_SHARED"/ct-abdomen/dicom/*.dcm
for mode in file filesystem; do
  DATA=$TP_TMP/data.$mode
  tp_start_server "$DATA" --sync "$mode"
  log=$TP_TMP/burst.$mode.log
  storescu -v -xv -aec TETRAPACS 127.0.0.1 "$TP_DICOM_PORT" "$BURST"/*.dcm > "$log" 2>&1 &
  burst_pid=$!
  TP_PIDS+=("$burst_pid")
  acked() { [ "$(tp_storescu_acked "$log" | wc -l)" -ge "$1" ]; }
  tp_wait_for 60 acked 30 || { tail -n 20 "$log"; tp_fail "the burst did not get 30 instances through"; }
  kill -0 "$burst_pid" 2>/dev/null || tp_fail "the burst was over before kill -9 (too fast: make it longer)"
  kill -9 "$TP_SERVER_PID"
  wait "$TP_SERVER_PID" 2>/dev/null || true
  rc=0; wait "$burst_pid" || rc=$?
  [ $rc != 0 ] || tp_fail "storescu reported no error although the server was killed"
  mapfile -t acked_files < <(tp_storescu_acked "$log")
  tp_log "sync $mode: killed -9 after ${#acked_files[@]} of $N acknowledged"
  [ ${#acked_files[@]} -lt $N ] || tp_fail "all $N were acknowledged before the kill"

  tp_start_server "$DATA" --sync "$mode"
  tp_check "tmp/ empty after restart" test -z "$(ls -A "$DATA/tmp")"
  tp_check "index and files consistent after kill -9 (integrity_check, hashes, no orphans)" tp_check_store "$DATA"
  n_checked=$(tp_check_acked "$DATA" "$log")
  [ "$n_checked" = ${#acked_files[@]} ] || tp_fail "checked $n_checked of ${#acked_files[@]}"
  tp_log "ok (sync $mode): all ${#acked_files[@]} acknowledged instances present, read whole by dcmdump, equal to what was sent"
  n0=$(tp_sql "$DATA" 'SELECT count(*) FROM instances')
  [ "$n0" -ge ${#acked_files[@]} ] && [ "$n0" -le $((${#acked_files[@]} + 1)) ] ||
    tp_fail "$n0 rows for ${#acked_files[@]} acknowledged (at most one more, the one in flight, may be there)"

  # The rest of the burst (and the one in flight) goes through after the restart.
  mapfile -t rest < <(comm -23 <(printf '%s\n' "$BURST"/*.dcm | sort) <(printf '%s\n' "${acked_files[@]}" | sort))
  tp_check "the other ${#rest[@]} instances go through after the restart" storescu -xv -aec TETRAPACS 127.0.0.1 "$TP_DICOM_PORT" "${rest[@]}"
  [ "$(tp_sql "$DATA" 'SELECT count(*) FROM instances')" = $N ] || tp_fail "not $N instances after resending"
  [ "$(tp_health_field instances)" = $N ] || tp_fail "health does not count $N instances"
  tp_stop_server_checked
  tp_check "store consistent at the end" tp_check_store "$DATA"
done
tp_log "PASS ingest_kill9"
