#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# ingest_tls: DICOM over TLS (dicom_tls_port, DCMTK's dcmtls with OpenSSL) with DCMTK's own TLS
# clients. A throwaway CA, a server certificate, a client certificate signed by the CA and a
# self-signed "rogue" one are made with openssl in the test's directory. Without dicom_tls_ca:
# storescu +tls stores the CT (every instance indexed and equal to what was sent), a client
# without a certificate is served, a plain client on the TLS port fails and is logged, the plain
# port keeps working, the called AE title is checked, the allow-list applies, a silent TLS connection
# is closed after the request timer. With dicom_tls_ca: the CA-signed client stores; a client without
# a certificate and one with the rogue certificate are refused in the handshake, nothing stored; the
# client certificate's subject is logged with the association; the per-peer limit applies on the
# TLS port. A key that does not match the certificate, or a missing certificate file, stops the
# start-up with the reason. TLS 1.2 and 1.3 are spoken, TLS 1.1 refused.
set -euo pipefail
. "$(dirname "$0")/../lib.sh"

CT=("$TP_SHARED"/ct-abdomen/dicom/*.dcm)
PKI=$TP_TMP/pki
mkdir -p "$PKI"
(
  cd "$PKI"
  openssl req -x509 -newkey rsa:2048 -nodes -keyout ca.key -out ca.pem -days 2 -subj "/CN=tp-test-ca"
  for who in server client; do
    openssl req -newkey rsa:2048 -nodes -keyout $who.key -out $who.csr -subj "/CN=tp-test-$who"
    openssl x509 -req -in $who.csr -CA ca.pem -CAkey ca.key -CAcreateserial -out $who.pem -days 2
  done
  openssl req -x509 -newkey rsa:2048 -nodes -keyout rogue.key -out rogue.pem -days 2 -subj "/CN=rogue"
) > "$TP_TMP/openssl.log" 2>&1 || { cat "$TP_TMP/openssl.log"; tp_fail "openssl could not make the test certificates"; }
# the clients check the server's certificate against the CA (+cf)
CLIENT=(+tls "$PKI/client.key" "$PKI/client.pem" +cf "$PKI/ca.pem")
ANON=(+tla +cf "$PKI/ca.pem")
ROGUE=(+tls "$PKI/rogue.key" "$PKI/rogue.pem" +cf "$PKI/ca.pem")
n_rows() { tp_sql "$1" 'SELECT count(*) FROM instances'; }

# --- TLS without client certificates required
TLS_PORT=$(tp_free_port)
DATA=$TP_TMP/data
tp_start_server "$DATA" --dicom-tls-port "$TLS_PORT" --dicom-tls-cert "$PKI/server.pem" --dicom-tls-key "$PKI/server.key" \
  --association-request-timeout-s 2 --allow 'STORESCU@127.0.0.1' --allow 'ECHOSCU@127.0.0.1'
grep -q "tls_port=$TLS_PORT tls_client_cert=none" "$TP_SERVER_LOG" || tp_fail "the TLS listener is not logged"
log=$TP_TMP/store.log
storescu -v -xv "${CLIENT[@]}" -aec TETRAPACS 127.0.0.1 "$TLS_PORT" "${CT[@]}" > "$log" 2>&1 ||
  { tail -n 20 "$log"; tp_fail "storescu +tls failed"; }
[ "$(n_rows "$DATA")" = ${#CT[@]} ] || tp_fail "storescu +tls: $(n_rows "$DATA") of ${#CT[@]} instances indexed"
n_acked=$(tp_check_acked "$DATA" "$log")
[ "$n_acked" = ${#CT[@]} ] || tp_fail "only $n_acked of ${#CT[@]} acknowledged over TLS"
grep -q 'association accepted assoc=[0-9]* calling=STORESCU peer=127.0.0.1 tls=1 ' "$TP_SERVER_LOG" ||
  tp_fail "the TLS association is not logged as such"
tp_log "ok: storescu +tls stored ${#CT[@]} instances, each equal to what was sent"
tp_check "echoscu +tla (no client certificate) is served when dicom_tls_ca is empty" \
  echoscu "${ANON[@]}" -aec TETRAPACS 127.0.0.1 "$TLS_PORT"
if echoscu -aec TETRAPACS 127.0.0.1 "$TLS_PORT" > "$TP_TMP/plain-on-tls" 2>&1; then tp_fail "a plain client was served on the TLS port"; fi
tp_wait_for 3 grep -q 'tls=1 reason="TLS handshake failed' "$TP_SERVER_LOG" || tp_fail "the plain client on the TLS port is not logged"
tp_check "the plain port still serves plain clients" echoscu -aec TETRAPACS 127.0.0.1 "$TP_DICOM_PORT"
# non-downgrading: TLS 1.2 and 1.3 are spoken, TLS 1.1 is refused (the client allows it: SECLEVEL=0)
for v in tls1_2 tls1_3; do
  openssl s_client -connect "127.0.0.1:$TLS_PORT" -$v -CAfile "$PKI/ca.pem" < /dev/null > "$TP_TMP/s_client.$v" 2>&1 || true
  grep -q "^New, ${v/tls1_/TLSv1.}, Cipher is" "$TP_TMP/s_client.$v" && grep -q 'Verify return code: 0 (ok)' "$TP_TMP/s_client.$v" ||
    { cat "$TP_TMP/s_client.$v"; tp_fail "the TLS port does not speak ${v/tls1_/TLS 1.} with the configured certificate"; }
done
openssl s_client -connect "127.0.0.1:$TLS_PORT" -tls1_1 -cipher 'DEFAULT@SECLEVEL=0' < /dev/null > "$TP_TMP/s_client.tls1_1" 2>&1 || true
if grep -q '^New, TLSv1' "$TP_TMP/s_client.tls1_1"; then tp_fail "the TLS port accepted TLS 1.1"; fi
grep -q 'alert protocol version' "$TP_TMP/s_client.tls1_1" || { cat "$TP_TMP/s_client.tls1_1"; tp_fail "TLS 1.1: not refused with a protocol version alert"; }
tp_log "ok: TLS 1.2 and 1.3 spoken, TLS 1.1 refused"
# the same association checks as the plain port
if echoscu "${CLIENT[@]}" -aec WRONGAE 127.0.0.1 "$TLS_PORT" > "$TP_TMP/wrongae" 2>&1; then tp_fail "WRONGAE accepted over TLS"; fi
grep -q 'Called AE Title Not Recognized' "$TP_TMP/wrongae" || { cat "$TP_TMP/wrongae"; tp_fail "WRONGAE over TLS: not the called AE rejection"; }
if echoscu "${CLIENT[@]}" -aet OTHER -aec TETRAPACS 127.0.0.1 "$TLS_PORT" > "$TP_TMP/other" 2>&1; then tp_fail "OTHER accepted over TLS"; fi
grep -q 'Calling AE Title Not Recognized' "$TP_TMP/other" || { cat "$TP_TMP/other"; tp_fail "OTHER over TLS: not the allow-list rejection"; }
tp_log "ok: called AE title and allow-list checked on the TLS port"
# a TLS connection that never says hello is closed after the request timer (2 s)
"$TP_PY" - "$TLS_PORT" <<'EOF' || tp_fail "a silent connection to the TLS port was not closed within 2-4 s"
import socket, sys, time
s = socket.create_connection(("127.0.0.1", int(sys.argv[1])), timeout=10)
t = time.time()
try:
    s.recv(1)
except OSError:
    pass
d = time.time() - t
print("silent TLS connection closed after %.2f s" % d)
sys.exit(0 if 1.5 <= d <= 4 else 1)
EOF
tp_check "store consistent after the TLS pushes" tp_check_store "$DATA"
tp_stop_server_checked

# --- client certificates required and verified against dicom_tls_ca
TLS_PORT=$(tp_free_port)
DATA=$TP_TMP/data-ca
tp_start_server "$DATA" --dicom-tls-port "$TLS_PORT" --dicom-tls-cert "$PKI/server.pem" --dicom-tls-key "$PKI/server.key" \
  --dicom-tls-ca "$PKI/ca.pem" --max-associations-per-peer 1
grep -q "tls_port=$TLS_PORT tls_client_cert=required" "$TP_SERVER_LOG" || tp_fail "the TLS listener's client check is not logged"
storescu -xv "${CLIENT[@]}" -aec TETRAPACS 127.0.0.1 "$TLS_PORT" "${CT[@]:0:5}" > "$TP_TMP/store-ca" 2>&1 ||
  { tail -n 20 "$TP_TMP/store-ca"; tp_fail "storescu +tls with the CA-signed certificate failed"; }
[ "$(n_rows "$DATA")" = 5 ] || tp_fail "CA-signed client: $(n_rows "$DATA") of 5 instances indexed"
grep -q 'association accepted assoc=[0-9]* calling=STORESCU peer=127.0.0.1 tls=1 cert="CN=tp-test-client" ' "$TP_SERVER_LOG" ||
  tp_fail "the client certificate's subject is not logged with the association"
tp_log "ok: the CA-signed client stored 5 instances"
if storescu -xv "${ANON[@]}" -aec TETRAPACS 127.0.0.1 "$TLS_PORT" "${CT[@]:5:1}" > "$TP_TMP/store-anon" 2>&1; then
  tp_fail "a client without a certificate stored with dicom_tls_ca set"
fi
tp_wait_for 3 grep -q 'reason="TLS handshake failed: .*did not return a certificate' "$TP_SERVER_LOG" ||
  tp_fail "the client without a certificate is not refused in the handshake with the reason"
if storescu -xv "${ROGUE[@]}" -aec TETRAPACS 127.0.0.1 "$TLS_PORT" "${CT[@]:6:1}" > "$TP_TMP/store-rogue" 2>&1; then
  tp_fail "a client with a self-signed certificate stored with dicom_tls_ca set"
fi
tp_wait_for 3 grep -q 'reason="TLS handshake failed: .*certificate verify failed' "$TP_SERVER_LOG" ||
  tp_fail "the rogue certificate is not refused in the handshake with the reason"
[ "$(n_rows "$DATA")" = 5 ] || tp_fail "a refused TLS client stored something"
tp_log "ok: no certificate and a certificate outside the CA refused in the handshake"
# the per-peer limit (1) on the TLS port: one silent TCP connection holds 127.0.0.1's slot
"$TP_PY" - "$TLS_PORT" > "$TP_TMP/hold.out" <<'EOF' &
import socket, sys, time
s = socket.create_connection(("127.0.0.1", int(sys.argv[1])))
print("opened", flush=True)
time.sleep(4)
EOF
hold=$!; TP_PIDS+=("$hold")
tp_wait_for 5 grep -q opened "$TP_TMP/hold.out" || tp_fail "cannot open the holding connection"
sleep 0.2
if echoscu "${CLIENT[@]}" -aec TETRAPACS 127.0.0.1 "$TLS_PORT" > "$TP_TMP/echo-limit" 2>&1; then tp_fail "the per-peer limit did not apply on the TLS port"; fi
grep -q 'Rejected Transient' "$TP_TMP/echo-limit" && grep -q 'Local Limit Exceeded' "$TP_TMP/echo-limit" ||
  { cat "$TP_TMP/echo-limit"; tp_fail "TLS caller beyond the per-peer limit: not rejected transient, local limit exceeded"; }
tp_log "ok: per-peer limit on the TLS port: $(grep -i 'reason' "$TP_TMP/echo-limit" | head -n1)"
kill "$hold" 2>/dev/null || true
tp_check "store consistent" tp_check_store "$DATA"
tp_stop_server_checked

# --- start-up refusals: a key that is not the certificate's; a certificate file that is missing
for bad in "--dicom-tls-cert $PKI/server.pem --dicom-tls-key $PKI/rogue.key:does not match" \
           "--dicom-tls-cert $PKI/missing.pem --dicom-tls-key $PKI/server.key:dicom_tls_cert: cannot load"; do
  flags=${bad%%:*} want=${bad#*:}
  rc=0
  # shellcheck disable=SC2086
  "$TP_BIN/tetrapacsd" --config "$TP_ROOT/deploy/tetrapacs.json" --data-dir "$TP_TMP/data-bad" --dicom-bind 127.0.0.1 \
    --dicom-port "$(tp_free_port)" --http-port "$(tp_free_port)" --http-auth none --dicom-tls-port "$(tp_free_port)" $flags \
    > "$TP_TMP/bad.log" 2>&1 || rc=$?
  [ $rc != 0 ] && grep -q "$want" "$TP_TMP/bad.log" || { cat "$TP_TMP/bad.log"; tp_fail "start-up with $flags: exit $rc, no \"$want\""; }
  tp_log "ok: refused at start-up: $(grep -o "dicom_tls_[a-z]*[^\"]*" "$TP_TMP/bad.log" | head -n1)"
done
tp_log "PASS ingest_tls"
