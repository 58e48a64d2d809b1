#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# api_errors: the REST API's bad input against a real tetrapacsd on loopback, with curl. The shared
# CT is pushed with `storescu -xv` to a server started with a long --stable-age-s (the series stays
# receiving: 409), then to one that makes it stable at once. Checked: malformed UID 400, unknown
# series 404, missing and unknown profile 400, bad params 400 naming the field, invalid JSON 400 with
# its position, a body over 1 MiB 413 (announced and chunked), wrong method 405 with Allow, unknown
# route 404, 409 while receiving, traversal attempts (%2e%2e, encoded slashes, a NUL) never 200 and
# never the bytes of a file outside DATA/results, bad job ids and list queries 400; and every error
# body is {"error": {"code": "...", "message": "..."}}. At the end the access_log table holds the
# requests to the job and result routes.
set -euo pipefail
. "$(dirname "$0")/../lib.sh"

CT=$TP_SHARED/ct-abdomen/dicom
UID_CT=$(tp_dcm_tag "$CT/001.dcm" 0020,000e)
[ -n "$UID_CT" ] || tp_fail "no Series Instance UID in $CT/001.dcm"

# req METHOD PATH [curl args...]: sets CODE, BODY (file $TP_TMP/body) and HEADERS ($TP_TMP/headers).
req() {
  local m=$1 p=$2; shift 2
  CODE=$(curl -sS --path-as-is -o "$TP_TMP/body" -D "$TP_TMP/headers" -w '%{http_code}' -X "$m" \
    "$@" "http://127.0.0.1:$TP_HTTP_PORT$p")
  BODY=$(cat "$TP_TMP/body")
}
header() { tr -d '\r' < "$TP_TMP/headers" | sed -n "s/^$1: //Ip" | tail -n1; }
# is_error CODE: the body is {"error": {"code": CODE, "message": <non-empty string>}}; prints the message.
is_error() {
  "$TP_PY" - "$1" "$TP_TMP/body" <<'EOF'
import json, sys
want, path = sys.argv[1], sys.argv[2]
try:
    o = json.load(open(path))
except Exception as e:
    sys.exit("body is not JSON: %s" % e)
e = o.get("error") if isinstance(o, dict) else None
if not isinstance(e, dict) or not isinstance(e.get("code"), str) or not isinstance(e.get("message"), str) \
        or not e["message"]:
    sys.exit("not an error body: %r" % o)
if want != "*" and e["code"] != want:
    sys.exit("error code %r, expected %r" % (e["code"], want))
print(e["message"])
EOF
}
# expect STATUS ERRCODE DESCRIPTION METHOD PATH [curl args...]
expect() {
  local st=$1 code=$2 d=$3; shift 3
  req "$@"
  [ "$CODE" = "$st" ] || tp_fail "$d: status $CODE, expected $st (body: ${BODY:0:300})"
  MSG=$(is_error "$code") || tp_fail "$d: $MSG"
  tp_log "ok: $d ($st $code: $MSG)"
}

DATA=$TP_TMP/data
# ---- a series still receiving (stable only after an hour) ----
tp_start_server "$DATA" --stable-age-s 3600 --workers 1 --auto-profile none
tp_check "storescu -xv pushes the CT" storescu -xv -aec TETRAPACS 127.0.0.1 "$TP_DICOM_PORT" "$CT"/*.dcm > /dev/null 2>&1
S=/api/v1/series/$UID_CT
expect 409 series_receiving "POST jobs while the series is receiving" POST "$S/jobs" \
  -H 'Content-Type: application/json' --data '{"profile": "ct-bone"}'
[ "$(tp_sql "$DATA" 'SELECT count(*) FROM jobs')" = 0 ] || tp_fail "a POST created a job for a receiving series"
req GET "$S/results"
[ "$CODE" = 200 ] || tp_fail "GET results of a receiving series: $CODE"
"$TP_PY" -c 'import json,sys; o=json.load(open(sys.argv[1])); assert o["series_state"]=="receiving" and o["profiles"]==[], o' \
  "$TP_TMP/body" || tp_fail "results of a receiving series: $BODY"
# a GET of a result asks for it: the job is queued at once and waits for the series to be stable
req GET "$S/mesh?profile=ct-bone"
[ "$CODE" = 202 ] || tp_fail "GET mesh while the series is receiving: $CODE, expected 202: $BODY"
req GET "$S/mask?profile=ct-bone"
[ "$CODE" = 202 ] || tp_fail "GET mask while the series is receiving: $CODE, expected 202: $BODY"
[ "$(tp_sql "$DATA" "SELECT count(*) || ' ' || min(state) FROM jobs")" = "1 queued" ] ||
  tp_fail "GETs while receiving: expected one queued job: $(tp_sql "$DATA" 'SELECT id, state FROM jobs')"
sleep 1.5
[ "$(tp_sql "$DATA" "SELECT state FROM jobs")" = queued ] || tp_fail "a job of a receiving series was started"
tp_log "ok: GETs while receiving queue one job, which waits"
tp_stop_server_checked

# ---- the same data, the series stable ----
tp_start_server "$DATA" --stable-age-s 1 --workers 1 --auto-profile none
stable() { [ "$(tp_sql "$DATA" "SELECT state FROM series WHERE series_uid = '$UID_CT'")" = stable ]; }
tp_check "the CT series turns stable" tp_wait_for 15 stable

# malformed UIDs, unknown series
for bad in 1.2.x 1..2 .1.2 1.2. "$(printf '1%.0s' $(seq 65))" abc; do
  expect 400 invalid_uid "malformed UID '${bad:0:20}' (mask)" GET "/api/v1/series/$bad/mask?profile=ct-bone"
done
expect 400 invalid_uid "malformed UID (POST jobs)" POST /api/v1/series/1.2.x/jobs --data '{"profile":"ct-bone"}'
expect 400 invalid_uid "malformed UID (results)" GET /api/v1/series/1.2.x/results
expect 404 unknown_series "unknown series (mesh)" GET "/api/v1/series/1.2.3.4.5/mesh?profile=ct-bone"
expect 404 unknown_series "unknown series (results)" GET /api/v1/series/1.2.3.4.5/results
expect 404 unknown_series "unknown series (POST jobs)" POST /api/v1/series/1.2.3.4.5/jobs --data '{"profile":"ct-bone"}'

# profiles and params
expect 400 missing_profile "mask without a profile" GET "$S/mask"
expect 400 missing_profile "mask with an empty profile" GET "$S/mask?profile="
expect 400 unknown_profile "unknown profile (mask)" GET "$S/mask?profile=ct-heart"
expect 400 params_required "a GET of ct-organ, which needs its seed" GET "$S/mask?profile=ct-organ"
echo "$MSG" | grep -q seed_mm || tp_fail "the params-required message does not name seed_mm: $MSG"
expect 400 unknown_profile "unknown profile (POST jobs)" POST "$S/jobs" --data '{"profile":"ct-heart"}'
expect 400 invalid_params "ct-organ without its seed" POST "$S/jobs" --data '{"profile":"ct-organ","params":{}}'
echo "$MSG" | grep -q seed_mm || tp_fail "the bad-params message does not name seed_mm: $MSG"
expect 400 invalid_params "a seed of two numbers" POST "$S/jobs" --data '{"profile":"ct-organ","params":{"seed_mm":[1,2]}}'
echo "$MSG" | grep -q 'params.seed_mm' || tp_fail "the bad-params message does not name params.seed_mm: $MSG"
expect 400 invalid_params "an unknown parameter" POST "$S/jobs" --data '{"profile":"ct-bone","params":{"colour":1}}'
echo "$MSG" | grep -q colour || tp_fail "the bad-params message does not name the field: $MSG"
expect 400 invalid_body "a body that is not an object" POST "$S/jobs" --data '[1,2]'
expect 400 invalid_body "a body without a profile" POST "$S/jobs" --data '{}'
expect 400 invalid_body "an unknown top-level field" POST "$S/jobs" --data '{"profile":"ct-bone","priority":9}'

# invalid JSON: the position
expect 400 invalid_json "invalid JSON" POST "$S/jobs" -H 'Content-Type: application/json' --data '{"profile": "ct-bone",, }'
echo "$MSG" | grep -Eq 'at byte [0-9]+' || tp_fail "the invalid-JSON message has no position: $MSG"
expect 400 invalid_json "truncated JSON" POST "$S/jobs" --data '{"profile": "ct-b'

# bodies over 1 MiB
head -c $((1024 * 1024 + 1)) /dev/zero | tr '\0' ' ' > "$TP_TMP/big.json"
expect 413 payload_too_large "a body over 1 MiB (Content-Length)" POST "$S/jobs" --data-binary @"$TP_TMP/big.json"
expect 413 payload_too_large "a chunked body over 1 MiB" POST "$S/jobs" -H 'Transfer-Encoding: chunked' \
  --data-binary @"$TP_TMP/big.json"
head -c $((1024 * 1024 - 100)) /dev/zero | tr '\0' ' ' > "$TP_TMP/almost.json"
printf '{"profile":"ct-heart"}' >> "$TP_TMP/almost.json"
expect 400 unknown_profile "a body just under 1 MiB is read" POST "$S/jobs" --data-binary @"$TP_TMP/almost.json"

# methods and routes
expect 405 method_not_allowed "DELETE on the mask" DELETE "$S/mask?profile=ct-bone"
[ "$(header Allow)" = "GET, HEAD" ] || tp_fail "Allow of the mask is '$(header Allow)'"
expect 405 method_not_allowed "GET on .../jobs" GET "$S/jobs"
[ "$(header Allow)" = "POST" ] || tp_fail "Allow of .../jobs is '$(header Allow)'"
expect 405 method_not_allowed "PUT on a job" PUT /api/v1/jobs/1
[ "$(header Allow)" = "GET, HEAD, DELETE" ] || tp_fail "Allow of a job is '$(header Allow)'"
expect 405 method_not_allowed "POST on health" POST /api/v1/health --data '{}'
expect 404 not_found "unknown route" GET /api/v1/nothing
expect 404 not_found "unknown route below a series" GET "$S/dicom"
expect 404 not_found "a trailing slash" GET "$S/results/"
expect 404 not_found "a path outside the API and the viewer" GET /nothing

# jobs: ids and queries
expect 400 invalid_id "a job id that is not a number" GET /api/v1/jobs/abc
expect 400 invalid_id "job id 0" DELETE /api/v1/jobs/0
expect 400 invalid_id "a job id of 30 digits" GET /api/v1/jobs/123456789012345678901234567890
expect 404 not_found "an unknown job" GET /api/v1/jobs/999999
expect 404 not_found "cancel of an unknown job" DELETE /api/v1/jobs/999999
expect 400 invalid_query "an unknown state" GET '/api/v1/jobs?state=sleeping'
expect 400 invalid_uid "a malformed series filter" GET '/api/v1/jobs?series=../x'
expect 400 invalid_query "limit 0" GET '/api/v1/jobs?limit=0'
expect 400 invalid_query "limit not a number" GET '/api/v1/jobs?limit=ten'
req GET "/api/v1/jobs?state=queued&series=$UID_CT&limit=5"
[ "$CODE" = 200 ] || tp_fail "a good job list query: $CODE $BODY"

# traversal: never 200, never a byte of a file outside DATA/results
echo "SECRET-OUTSIDE-RESULTS" > "$DATA/secret.txt"
mkdir -p "$DATA/results"
for p in "/api/v1/series/%2e%2e/mask?profile=ct-bone" "/api/v1/series/%2E%2E%2F%2E%2E%2Fsecret.txt/mask?profile=ct-bone" \
         "/api/v1/series/..%2f..%2fsecret.txt/mesh?profile=ct-bone" "/api/v1/series/$UID_CT%2F..%2F..%2F/mask?profile=ct-bone" \
         "/api/v1/series/../../secret.txt" "/api/v1/series/$UID_CT/mask/../../../../secret.txt?profile=ct-bone" \
         "/api/v1/series/$UID_CT%00/mask?profile=ct-bone" "/api/v1/series/$UID_CT/mask?profile=../../secret.txt" \
         "/api/v1/series/$UID_CT/mask?profile=ct-bone%2F..%2F..%2F..%2Fsecret.txt" "/api/v1/../../secret.txt" \
         "/api/v1/series/%252e%252e/mask?profile=ct-bone"; do
  req GET "$p"
  [ "$CODE" != 200 ] || tp_fail "traversal $p answered 200"
  grep -q SECRET-OUTSIDE "$TP_TMP/body" && tp_fail "traversal $p returned the file outside results/"
  MSG=$(is_error '*') || tp_fail "traversal $p: $MSG"
  tp_log "ok: traversal $p -> $CODE"
done

# the one request that creates a job (a good one) answers 202 and is not an error
req GET "$S/mesh?profile=ct-bone"
[ "$CODE" = 202 ] || tp_fail "GET mesh of a stable series without a result: $CODE $BODY"
[ -n "$(header Location)" ] && [ "$(header Retry-After)" = 5 ] || tp_fail "202 without Location or Retry-After"
tp_log "ok: GET mesh of a stable series: 202 Location $(header Location)"
JOB=$(header Location)
req DELETE "$JOB"
[ "$CODE" = 200 ] || tp_fail "cancel of the new job: $CODE $BODY"
cancelled() { req GET "$JOB"; [ "$CODE" = 200 ] && echo "$BODY" | grep -q '"state":"cancelled"'; }
tp_check "the job is cancelled" tp_wait_for 20 cancelled

# the access log: the flusher writes within a second; the stop writes the rest
tp_stop_server_checked
n=$(tp_sql "$DATA" "SELECT count(*) FROM access_log")
[ "$n" -ge 40 ] || tp_fail "access_log holds $n rows"
n413=$(tp_sql "$DATA" "SELECT count(*) FROM access_log WHERE route = 'jobs' AND status = 413")
[ "$n413" -ge 2 ] || tp_fail "access_log holds $n413 rows of 413 on the jobs route"
nmask=$(tp_sql "$DATA" "SELECT count(*) FROM access_log WHERE route = 'mesh' AND status = 202 AND series_uid = '$UID_CT' AND profile = 'ct-bone' AND requester = '127.0.0.1'")
[ "$nmask" = 2 ] || tp_fail "access_log holds $nmask rows of the 202 mesh request (one while receiving, one when stable)"
tp_log "ok: access_log holds $n rows"
tp_log "PASS api_errors"
