#!/usr/bin/env bash
# api_auth: the REST API's access control and access log against a real tetrapacsd on loopback
# (--http-auth token), with curl and `tetrapacsd token`. Tokens made with the CLI before the start
# and while the server runs; checked: no token 401 with WWW-Authenticate: Bearer realm="tetrapacs"
# and code unauthorized (an unknown path too: routes are not revealed), a bad, malformed or
# other-scheme token 401, the scheme in any case, a read token GET/HEAD 200 and POST/DELETE 403
# forbidden, 404/405 kept for a valid token, an admin token reaching the handlers, health open,
# /metrics open or protected by metrics_auth, a token created while running accepted and a revoked
# one refused within 2 s; `token list` shows no secret, the index files hold no secret but the
# token's SHA-256 (computed here with sha256sum); the CLI's errors and exit statuses; every request
# in access_log with its route name, series and token name; last_used_at written by the stop; rows
# older than access_log_days pruned at start-up, younger ones kept.
set -euo pipefail
. "$(dirname "$0")/../lib.sh"

DATA=$TP_TMP/data
TOKEN=("$TP_BIN/tetrapacsd" token)
mkdir -p "$DATA"
cd "$TP_TMP"   # no deploy/tetrapacs.json here: the CLI takes the defaults and the flags

# ---- tokens before the start (the CLI creates the index) ----
ADMIN=$("${TOKEN[@]}" create --role admin --name ops --data-dir "$DATA" 2> "$TP_TMP/create.err")
grep -q 'name=ops role=admin' "$TP_TMP/create.err" || tp_fail "create said: $(cat "$TP_TMP/create.err")"
READ=$("${TOKEN[@]}" create --role read --name ws --data-dir "$DATA" 2> /dev/null)
for t in "$ADMIN" "$READ"; do
  [[ $t =~ ^tp_[A-Za-z0-9_-]{43}$ ]] || tp_fail "token not tp_ + 43 base64url characters: $t"
done
[ "$ADMIN" != "$READ" ] || tp_fail "two tokens are equal"
tp_log "ok: tokens created (tp_ + 43 base64url characters)"

# CLI errors: bad usage 2, refused by the database 1
rc=0; "${TOKEN[@]}" create --role writer --data-dir "$DATA" > /dev/null 2> "$TP_TMP/e" || rc=$?
[ $rc = 2 ] && grep -q 'unknown role' "$TP_TMP/e" || tp_fail "unknown role: exit $rc: $(cat "$TP_TMP/e")"
rc=0; "${TOKEN[@]}" create --data-dir "$DATA" > /dev/null 2> "$TP_TMP/e" || rc=$?
[ $rc = 2 ] || tp_fail "create without --role: exit $rc"
rc=0; "${TOKEN[@]}" create --role read --name ws --data-dir "$DATA" > "$TP_TMP/o" 2> "$TP_TMP/e" || rc=$?
[ $rc = 1 ] && grep -q 'named "ws" exists' "$TP_TMP/e" && [ ! -s "$TP_TMP/o" ] ||
  tp_fail "duplicate name: exit $rc, stdout $(cat "$TP_TMP/o"), stderr $(cat "$TP_TMP/e")"
rc=0; "${TOKEN[@]}" revoke nobody --data-dir "$DATA" 2> "$TP_TMP/e" || rc=$?
[ $rc = 1 ] && grep -q 'no token named "nobody"' "$TP_TMP/e" || tp_fail "revoke unknown: exit $rc: $(cat "$TP_TMP/e")"
rc=0; "${TOKEN[@]}" frobnicate --data-dir "$DATA" 2> /dev/null || rc=$?
[ $rc = 2 ] || tp_fail "unknown subcommand: exit $rc"
"${TOKEN[@]}" create --help | grep -q 'token create --role read|admin' || tp_fail "token create --help"
tp_log "ok: CLI errors (unknown role 2, no role 2, duplicate name 1, unknown token 1, unknown subcommand 2)"

# access-log rows of 91 to 100 days ago (12,003: three 5,000-row batches) and one of 10 days ago:
# the start-up prunes the old ones (access_log_days 90)
NOW=$(date +%s)
sqlite3 "$DATA/index.sqlite" "INSERT INTO access_log(at, route, status) VALUES
  ($NOW - 100*86400, 'mask', 200), ($NOW - 95*86400, 'mesh', 200), ($NOW - 91*86400, 'jobs', 200),
  ($NOW - 10*86400, 'mask', 200);
  WITH RECURSIVE n(i) AS (SELECT 1 UNION ALL SELECT i + 1 FROM n WHERE i < 12000)
  INSERT INTO access_log(at, route, status) SELECT $NOW - 92*86400 - i, 'mesh', 200 FROM n"

tp_start_server "$DATA" --http-auth token --access-log-days 90
B=http://127.0.0.1:$TP_HTTP_PORT

pruned() { [ "$(tp_sql "$DATA" "SELECT count(*) FROM access_log WHERE at < $NOW - 90*86400")" = 0 ]; }
tp_check "rows older than 90 days pruned at start-up" tp_wait_for 10 pruned
[ "$(tp_sql "$DATA" "SELECT count(*) FROM access_log WHERE at BETWEEN $NOW - 11*86400 AND $NOW - 9*86400")" = 1 ] ||
  tp_fail "the 10-day-old row was pruned too"
grep -q 'access log pruned rows=12003 access_log_days=90' "$TP_SERVER_LOG" || tp_fail "no pruning line in the log"

# req METHOD PATH [curl args...]: CODE, $TP_TMP/body, $TP_TMP/headers
req() {
  local m=$1 p=$2; shift 2
  rm -f "$TP_TMP/body"
  CODE=$(curl -sS -o "$TP_TMP/body" -D "$TP_TMP/headers" -w '%{http_code}' -X "$m" "$@" "$B$p")
}
header() { tr -d '\r' < "$TP_TMP/headers" | sed -n "s/^$1: //Ip" | tail -n1; }
errcode() { "$TP_PY" -c 'import json,sys; print(json.load(open(sys.argv[1]))["error"]["code"])' "$TP_TMP/body"; }
# expect STATUS DESCRIPTION METHOD PATH [curl args...]
expect() {
  local st=$1 d=$2; shift 2
  req "$@"
  [ "$CODE" = "$st" ] || tp_fail "$d: status $CODE, expected $st: $(cat "$TP_TMP/body" 2>/dev/null)"
  tp_log "ok: $d ($CODE)"
}
# unauthorized DESCRIPTION WWW-AUTHENTICATE METHOD PATH [curl args...]
unauthorized() {
  local d=$1 www=$2; shift 2
  expect 401 "$d" "$@"
  [ "$(errcode)" = unauthorized ] || tp_fail "$d: error code $(errcode)"
  [ "$(header WWW-Authenticate)" = "$www" ] || tp_fail "$d: WWW-Authenticate: $(header WWW-Authenticate)"
}
R=(-H "Authorization: Bearer $READ")
A=(-H "Authorization: Bearer $ADMIN")
S=/api/v1/series/1.2.826.0.1.3680043.10.1001.99.1
REALM='Bearer realm="tetrapacs"'
INVALID='Bearer realm="tetrapacs", error="invalid_token"'

# ---- no token, bad tokens ----
expect 200 "health without a token" GET /api/v1/health
expect 200 "health with the admin token (named in the access log)" GET /api/v1/health "${A[@]}"
expect 200 "health with an unknown token (open all the same)" GET /api/v1/health -H "Authorization: Bearer tp_x"
expect 405 "POST health without a token: the open path's 405" POST /api/v1/health
unauthorized "jobs without a token" "$REALM" GET /api/v1/jobs
unauthorized "a mask without a token" "$REALM" GET "$S/mask?profile=ct-bone"
unauthorized "POST jobs without a token" "$REALM" POST "$S/jobs" --data '{"profile": "ct-bone"}'
unauthorized "an unknown path without a token (not 404)" "$REALM" GET /api/v1/no-such-route
unauthorized "an unknown API version without a token" "$REALM" GET /api/v2/health
expect 404 "an unknown path outside /api/ without a token (no API route revealed)" GET /favicon.ico
unauthorized "another method on a known path without a token (not 405)" "$REALM" PUT /api/v1/jobs
unauthorized "an unknown token" "$INVALID" GET /api/v1/jobs -H "Authorization: Bearer tp_${READ:4}x"
unauthorized "a token one character short" "$INVALID" GET /api/v1/jobs -H "Authorization: Bearer ${READ%?}"
unauthorized "Bearer without a token" "$INVALID" GET /api/v1/jobs -H "Authorization: Bearer"
unauthorized "Bearer and two words" "$INVALID" GET /api/v1/jobs -H "Authorization: Bearer $READ $READ"
unauthorized "the token under Basic" "$INVALID" GET /api/v1/jobs -H "Authorization: Basic $READ"
unauthorized "the token without a scheme" "$INVALID" GET /api/v1/jobs -H "Authorization: $READ"
unauthorized "an over-long header" "$INVALID" GET /api/v1/jobs -H "Authorization: Bearer $(printf 'a%.0s' $(seq 600))"

# ---- the read token ----
expect 200 "read token: GET jobs" GET /api/v1/jobs "${R[@]}"
expect 200 "read token, scheme in lower case" GET /api/v1/jobs -H "Authorization: bearer $READ"
rm -f "$TP_TMP/body"
CODE=$(curl -sS -I -o /dev/null -w '%{http_code}' "${R[@]}" "$B/api/v1/jobs")
[ "$CODE" = 200 ] || tp_fail "read token: HEAD jobs: $CODE"
expect 404 "read token: an unknown series' mask (the handler answers)" GET "$S/mask?profile=ct-bone" "${R[@]}"
expect 403 "read token: POST jobs" POST "$S/jobs" "${R[@]}" --data '{"profile": "ct-bone"}'
[ "$(errcode)" = forbidden ] || tp_fail "POST with a read token: code $(errcode)"
expect 403 "read token: DELETE a job" DELETE /api/v1/jobs/1 "${R[@]}"
expect 404 "read token: an unknown path stays 404" GET /api/v1/no-such-route "${R[@]}"
expect 405 "read token: another method stays 405" PUT /api/v1/jobs "${R[@]}"
[ "$(header Allow)" = "GET, HEAD" ] || tp_fail "405 Allow: $(header Allow)"

# ---- the admin token reaches the handlers of POST and DELETE ----
expect 404 "admin token: POST jobs of an unknown series (the handler's unknown_series)" POST "$S/jobs" "${A[@]}" \
  -H 'Content-Type: application/json' --data '{"profile": "ct-bone"}'
[ "$(errcode)" = unknown_series ] || tp_fail "admin POST: code $(errcode)"
expect 404 "admin token: DELETE an unknown job (the handler's not_found)" DELETE /api/v1/jobs/999 "${A[@]}"
expect 200 "admin token: GET jobs" GET /api/v1/jobs "${A[@]}"

# ---- /metrics: open by default (metrics_auth none) ----
expect 200 "metrics without a token (metrics_auth none)" GET /api/v1/metrics

# ---- a token created while the server runs works within 2 s; a revoked one stops within 2 s ----
LATE=$("${TOKEN[@]}" create --role read --name late --data-dir "$DATA" 2> /dev/null)
ok_late() { [ "$(curl -s -o /dev/null -w '%{http_code}' -H "Authorization: Bearer $LATE" "$B/api/v1/jobs")" = 200 ]; }
tp_check "a token created while running is accepted within 2 s" tp_wait_for 2 ok_late
"${TOKEN[@]}" revoke ws --data-dir "$DATA" 2> "$TP_TMP/e" || tp_fail "revoke ws: $(cat "$TP_TMP/e")"
T0=$(date +%s.%N)
refused() { [ "$(curl -s -o /dev/null -w '%{http_code}' "${R[@]}" "$B/api/v1/jobs")" = 401 ]; }
tp_check "the revoked token is refused within 2 s" tp_wait_for 2 refused
tp_log "ok: revoked token refused $(echo "$(date +%s.%N) - $T0" | bc) s after token revoke returned"
unauthorized "the revoked token" "$INVALID" GET /api/v1/jobs "${R[@]}"
expect 200 "the admin token still works" GET /api/v1/jobs "${A[@]}"
rc=0; "${TOKEN[@]}" revoke 2 --data-dir "$DATA" 2> "$TP_TMP/e" || rc=$?
[ $rc = 0 ] && grep -q 'already revoked' "$TP_TMP/e" || tp_fail "revoke by id of a revoked token: exit $rc: $(cat "$TP_TMP/e")"

# ---- the access log: every request, with its route name and token name ----
sleep 1.5  # the flusher writes every second
q() { tp_sql "$DATA" "$1"; }
[ "$(q "SELECT count(*) FROM access_log WHERE route = 'jobs' AND token_name = 'ws' AND status = 200")" -ge 2 ] ||
  tp_fail "no 200 rows of ws on jobs: $(q 'SELECT route, token_name, status FROM access_log')"
[ "$(q "SELECT count(*) FROM access_log WHERE route = 'jobs' AND token_name = 'ws' AND status = 403")" = 2 ] ||
  tp_fail "the two 403 of ws not logged with its name"
[ "$(q "SELECT count(*) FROM access_log WHERE route = 'jobs' AND token_name = 'ops' AND status = 404")" -ge 2 ] ||
  tp_fail "the admin's 404s not logged with its name"
[ "$(q "SELECT count(*) FROM access_log WHERE route = 'mask' AND token_name = 'ws' AND status = 404 AND series_uid = '${S##*/}' AND profile = 'ct-bone'")" = 1 ] ||
  tp_fail "the mask row lacks its series, profile or token: $(q "SELECT * FROM access_log WHERE route = 'mask'")"
[ "$(q "SELECT count(*) FROM access_log WHERE route = 'unknown' AND token_name = '' AND status = 401")" -ge 1 ] ||
  tp_fail "the unknown path's 401 not logged as route unknown"
[ "$(q "SELECT count(*) FROM access_log WHERE route = 'unknown' AND token_name = 'ws' AND status = 404")" = 1 ] ||
  tp_fail "the unknown path's 404 with a token not logged"
[ "$(q "SELECT count(*) FROM access_log WHERE route = 'health' AND requester = '127.0.0.1' AND bytes > 0")" -ge 1 ] ||
  tp_fail "health requests not logged"
[ "$(q "SELECT count(*) FROM access_log WHERE route = 'health' AND token_name = 'ops'")" = 1 ] ||
  tp_fail "the health request with the admin token not logged with its name"
[ "$(q "SELECT count(*) FROM access_log WHERE route = 'jobs' AND token_name = '' AND status = 401 AND latency_ms >= 0")" -ge 8 ] ||
  tp_fail "the refused requests on jobs not logged"
tp_log "ok: access_log: every request with route, series, profile, token name, status"

tp_stop_server_checked

# ---- secrets: not listed, not in the index files; the SHA-256 is ----
"${TOKEN[@]}" list --data-dir "$DATA" > "$TP_TMP/list"
for t in "$ADMIN" "$READ" "$LATE"; do
  ! grep -qF "${t:3}" "$TP_TMP/list" || tp_fail "token list shows a secret"
  for f in "$DATA"/index.sqlite*; do ! grep -qaF "${t:3}" "$f" || tp_fail "a secret is in $f"; done
  h=$(printf '%s' "$t" | sha256sum | cut -d' ' -f1)
  [ "$(q "SELECT count(*) FROM tokens WHERE hash = '$h'")" = 1 ] || tp_fail "the token's SHA-256 is not stored"
done
awk '$2 == "ops" && $3 == "admin" && $5 != "-" && $6 == "-"' "$TP_TMP/list" | grep -q . ||
  tp_fail "list: ops without last_used or revoked: $(cat "$TP_TMP/list")"
awk '$2 == "ws" && $3 == "read" && $6 != "-"' "$TP_TMP/list" | grep -q . || tp_fail "list: ws not revoked: $(cat "$TP_TMP/list")"
tp_log "ok: token list (no secrets, last_used written at stop, revocation), only hashes in the index"

# ---- metrics_auth token: /metrics needs a read token ----
tp_start_server "$DATA" --http-auth token --metrics-auth token
B=http://127.0.0.1:$TP_HTTP_PORT
unauthorized "metrics without a token (metrics_auth token)" "$REALM" GET /api/v1/metrics
expect 200 "metrics with a read token" GET /api/v1/metrics -H "Authorization: Bearer $LATE"
expect 200 "health stays open" GET /api/v1/health
tp_stop_server_checked

# ---- http_auth none: every route open ----
tp_start_server "$DATA" --http-auth none
B=http://127.0.0.1:$TP_HTTP_PORT
expect 200 "http_auth none: jobs without a token" GET /api/v1/jobs
expect 404 "http_auth none: an unknown path 404" GET /api/v1/no-such-route
tp_stop_server_checked
tp_log "PASS api_auth"
