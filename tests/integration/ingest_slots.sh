#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# ingest_slots: association slots, limits and timers, IPv6 and the allow-list's addresses, with the
# real tetrapacsd and DCMTK's echoscu/storescu. 20 TCP connections that never send an A-ASSOCIATE-RQ
# do not delay another caller (echoscu answered well within 2 s, storescu stores meanwhile); a
# caller beyond max_associations_per_peer or max_associations is rejected at once (transient,
# service provider, local limit exceeded), and with every rejector busy too the connection is
# closed at once; silent and half-sent requests are closed after association_request_timeout_s and
# their slots freed. IPv6: a listener on ::1 stores the CT from
# storescu (through a loopback relay: DCMTK 3.6.7's clients cannot address IPv6) with the peer
# recorded as ::1; a listener on :: takes IPv4 callers too (recorded as 127.0.0.1). allowed_callers
# with IPv6 addresses, v4/v6 ranges and a host name ("localhost", resolved at start-up and logged);
# a name that does not resolve stops the start with the reason.
set -euo pipefail
. "$(dirname "$0")/../lib.sh"

CT=("$TP_SHARED"/ct-abdomen/dicom/*.dcm)
DATA=$TP_TMP/data
RQ_S=3   # --association-request-timeout-s

# silent.py SRC PORT N HOLD_S OUT [PARTIAL]: N connections from SRC to 127.0.0.1:PORT that send nothing
# (or, with PARTIAL, the first 10 bytes of an A-ASSOCIATE-RQ); prints "opened" when all are up, then
# watches them for HOLD_S seconds and writes to OUT when the server closed each one ("never" if it did not).
cat > "$TP_TMP/silent.py" <<'EOF'
import json, socket, sys, time
src, port, n, hold, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4]), sys.argv[5]
partial = len(sys.argv) > 6
conns = []
t0 = time.time()
for _ in range(n):
    s = socket.socket()
    s.bind((src, 0))
    s.connect(("127.0.0.1", port))
    if partial:
        s.sendall(b"\x01\x00\x00\x00\x00\xcd\x00\x01\x00\x00")  # an RQ header announcing 205 bytes, then 4
    s.setblocking(False)
    conns.append(s)
print("opened", flush=True)
closed = [None] * n
while time.time() - t0 < hold and None in closed:
    for i, s in enumerate(conns):
        if closed[i] is None:
            try:
                if s.recv(4096) == b"":
                    closed[i] = round(time.time() - t0, 2)
            except BlockingIOError:
                pass
            except OSError:
                closed[i] = round(time.time() - t0, 2)
    time.sleep(0.02)
json.dump([c if c is not None else "never" for c in closed], open(out, "w"))
EOF

# relay.py LISTEN_PORT_FILE DST_HOST DST_PORT: accepts on 127.0.0.1 (a free port, written to the file)
# and forwards each connection to DST_HOST:DST_PORT (IPv6), both ways.
cat > "$TP_TMP/relay.py" <<'EOF'
import socket, sys, threading
portfile, dst, dport = sys.argv[1], sys.argv[2], int(sys.argv[3])
ls = socket.socket()
ls.bind(("127.0.0.1", 0))
ls.listen(64)
open(portfile, "w").write(str(ls.getsockname()[1]))
def pump(a, b):
    try:
        while True:
            d = a.recv(65536)
            if not d:
                break
            b.sendall(d)
    except OSError:
        pass
    try:
        b.shutdown(socket.SHUT_WR)
    except OSError:
        pass
while True:
    c, _ = ls.accept()
    u = socket.create_connection((dst, dport))
    threading.Thread(target=pump, args=(c, u), daemon=True).start()
    threading.Thread(target=pump, args=(u, c), daemon=True).start()
EOF

# timed_echo OUT ARGS...: echoscu ARGS, its output in OUT, its exit status in $echo_rc and its
# duration in seconds in $echo_s.
timed_echo() {
  local out=$1 t0 t1; shift
  t0=$(date +%s.%N)
  echo_rc=0
  echoscu "$@" > "$out" 2>&1 || echo_rc=$?
  t1=$(date +%s.%N)
  echo_s=$("$TP_PY" -c "print(round($t1 - $t0, 3))")
}
under() { "$TP_PY" -c "import sys; sys.exit(0 if $1 < $2 else 1)"; }
limit_rejected() {  # OUT: echoscu printed a transient, service-provider, local-limit rejection
  grep -q 'Rejected Transient' "$1" && grep -q 'Service Provider' "$1" && grep -q 'Local Limit Exceeded' "$1"
}
closed_within() {  # OUT LO HI: every connection was closed by the server between LO and HI seconds
  "$TP_PY" - "$@" <<'EOF'
import json, sys
c = json.load(open(sys.argv[1])); lo, hi = float(sys.argv[2]), float(sys.argv[3])
bad = [x for x in c if x == "never" or not lo <= x <= hi]
print("closed after", sorted(set(c), key=str)[:3], "...", "of", len(c))
sys.exit(1 if bad else 0)
EOF
}

tp_start_server "$DATA" --association-request-timeout-s $RQ_S --max-associations 16 --max-associations-per-peer 8
P=$TP_DICOM_PORT

# --- 20 silent connections from another peer (127.0.0.2): the acceptor never waits on them; an echo
# from 127.0.0.1 is answered at once, and a storescu push goes through while they are held.
"$TP_PY" "$TP_TMP/silent.py" 127.0.0.2 "$P" 20 $((RQ_S + 3)) "$TP_TMP/silent1.json" > "$TP_TMP/silent1.out" &
sil=$!; TP_PIDS+=("$sil")
tp_wait_for 5 grep -q opened "$TP_TMP/silent1.out" || tp_fail "20 silent connections could not be opened"
timed_echo "$TP_TMP/echo1" -aec TETRAPACS 127.0.0.1 "$P"
[ $echo_rc = 0 ] || { cat "$TP_TMP/echo1"; tp_fail "echoscu failed with 20 silent connections open"; }
under "$echo_s" 2 || tp_fail "echoscu took $echo_s s with 20 silent connections open (want < 2 s)"
tp_log "ok: echo answered in $echo_s s with 20 silent connections from 127.0.0.2 open"
t0=$(date +%s.%N)
storescu -xv -aec TETRAPACS 127.0.0.1 "$P" "${CT[@]}" > "$TP_TMP/store1" 2>&1 || { cat "$TP_TMP/store1"; tp_fail "storescu failed beside the silent connections"; }
store_s=$("$TP_PY" -c "print(round($(date +%s.%N) - $t0, 2))")
[ "$(tp_sql "$DATA" 'SELECT count(*) FROM instances')" = ${#CT[@]} ] || tp_fail "the CT was not stored beside the silent connections"
tp_log "ok: ${#CT[@]} instances stored in $store_s s while the silent connections were held"
wait "$sil"
closed_within "$TP_TMP/silent1.json" $((RQ_S - 1)) $((RQ_S + 2)) ||
  tp_fail "silent connections were not closed by the server after the ${RQ_S} s request timer"
grep -q 'peer=127.0.0.2 reason="no A-ASSOCIATE-RQ in time"' "$TP_SERVER_LOG" || tp_fail "the closed silent connections are not logged"
# of the 20, 8 held slots (the per-peer limit) and 12 were rejector reads: all closed by the timer
tp_log "ok: the 20 silent connections closed by the request timer"

# --- per-peer limit: 8 silent connections from 127.0.0.1 take its share; a 9th caller from there
# is rejected at once, while another peer still gets in (16 slots).
"$TP_PY" "$TP_TMP/silent.py" 127.0.0.1 "$P" 8 $((RQ_S + 2)) "$TP_TMP/silent2.json" > "$TP_TMP/silent2.out" &
sil=$!; TP_PIDS+=("$sil")
tp_wait_for 5 grep -q opened "$TP_TMP/silent2.out" || tp_fail "8 silent connections could not be opened"
timed_echo "$TP_TMP/echo2" -aec TETRAPACS 127.0.0.1 "$P"
[ $echo_rc != 0 ] && limit_rejected "$TP_TMP/echo2" ||
  { cat "$TP_TMP/echo2"; tp_fail "a 9th association from 127.0.0.1 was not rejected (transient, local limit exceeded)"; }
under "$echo_s" 1.5 || tp_fail "the per-peer rejection took $echo_s s (want at once)"
grep -q 'reason="max_associations_per_peer (8) reached for 127.0.0.1"' "$TP_SERVER_LOG" || tp_fail "per-peer rejection not logged"
tp_log "ok: 9th association from one peer rejected in $echo_s s: $(grep -i 'reason' "$TP_TMP/echo2" | head -n1)"
wait "$sil"
closed_within "$TP_TMP/silent2.json" $((RQ_S - 1)) $((RQ_S + 2)) || tp_fail "the per-peer silent connections were not closed"
timed_echo "$TP_TMP/echo2b" -aec TETRAPACS 127.0.0.1 "$P"
[ $echo_rc = 0 ] || { cat "$TP_TMP/echo2b"; tp_fail "127.0.0.1 not accepted again once its slots were freed"; }
tp_log "ok: accepted again once the request timer freed the peer's slots"

# --- max_associations: 8 silent from 127.0.0.2 and 8 from 127.0.0.3 fill the 16 slots; a caller
# from 127.0.0.1 is rejected at once.
"$TP_PY" "$TP_TMP/silent.py" 127.0.0.2 "$P" 8 $((RQ_S + 2)) "$TP_TMP/silent3a.json" > "$TP_TMP/silent3a.out" &
sa=$!; TP_PIDS+=("$sa")
"$TP_PY" "$TP_TMP/silent.py" 127.0.0.3 "$P" 8 $((RQ_S + 2)) "$TP_TMP/silent3b.json" > "$TP_TMP/silent3b.out" &
sb=$!; TP_PIDS+=("$sb")
tp_wait_for 5 grep -q opened "$TP_TMP/silent3a.out" && tp_wait_for 5 grep -q opened "$TP_TMP/silent3b.out" ||
  tp_fail "16 silent connections could not be opened"
timed_echo "$TP_TMP/echo3" -aec TETRAPACS 127.0.0.1 "$P"
[ $echo_rc != 0 ] && limit_rejected "$TP_TMP/echo3" ||
  { cat "$TP_TMP/echo3"; tp_fail "a 17th association was not rejected (transient, local limit exceeded)"; }
under "$echo_s" 1.5 || tp_fail "the max_associations rejection took $echo_s s (want at once)"
grep -q 'reason="max_associations (16) reached"' "$TP_SERVER_LOG" || tp_fail "max_associations rejection not logged"
tp_log "ok: 17th association rejected in $echo_s s"
wait "$sa" "$sb"

# --- a request that stops half-way holds its slot only until the timer; others are served meanwhile
"$TP_PY" "$TP_TMP/silent.py" 127.0.0.2 "$P" 1 $((RQ_S + 3)) "$TP_TMP/half.json" partial > "$TP_TMP/half.out" &
sh=$!; TP_PIDS+=("$sh")
tp_wait_for 5 grep -q opened "$TP_TMP/half.out" || tp_fail "half-sent request: cannot connect"
timed_echo "$TP_TMP/echo4" -aec TETRAPACS 127.0.0.1 "$P"
[ $echo_rc = 0 ] && under "$echo_s" 2 || tp_fail "echoscu beside a half-sent request: rc $echo_rc, $echo_s s"
wait "$sh"
closed_within "$TP_TMP/half.json" $((RQ_S - 1)) $((RQ_S + 2)) || tp_fail "a half-sent request was not closed after the timer"
grep -q 'reason="the A-ASSOCIATE-RQ did not arrive in full in time"' "$TP_SERVER_LOG" || tp_fail "half-sent request not logged"
tp_log "ok: half-sent request closed by the timer"
tp_check "accepted once every timer has run out" echoscu -aec TETRAPACS 127.0.0.1 "$P"
tp_stop_server_checked

# --- every rejector busy too (1 slot, 32 rejector reads held by silent connections): a further
# connection is closed at once rather than left waiting
tp_start_server "$TP_TMP/data-rej" --association-request-timeout-s $RQ_S --max-associations 1 --max-associations-per-peer 1
PR=$TP_DICOM_PORT
"$TP_PY" "$TP_TMP/silent.py" 127.0.0.2 "$PR" 33 $((RQ_S + 2)) "$TP_TMP/silent5.json" > "$TP_TMP/silent5.out" &
sil=$!; TP_PIDS+=("$sil")
tp_wait_for 5 grep -q opened "$TP_TMP/silent5.out" || tp_fail "33 silent connections could not be opened"
sleep 0.3
"$TP_PY" "$TP_TMP/silent.py" 127.0.0.3 "$PR" 1 2 "$TP_TMP/silent6.json" > /dev/null
closed_within "$TP_TMP/silent6.json" 0 1 || tp_fail "a connection beyond the slots and every rejector was not closed at once"
timed_echo "$TP_TMP/echo5" -aec TETRAPACS 127.0.0.1 "$PR"
[ $echo_rc != 0 ] && under "$echo_s" 1.5 || { cat "$TP_TMP/echo5"; tp_fail "echoscu with every rejector busy: rc $echo_rc after $echo_s s (want a failure at once)"; }
grep -q 'reason="max_associations (1) reached; 32 rejections already in progress"' "$TP_SERVER_LOG" ||
  tp_fail "the connection closed with every rejector busy is not logged"
wait "$sil"
closed_within "$TP_TMP/silent5.json" $((RQ_S - 1)) $((RQ_S + 2)) || tp_fail "the slot's and rejectors' silent connections were not closed"
tp_check "served again once the rejectors are free" echoscu -aec TETRAPACS 127.0.0.1 "$PR"
tp_log "ok: with every rejector busy a connection is closed at once ($echo_s s for echoscu)"
tp_stop_server_checked

# --- IPv6: a listener on ::1 only, with an allow-list of IPv6 entries. storescu reaches it through a
# relay on 127.0.0.1 that connects to [::1], so the server's peer is ::1.
tp_start_server "$TP_TMP/data6" --dicom-bind ::1 --allow 'STORESCU@::1' --allow 'ECHOSCU@fd00::/8' \
  --allow 'V4SCU@127.0.0.0/8'
P6=$TP_DICOM_PORT
grep -q "scp: listening aet=TETRAPACS bind=::1 port=$P6" "$TP_SERVER_LOG" || tp_fail "not listening on ::1"
if echoscu -aet V4SCU -aec TETRAPACS 127.0.0.1 "$P6" > "$TP_TMP/echo6v4" 2>&1; then tp_fail "a listener on ::1 was reached over IPv4"; fi
"$TP_PY" "$TP_TMP/relay.py" "$TP_TMP/relay6.port" ::1 "$P6" &
relay=$!; TP_PIDS+=("$relay")
tp_wait_for 5 test -s "$TP_TMP/relay6.port" || tp_fail "the relay did not start"
R6=$(cat "$TP_TMP/relay6.port")
storescu -xv -aec TETRAPACS 127.0.0.1 "$R6" "${CT[@]}" > "$TP_TMP/store6" 2>&1 || { cat "$TP_TMP/store6"; tp_fail "storescu over IPv6 failed"; }
[ "$(tp_sql "$TP_TMP/data6" 'SELECT count(*) FROM instances')" = ${#CT[@]} ] || tp_fail "the CT was not stored over IPv6"
grep -q 'association accepted assoc=[0-9]* calling=STORESCU peer=::1 ' "$TP_SERVER_LOG" || tp_fail "the IPv6 peer is not recorded as ::1"
tp_check "store consistent after the IPv6 push" tp_check_store "$TP_TMP/data6"
tp_log "ok: ${#CT[@]} instances stored over IPv6 loopback, peer ::1"
if echoscu -aet ECHOSCU -aec TETRAPACS 127.0.0.1 "$R6" > "$TP_TMP/echo6" 2>&1; then tp_fail "ECHOSCU from ::1 accepted (entry fd00::/8)"; fi
grep -q 'Calling AE Title Not Recognized' "$TP_TMP/echo6" || { cat "$TP_TMP/echo6"; tp_fail "ECHOSCU from ::1: not the allow-list's rejection"; }
grep -q 'association rejected assoc=[0-9]* calling=ECHOSCU peer=::1 reason="caller not in allowed_callers"' "$TP_SERVER_LOG" ||
  tp_fail "allow-list rejection of ::1 not logged"
tp_log "ok: allow-list by IPv6 address and range"
kill "$relay"; wait "$relay" 2>/dev/null || true
tp_stop_server_checked

# --- dual stack (::) with a host name, IPv4 and IPv6 ranges: an IPv4 caller arrives IPv4-mapped and
# is recorded and matched as 127.0.0.1; ::1 callers match only the IPv6 entries.
tp_start_server "$TP_TMP/data46" --dicom-bind :: --allow 'ECHOSCU@localhost' --allow 'STORESCU@127.0.0.0/8' \
  --allow 'V6SCU@::1/128'
P46=$TP_DICOM_PORT
resolved=$(sed -n 's/.*allowed caller aet=ECHOSCU host=localhost resolved="\([^"]*\)".*/\1/p' "$TP_SERVER_LOG")
[ -n "$resolved" ] || tp_fail "the host name localhost and its addresses are not logged at start-up"
tp_log "ok: localhost resolved at start-up to: $resolved"
tp_check "ECHOSCU@localhost accepted from 127.0.0.1 on a dual-stack listener" echoscu -aec TETRAPACS 127.0.0.1 "$P46"
grep -q 'association accepted assoc=[0-9]* calling=ECHOSCU peer=127.0.0.1 ' "$TP_SERVER_LOG" ||
  tp_fail "an IPv4 caller of the dual-stack listener is not recorded as 127.0.0.1"
if echoscu -aet OTHER -aec TETRAPACS 127.0.0.1 "$P46" > "$TP_TMP/echo46" 2>&1; then tp_fail "OTHER accepted"; fi
grep -q 'Calling AE Title Not Recognized' "$TP_TMP/echo46" || tp_fail "OTHER: not the allow-list's rejection"
storescu -aec TETRAPACS 127.0.0.1 "$P46" "$TP_SHARED/dicom-ts/In/1.dcm" > "$TP_TMP/store46" 2>&1 ||
  { cat "$TP_TMP/store46"; tp_fail "STORESCU@127.0.0.0/8 refused on the dual-stack listener"; }
"$TP_PY" "$TP_TMP/relay.py" "$TP_TMP/relay46.port" ::1 "$P46" &
relay=$!; TP_PIDS+=("$relay")
tp_wait_for 5 test -s "$TP_TMP/relay46.port" || tp_fail "the relay did not start"
R46=$(cat "$TP_TMP/relay46.port")
tp_check "V6SCU@::1/128 accepted from ::1" echoscu -aet V6SCU -aec TETRAPACS 127.0.0.1 "$R46"
if echoscu -aet V6SCU -aec TETRAPACS 127.0.0.1 "$P46" > "$TP_TMP/echo46b" 2>&1; then tp_fail "V6SCU accepted from 127.0.0.1"; fi
if storescu -aec TETRAPACS 127.0.0.1 "$R46" "$TP_SHARED/dicom-ts/In/2.dcm" > "$TP_TMP/store46b" 2>&1; then
  tp_fail "STORESCU from ::1 accepted (entry 127.0.0.0/8)"
fi
if ! grep -qx '::1' <(tr ' ' '\n' <<< "$resolved"); then
  if echoscu -aet ECHOSCU -aec TETRAPACS 127.0.0.1 "$R46" > "$TP_TMP/echo46c" 2>&1; then
    tp_fail "ECHOSCU@localhost accepted from ::1, which localhost does not resolve to here ($resolved)"
  fi
fi
tp_log "ok: dual stack; host name, IPv4 range and IPv6 address entries each match only their callers"
kill "$relay"; wait "$relay" 2>/dev/null || true
tp_stop_server_checked

# --- a host name that does not resolve stops the start-up, with the reason
rc=0
"$TP_BIN/tetrapacsd" --config "$TP_ROOT/deploy/tetrapacs.json" --data-dir "$TP_TMP/data-bad" --dicom-bind 127.0.0.1 \
  --dicom-port "$(tp_free_port)" --http-port "$(tp_free_port)" --http-auth none \
  --allow 'PACS@no-such-host.invalid' > "$TP_TMP/bad.log" 2>&1 || rc=$?
[ $rc != 0 ] && grep -q 'host "no-such-host.invalid" does not resolve' "$TP_TMP/bad.log" ||
  { cat "$TP_TMP/bad.log"; tp_fail "an unresolvable allowed_callers host did not stop the start (exit $rc)"; }
tp_log "ok: unresolvable host refused at start-up: $(grep -o 'allowed_callers: host[^;]*' "$TP_TMP/bad.log" | head -n1)"
tp_log "PASS ingest_slots"
