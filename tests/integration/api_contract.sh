#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# api_contract: proto/openapi.yaml is the REST API's contract, checked against the server's route
# table and a real tetrapacsd on loopback (tests/integration/api_helpers/contract.py does the checks).
#   1. The yaml is well formed (OpenAPI 3.0.x, every $ref resolves, every schema compiles, path
#      parameters declared) and its (method, path) set equals server/http.c's routes[] (a regex
#      over the C table): a route added on either side alone fails here.
#   2. The walk: the shared CT pushed with `storescu -xv`, a one-instance series whose stored file
#      is then truncated (its jobs fail at once), a ct-organ job with the spleen seed
#      (tests/bench/seg_seed.py, TotalSegmentator label 1) and mesh edge_mm 0 (a result in about
#      20 s). Every operation of the yaml is called in the situations it documents: 202 with the
#      job created or joined, 422 after a failed job, 200/206/304/416 of both files, HEAD as GET,
#      each 400 and 404, 405 on every path for every other method (Allow = the yaml's methods), 404
#      of paths that are no route, 413, 409 right after a late instance, 503 result_replaced (a
#      file not of its row's size), 500 unsafe_path (a row naming results/../index.sqlite), the
#      stale result with X-Tetrapacs-Stale. Each answer: the status the situation calls for and one
#      the yaml lists, its JSON body valid against the yaml's schema for it, the documented headers
#      present and valid, POST bodies judged alike by the request schema and the server. Every
#      documented (operation, status) must be answered once, but those contract.py's UNPROVOKED
#      names (out of memory, an unreadable job queue or index).
#   3. With tokens on (--http-auth token, tokens made with `tetrapacsd token create` in the data
#      directory): the walk sends an admin token; every operation that needs a token also answers
#      401 without one and with an unknown one, and 403 to a read token where it documents one.
set -euo pipefail
. "$(dirname "$0")/../lib.sh"

CONTRACT=("$TP_PY" "$TP_ROOT/tests/integration/api_helpers/contract.py")
YAML=$TP_ROOT/proto/openapi.yaml
HTTP_C=$TP_ROOT/server/http.c

# ---- 1. the yaml against the route table ----
"${CONTRACT[@]}" routes "$YAML" "$HTTP_C" || tp_fail "openapi.yaml and server/http.c's routes disagree"

# ---- 2. the walk ----
CT=$TP_SHARED/ct-abdomen/dicom
REF=$TP_SHARED/ct-abdomen/reference/totalsegmentator.nii.gz
UID_CT=$(tp_dcm_tag "$CT/001.dcm" 0020,000e)
[ -n "$UID_CT" ] || tp_fail "no Series Instance UID in $CT/001.dcm"
SEED=$("$TP_PY" "$TP_ROOT/tests/bench/seg_seed.py" "$REF" 1) || tp_fail "no spleen seed from $REF"
tp_log "ok: spleen seed $SEED mm (LPS)"

# a one-instance series (new series and SOP UIDs) and a late instance of the CT (new SOP UID)
cp "$CT/010.dcm" "$TP_TMP/tiny.dcm"
cp "$CT/001.dcm" "$TP_TMP/late.dcm"
chmod u+w "$TP_TMP/tiny.dcm" "$TP_TMP/late.dcm"
dcmodify -q -nb -gse -gin "$TP_TMP/tiny.dcm"
dcmodify -q -nb -gin "$TP_TMP/late.dcm"
UID_TINY=$(tp_dcm_tag "$TP_TMP/tiny.dcm" 0020,000e)

DATA=$TP_TMP/data
# with tokens, as deployed: an admin token for the walk, a read token for the 403s
mkdir -p "$DATA"
ADMIN=$("$TP_BIN/tetrapacsd" token create --role admin --name contract --data-dir "$DATA" 2> /dev/null) ||
  tp_fail "tetrapacsd token create --role admin"
READ=$("$TP_BIN/tetrapacsd" token create --role read --name contract-read --data-dir "$DATA" 2> /dev/null) ||
  tp_fail "tetrapacsd token create --role read"
tp_start_server "$DATA" --stable-age-s 1 --workers 1 --auto-profile none --http-auth token
tp_check "storescu -xv pushes the CT" storescu -xv -aec TETRAPACS 127.0.0.1 "$TP_DICOM_PORT" "$CT"/*.dcm > /dev/null 2>&1
tp_check "storescu -xv pushes the one-instance series" \
  storescu -xv -aec TETRAPACS 127.0.0.1 "$TP_DICOM_PORT" "$TP_TMP/tiny.dcm" > /dev/null 2>&1
stable() { [ "$(tp_sql "$DATA" "SELECT count(*) FROM series WHERE state = 'stable' AND series_uid IN ('$UID_CT', '$UID_TINY')")" = 2 ]; }
tp_check "both series turn stable" tp_wait_for 20 stable
# the one-instance series' stored file cut in half: its jobs fail at once (TP_EPIXEL, not retried)
F=$DATA/$(tp_sql "$DATA" "SELECT i.path FROM instances i JOIN series s ON s.pk = i.series_pk WHERE s.series_uid = '$UID_TINY'")
chmod u+w "$F" && truncate -s $(( $(stat -c %s "$F") / 2 )) "$F"

"${CONTRACT[@]}" walk "$YAML" "$HTTP_C" --base "http://127.0.0.1:$TP_HTTP_PORT" --data "$DATA" \
  --dicom-port "$TP_DICOM_PORT" --ct "$UID_CT" --tiny "$UID_TINY" --seed "$SEED" --late "$TP_TMP/late.dcm" \
  --token "$ADMIN" --read-token "$READ" ||
  { tail -n 20 "$TP_SERVER_LOG" >&2; tp_fail "the server does not answer as proto/openapi.yaml documents"; }

tp_stop_server_checked
tp_log "PASS api_contract"
