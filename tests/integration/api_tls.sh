#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# api_tls: HTTPS and IPv6 on a real tetrapacsd over loopback.
#   HTTPS: a throwaway CA and a server certificate (EC P-256, SAN 127.0.0.1, ::1, localhost) made
#   with openssl in the test's directory; curl --cacert gets /health; without the CA curl refuses
#   the certificate (so the check is real); plain HTTP to the HTTPS port gets no HTTP answer; TLS
#   1.2 and 1.3 are accepted and TLS 1.1 refused (openssl s_client offering only 1.1 at
#   SECLEVEL=0, which the same client completes with 1.2: the refusal is the server's); a block
#   of the shared CT (api_helpers/small_ct.sh: slices 006-015, 200 x 192 about the spleen; the
#   job ~8 s of CPU where the whole CT's takes ~15) pushed with storescu, a ct-organ job (spleen
#   seed, mesh edge_mm 0) posted over HTTPS, and its mask and mesh downloaded over HTTPS equal DATA/results' files byte for byte, a Range too (MHD
#   reads the descriptor itself under TLS: no sendfile). Start-up with a missing key file, a
#   missing certificate, a file that is not PEM, a key file without a key, and another
#   certificate's key fails, each naming the file and the cause.
#   IPv6: --http-bind ::1 answers curl -g http://[::1]:PORT and not 127.0.0.1; --http-bind ::
#   answers both (dual stack).
set -euo pipefail
. "$(dirname "$0")/../lib.sh"
. "$(dirname "$0")/api_helpers/small_ct.sh"

CT=$TP_TMP/ct
UID_CT=$(tp_small_ct "$CT" 266 214 200 192 006 015)
PKI=$TP_TMP/pki
mkdir -p "$PKI"

# ---- a throwaway CA and a server certificate ----
tp_check "openssl makes a CA" openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes \
  -keyout "$PKI/ca.key" -out "$PKI/ca.pem" -days 2 -subj /CN=tetrapacs-test-ca 2>/dev/null
openssl req -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -keyout "$PKI/server.key" \
  -out "$PKI/server.csr" -subj /CN=localhost 2>/dev/null
printf 'subjectAltName=DNS:localhost,IP:127.0.0.1,IP:::1\nbasicConstraints=CA:FALSE\nextendedKeyUsage=serverAuth\n' \
  > "$PKI/ext.cnf"
tp_check "openssl signs the server certificate" openssl x509 -req -in "$PKI/server.csr" -CA "$PKI/ca.pem" \
  -CAkey "$PKI/ca.key" -CAcreateserial -out "$PKI/server.pem" -days 2 -extfile "$PKI/ext.cnf" 2>/dev/null
openssl req -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -keyout "$PKI/other.key" \
  -out /dev/null -subj /CN=other 2>/dev/null

# start_tls DATA [flags...]: tetrapacsd with HTTPS on fresh ports; waits for /health over HTTPS.
start_tls() {
  local data=$1; shift
  TP_SCHEME=https TP_HEALTH_CURL="--cacert $PKI/ca.pem" tp_start_server "$data" \
    --http-tls-cert "$PKI/server.pem" --http-tls-key "$PKI/server.key" "$@"
}

DATA=$TP_TMP/data
start_tls "$DATA" --stable-age-s 2 --workers 1
B=https://127.0.0.1:$TP_HTTP_PORT
C=(curl -sS --cacert "$PKI/ca.pem")

# ---- the TLS side ----
H=$("${C[@]}" "$B/api/v1/health")
[ "$(echo "$H" | "$TP_PY" -c 'import json,sys; print(json.load(sys.stdin)["status"])')" = ok ] || tp_fail "health over HTTPS: $H"
tp_log "ok: health over HTTPS with the test CA"
H6=$("${C[@]}" "https://localhost:$TP_HTTP_PORT/api/v1/health" --resolve "localhost:$TP_HTTP_PORT:127.0.0.1")
[ -n "$H6" ] || tp_fail "health by the certificate's DNS name"
rc=0; curl -sS -o /dev/null "$B/api/v1/health" 2> "$TP_TMP/noca.err" || rc=$?
[ "$rc" = 60 ] || tp_fail "curl without the CA: exit $rc (want 60, certificate not verified): $(cat "$TP_TMP/noca.err")"
tp_log "ok: without the CA the certificate is refused (curl exit 60)"
rc=0; code=$(curl -sS -m 10 -o /dev/null -w '%{http_code}' "http://127.0.0.1:$TP_HTTP_PORT/api/v1/health" 2>/dev/null) || rc=$?
[ "$rc" != 0 ] && [ "$code" = 000 ] || tp_fail "plain HTTP to the HTTPS port answered: exit $rc, status $code"
tp_log "ok: plain HTTP to the HTTPS port gets no answer (curl exit $rc)"
for v in 1.2 1.3; do
  code=$("${C[@]}" -o /dev/null -w '%{http_code} %{ssl_verify_result}' --tlsv$v --tls-max $v "$B/api/v1/health")
  [ "$code" = "200 0" ] || tp_fail "TLS $v: $code"
done
tp_log "ok: TLS 1.2 and TLS 1.3 accepted"
rc=0; curl -sS -o /dev/null --cacert "$PKI/ca.pem" --tlsv1 --tls-max 1.1 --ciphers 'DEFAULT@SECLEVEL=0' "$B/api/v1/health" \
  2> "$TP_TMP/tls11.err" || rc=$?
[ "$rc" != 0 ] || tp_fail "curl --tls-max 1.1 got an answer"
# the same client, once allowed 1.1 by its own policy: the server must be the one that refuses
s_client() { openssl s_client -connect "127.0.0.1:$TP_HTTP_PORT" -CAfile "$PKI/ca.pem" -cipher 'DEFAULT@SECLEVEL=0' "$@" \
  < /dev/null > "$TP_TMP/s_client.out" 2>&1; }
s_client -tls1_2 || tp_fail "openssl s_client -tls1_2 at SECLEVEL=0 failed: $(tail -n 5 "$TP_TMP/s_client.out")"
grep -q 'Protocol *: TLSv1.2' "$TP_TMP/s_client.out" || tp_fail "s_client -tls1_2: no TLSv1.2 session"
rc=0; s_client -tls1_1 || rc=$?
[ "$rc" != 0 ] || tp_fail "openssl s_client -tls1_1 completed a handshake: $(grep Protocol "$TP_TMP/s_client.out")"
# GnuTLS closes the connection on a ClientHello of 1.1 at most: no session, no cipher
grep -q 'Cipher is (NONE)' "$TP_TMP/s_client.out" ||
  tp_fail "s_client -tls1_1 failed, but a cipher was agreed: $(grep -i 'cipher' "$TP_TMP/s_client.out")"
tp_log "ok: TLS 1.1 refused by the server (curl exit $rc; s_client: $(grep -o 'error:[^:]*:[^:]*:[^:]*:[^:]*' "$TP_TMP/s_client.out" | head -n1))"

# ---- a file over HTTPS ----
tp_check "storescu -xv pushes the CT block" storescu -xv -aec TETRAPACS 127.0.0.1 "$TP_DICOM_PORT" "$CT"/*.dcm > /dev/null 2>&1
stable() { [ "$(tp_sql "$DATA" "SELECT state FROM series WHERE series_uid = '$UID_CT'")" = stable ]; }
tp_check "the series turns stable" tp_wait_for 20 stable
S=/api/v1/series/$UID_CT
BODY='{"profile": "ct-organ", "params": {"seed_mm": [57.13, -104.50, -784.50], "mesh": {"edge_mm": 0}}}'
code=$("${C[@]}" -o "$TP_TMP/post" -w '%{http_code}' -X POST -H 'Content-Type: application/json' -d "$BODY" "$B$S/jobs")
[ "$code" = 202 ] || tp_fail "POST the job over HTTPS: $code $(cat "$TP_TMP/post")"
JOB=$("$TP_PY" -c 'import json,sys; print(json.load(open(sys.argv[1]))["id"])' "$TP_TMP/post")
state() { "${C[@]}" "$B/api/v1/jobs/$JOB" | "$TP_PY" -c 'import json,sys; print(json.load(sys.stdin)["state"])'; }
for _ in $(seq 1000); do st=$(state); [ "$st" = done ] || [ "$st" = failed ] && break; sleep 0.2; done
[ "$st" = done ] || tp_fail "the job over HTTPS ended $st: $("${C[@]}" "$B/api/v1/jobs/$JOB")"
for kind in mask mesh; do
  code=$("${C[@]}" -o "$TP_TMP/$kind" -w '%{http_code}' "$B$S/$kind?profile=ct-organ")
  [ "$code" = 200 ] || tp_fail "GET $kind over HTTPS: $code"
  F=$(ls "$DATA/results/$UID_CT/ct-organ/"$kind.* | head -n1)
  cmp "$TP_TMP/$kind" "$F" || tp_fail "the $kind served over HTTPS differs from $F"
  SIZE=$(stat -c %s "$F")
  [ "$SIZE" -gt 3000 ] || tp_fail "the $kind ($SIZE bytes) is too small for the range 1000-2999"
  code=$("${C[@]}" -o "$TP_TMP/$kind.part" -w '%{http_code}' -H 'Range: bytes=1000-2999' "$B$S/$kind?profile=ct-organ")
  [ "$code" = 206 ] || tp_fail "Range over HTTPS: $code"
  cmp "$TP_TMP/$kind.part" <(tail -c +1001 "$F" | head -c 2000) || tp_fail "the $kind's range over HTTPS has other bytes"
  tp_log "ok: $kind over HTTPS ($SIZE bytes, and bytes 1000-2999) equal to $F"
done
tp_stop_server

# ---- start-up refusals, each naming its cause ----
refuses() { # WANT flags...: tetrapacsd must exit non-zero at once, its stderr containing WANT
  local want=$1; shift
  local rc=0
  timeout 20 "$TP_BIN/tetrapacsd" --config "$TP_ROOT/deploy/tetrapacs.json" --data-dir "$TP_TMP/refuse" \
    --dicom-bind 127.0.0.1 --http-bind 127.0.0.1 --dicom-port "$(tp_free_port)" --http-port "$(tp_free_port)" \
    --http-auth none --auto-profile none "$@" > "$TP_TMP/refuse.log" 2>&1 || rc=$?
  [ "$rc" != 0 ] && [ "$rc" != 124 ] || tp_fail "tetrapacsd $* started (exit $rc)"
  grep -qF -- "$want" "$TP_TMP/refuse.log" || tp_fail "tetrapacsd $*: the message does not name '$want': $(cat "$TP_TMP/refuse.log")"
  tp_log "ok: refused: $(grep -F -- "$want" "$TP_TMP/refuse.log" | head -n1)"
}
mkdir -p "$TP_TMP/refuse"
refuses "$PKI/missing.key" --http-tls-cert "$PKI/server.pem" --http-tls-key "$PKI/missing.key"
refuses "$PKI/missing.pem" --http-tls-cert "$PKI/missing.pem" --http-tls-key "$PKI/server.key"
cp "$PKI/server.key" "$PKI/locked.key"; chmod 000 "$PKI/locked.key"
if [ "$(id -u)" != 0 ]; then refuses "$PKI/locked.key" --http-tls-cert "$PKI/server.pem" --http-tls-key "$PKI/locked.key"; fi
refuses "$PKI/ext.cnf is not a PEM file" --http-tls-cert "$PKI/ext.cnf" --http-tls-key "$PKI/server.key"
refuses "$PKI/other.key is not the key of the certificate in $PKI/server.pem" --http-tls-cert "$PKI/server.pem" \
  --http-tls-key "$PKI/other.key"
refuses "no private key in $PKI/ca.pem" --http-tls-cert "$PKI/server.pem" --http-tls-key "$PKI/ca.pem"
refuses "http_tls_key" --http-tls-cert "$PKI/server.pem"

# ---- IPv6 ----
start_v6() { # BIND: plain HTTP on BIND; waits for [::1]
  TP_DICOM_PORT=$(tp_free_port)
  TP_HTTP_PORT=$(tp_free_port)
  TP_SERVER_LOG=$TP_TMP/server.v6.$TP_HTTP_PORT.log
  "$TP_BIN/tetrapacsd" --config "$TP_ROOT/deploy/tetrapacs.json" --data-dir "$TP_TMP/data6" \
    --dicom-bind 127.0.0.1 --http-bind "$1" --dicom-port "$TP_DICOM_PORT" --http-port "$TP_HTTP_PORT" \
    --http-auth none --auto-profile none > "$TP_SERVER_LOG" 2>&1 &
  TP_SERVER_PID=$!
  TP_PIDS+=("$TP_SERVER_PID")
  for _ in $(seq 1 300); do
    curl -fsS -g "http://[::1]:$TP_HTTP_PORT/api/v1/health" > /dev/null 2>&1 && return 0
    kill -0 "$TP_SERVER_PID" 2>/dev/null || { cat "$TP_SERVER_LOG" >&2; tp_fail "tetrapacsd --http-bind $1 exited"; }
    sleep 0.1
  done
  tp_fail "tetrapacsd --http-bind $1 did not answer on [::1] within 30 s"
}
mkdir -p "$TP_TMP/data6"
start_v6 ::1
H=$(curl -fsS -g "http://[::1]:$TP_HTTP_PORT/api/v1/health")
echo "$H" | grep -q '"status":"ok"' || tp_fail "health on [::1]: $H"
rc=0; curl -fsS -m 5 -o /dev/null "http://127.0.0.1:$TP_HTTP_PORT/api/v1/health" 2>/dev/null || rc=$?
[ "$rc" != 0 ] || tp_fail "--http-bind ::1 answered on 127.0.0.1"
tp_log "ok: --http-bind ::1: health on http://[::1]:$TP_HTTP_PORT, nothing on 127.0.0.1"
tp_stop_server
start_v6 ::
code4=$(curl -sS -o /dev/null -w '%{http_code}' "http://127.0.0.1:$TP_HTTP_PORT/api/v1/health")
code6=$(curl -sS -g -o /dev/null -w '%{http_code}' "http://[::1]:$TP_HTTP_PORT/api/v1/health")
[ "$code4" = 200 ] && [ "$code6" = 200 ] || tp_fail "--http-bind :: (dual stack): 127.0.0.1 $code4, [::1] $code6"
tp_log "ok: --http-bind :: answers on 127.0.0.1 and [::1]"
tp_stop_server
tp_log "api_tls: all checks passed"
