#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# ingest_assoc: association-level behaviour of tetrapacsd. An allow-list rejects unknown callers with
# the proper reason; a called AE title other than ours is rejected with its reason; garbage bytes, a peer that vanishes mid-instance, an association idle past the
# timeout (idle between messages and stalled mid-dataset) each end that association, leave no partial
# file and do not disturb others; SIGTERM during a storescu burst stops the server (exit 0) with every
# acknowledged instance present.
set -euo pipefail
. "$(dirname "$0")/../lib.sh"

[ -x "$TP_SEND" ] || tp_fail "$TP_SEND not built"
DATA=$TP_TMP/data
TS=$TP_SHARED/dicom-ts/In
tp_start_server "$DATA" --association-timeout-s 2 \
  --allow 'RIGHT@127.0.0.1' --allow 'OTHERHOST@10.9.8.7' --allow 'TP_SEND@*' --allow 'STORESCU@*'
P=$TP_DICOM_PORT
tmp_empty() { [ -z "$(ls -A "$DATA/tmp")" ]; }

# --- allow-list
tp_check "echoscu -aet RIGHT is accepted" echoscu -aet RIGHT -aec TETRAPACS 127.0.0.1 "$P"
for who in WRONG OTHERHOST; do
  if echoscu -aet $who -aec TETRAPACS 127.0.0.1 "$P" > "$TP_TMP/echo.$who" 2>&1; then
    tp_fail "echoscu -aet $who was accepted"
  fi
  grep -qi 'Rejected Permanent' "$TP_TMP/echo.$who" && grep -qi 'Calling AE Title Not Recognized' "$TP_TMP/echo.$who" ||
    { cat "$TP_TMP/echo.$who"; tp_fail "$who: not rejected permanent with 'calling AE title not recognized'"; }
  tp_log "ok: $who rejected: $(grep -i 'reason' "$TP_TMP/echo.$who" | head -n1)"
done

# --- the called AE title is ours (spaces around it do not count), else rejected: a misrouted push
tp_check "echoscu -aec ' TETRAPACS ' is accepted" echoscu -aet RIGHT -aec ' TETRAPACS ' 127.0.0.1 "$P"
for called in WRONGAE TETRAPACS2 ANY-SCP; do
  if echoscu -aet RIGHT -aec "$called" 127.0.0.1 "$P" > "$TP_TMP/echo.c.$called" 2>&1; then
    tp_fail "echoscu -aec $called was accepted"
  fi
  grep -qi 'Rejected Permanent' "$TP_TMP/echo.c.$called" && grep -qi 'Called AE Title Not Recognized' "$TP_TMP/echo.c.$called" ||
    { cat "$TP_TMP/echo.c.$called"; tp_fail "called $called: not rejected permanent with 'called AE title not recognized'"; }
done
grep -q 'reason="called AE title is not TETRAPACS"' "$TP_SERVER_LOG" || tp_fail "the rejection is not logged with its reason"
tp_log "ok: wrong called AE titles rejected"

# --- garbage bytes: the server closes that connection soon, and serves the next caller.
"$TP_PY" - "$P" <<'EOF' || tp_fail "garbage bytes: the server did not close the connection within 10 s"
import os, socket, sys, time
s = socket.create_connection(("127.0.0.1", int(sys.argv[1])), timeout=10)
try:
    s.sendall(os.urandom(8192))
    s.sendall(b"\x01\x00\x00\x00\x00\x44" + os.urandom(0x44))  # an A-ASSOCIATE-RQ of nonsense
except OSError:
    pass  # already closed on us: fine
t = time.time()
try:
    while s.recv(65536):
        pass
except socket.timeout:
    sys.exit(1)
except OSError:
    pass  # reset: closed
print("garbage: connection closed by the server after %.2f s" % (time.time() - t))
EOF
tp_check "storescu still succeeds after garbage" storescu -aet STORESCU -aec TETRAPACS 127.0.0.1 "$P" "$TS/1.dcm"
tp_check "tmp/ empty after garbage" tmp_empty

# --- a peer that vanishes mid-instance (tp_send exits after 100 kB of a 380 kB dataset).
vanish_sop=$(tp_dcm_tag "$TS/2.dcm" 0008,0018)
rc=0; "$TP_SEND" --truncate-after 100000 127.0.0.1 "$P" "$TS/2.dcm" > "$TP_TMP/vanish.out" || rc=$?
cat "$TP_TMP/vanish.out"
[ $rc = 4 ] && grep -q TRUNCATED "$TP_TMP/vanish.out" || tp_fail "tp_send did not truncate (exit $rc)"
tp_check "tmp/ empty within 5 s of the peer vanishing" tp_wait_for 5 tmp_empty
[ "$(tp_sql "$DATA" "SELECT count(*) FROM instances WHERE sop_uid = '$vanish_sop'")" = 0 ] ||
  tp_fail "the half-sent instance was indexed"
tp_check "storescu still succeeds after a vanished peer" storescu -aet STORESCU -aec TETRAPACS 127.0.0.1 "$P" "$TS/3.dcm"

# --- idle past --association-timeout-s 2, between messages: the server aborts; C-ECHO after 4 s fails.
rc=0; "$TP_SEND" --idle 4 127.0.0.1 "$P" > "$TP_TMP/idle.out" || rc=$?
cat "$TP_TMP/idle.out"
[ $rc = 3 ] && grep -q 'ECHO STATUS=NONE' "$TP_TMP/idle.out" || tp_fail "an association idle for 4 s was not aborted (exit $rc)"
tp_log "ok: idle association aborted by the server"

# --- stalled mid-dataset: the server aborts it and removes the partial file, while serving others.
stall_sop=$(tp_dcm_tag "$TS/5.dcm" 0008,0018)
"$TP_SEND" --stall-s 6 --stall-after 60000 127.0.0.1 "$P" "$TS/5.dcm" > "$TP_TMP/stall.out" &
stall_pid=$!
TP_PIDS+=("$stall_pid")
tp_wait_for 5 grep -q STALLED "$TP_TMP/stall.out" || tp_fail "tp_send did not stall"
tp_check "another association is served while one is stalled" echoscu -aet RIGHT -aec TETRAPACS 127.0.0.1 "$P"
sleep 3.5   # past the 2 s timeout, while tp_send still sleeps
tp_check "tmp/ empty once the stalled association timed out" tmp_empty
rc=0; wait "$stall_pid" || rc=$?
cat "$TP_TMP/stall.out"
[ $rc = 3 ] && grep -q "STATUS=NONE" "$TP_TMP/stall.out" || tp_fail "the stalled store was not aborted (exit $rc)"
[ "$(tp_sql "$DATA" "SELECT count(*) FROM instances WHERE sop_uid = '$stall_sop'")" = 0 ] ||
  tp_fail "the stalled instance was indexed"
tp_check "store consistent after the association faults" tp_check_store "$DATA"

# --- SIGTERM during a storescu burst, with another association stalled mid-dataset for 20 s: the
# server stops within its 2 s grace (not waiting for the stalled one), exits 0, and every instance
# storescu saw succeed is there.
tp_stop_server_checked
tp_start_server "$DATA" --association-timeout-s 30 --shutdown-grace-s 2
P=$TP_DICOM_PORT
"$TP_SEND" --stall-s 20 --stall-after 60000 127.0.0.1 "$P" "$TS/6.dcm" > "$TP_TMP/stall2.out" &
stall2_pid=$!
TP_PIDS+=("$stall2_pid")
tp_wait_for 5 grep -q STALLED "$TP_TMP/stall2.out" || tp_fail "tp_send did not stall"
tp_make_copies "$TP_TMP/burst" 200 "$TP_SHARED"/ct-abdomen/dicom/*.dcm
log=$TP_TMP/burst.log
storescu -v -xv -aet STORESCU -aec TETRAPACS 127.0.0.1 "$P" "$TP_TMP"/burst/*.dcm > "$log" 2>&1 &
burst_pid=$!
TP_PIDS+=("$burst_pid")
acked() { [ "$(tp_storescu_acked "$log" | wc -l)" -ge "$1" ]; }
tp_wait_for 30 acked 10 || { cat "$log"; tp_fail "the burst did not get 10 instances through"; }
# (the stalled association guarantees one in flight; the burst most likely is too)
kill -0 "$burst_pid" 2>/dev/null && tp_log "SIGTERM with the burst in flight" || tp_log "note: the burst was over before SIGTERM"
kill -TERM "$TP_SERVER_PID"
t0=$(date +%s)
rc=0; wait "$TP_SERVER_PID" || rc=$?
t1=$(date +%s)
[ $rc = 0 ] || { tail -n 20 "$TP_SERVER_LOG"; tp_fail "tetrapacsd exited $rc on SIGTERM"; }
[ $((t1 - t0)) -le 6 ] || tp_fail "SIGTERM took $((t1 - t0)) s (grace 2 s; a stalled association must not hold the stop)"
wait "$burst_pid" || true
kill "$stall2_pid" 2>/dev/null || true
n_acked=$(tp_check_acked "$DATA" "$log")
[ "$n_acked" -ge 10 ] || tp_fail "only $n_acked acknowledged"
tp_log "ok: SIGTERM after $((t1 - t0)) s, exit 0; all $n_acked acknowledged instances indexed and equal to what was sent"
tp_check "store consistent after SIGTERM (tmp/ empty, files match rows)" tp_check_store "$DATA"

# --- max_associations: with 2 held open, a third caller is rejected transiently; later accepted.
tp_start_server "$DATA" --max-associations 2 --association-timeout-s 10
P=$TP_DICOM_PORT
held=()
for i in 1 2; do
  "$TP_SEND" --idle 4 127.0.0.1 "$P" > "$TP_TMP/held.$i" 2>&1 &
  held+=($!); TP_PIDS+=($!)
done
sleep 1.5
if echoscu -aec TETRAPACS 127.0.0.1 "$P" > "$TP_TMP/echo.third" 2>&1; then tp_fail "a third association was accepted with --max-associations 2"; fi
grep -qi 'Rejected Transient' "$TP_TMP/echo.third" || { cat "$TP_TMP/echo.third"; tp_fail "third association not rejected transiently"; }
tp_log "ok: third association rejected: $(grep -i 'reason' "$TP_TMP/echo.third" | head -n1)"
for p in "${held[@]}"; do wait "$p" || tp_fail "a held association failed: $(cat "$TP_TMP"/held.*)"; done
grep -q 'ECHO STATUS=0x0000' "$TP_TMP/held.1" && grep -q 'ECHO STATUS=0x0000' "$TP_TMP/held.2" || tp_fail "held associations did not complete their echo"
tp_check "a caller is accepted again once the others are gone" echoscu -aec TETRAPACS 127.0.0.1 "$P"
tp_stop_server_checked
tp_log "PASS ingest_assoc"
