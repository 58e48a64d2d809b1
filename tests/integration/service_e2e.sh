#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# service_e2e: a study pushed by a PACS becomes a mask and a mesh that an HTTP client downloads.
# A real tetrapacsd on loopback (--stable-age-s 2 --workers 2 --auto-profile CT=ct-bone) receives
# from storescu -xv a 200 x 192 block of the shared CT's 20 slices (api_helpers/small_ct.sh:
# exact voxels and geometry; the spleen whole, ribs, the spine's edge and air beside the body; its
# ct-bone mesh ~14 s of CPU where the whole CT's takes ~50); the stable series queues its ct-bone
# job by itself. The same URL
# answers 202 (with the job's Location) and later 200 with the mask; the mask equals, voxel for
# voxel and in its affine, what `tetrapacs-worker segment` gives offline on the same files, and
# nibabel loads it; VTK's reader and meshio load the mesh and meshinfo finds it valid. Conditional
# and range GETs: If-None-Match and If-Modified-Since 304, a range 206 with exactly those bytes,
# a resumed download equal to the file. A seeded ct-organ job (spleen) through POST .../jobs
# succeeds; a seed in the air beside the body fails with the seed error at once (one attempt).
# A late instance makes the results stale (still served, flagged) and queues them again; after
# the recomputation they are fresh. Every result request is in the access log. A stop while a job
# runs gives it shutdown_grace_s, then queues it again without counting the attempt.
set -euo pipefail
. "$(dirname "$0")/../lib.sh"
. "$(dirname "$0")/api_helpers/small_ct.sh"
SVC="$TP_PY $TP_ROOT/tests/integration/service_helpers/svc.py"
W=$TP_BIN/tetrapacs-worker
CT=$TP_TMP/ct
tp_small_ct "$CT" 266 214 200 192 001 020 > /dev/null
DATA=$TP_TMP/data
tp_start_server "$DATA" --stable-age-s 2 --workers 2 --auto-profile CT=ct-bone --job-retry-s 1 --shutdown-grace-s 3
B=http://127.0.0.1:$TP_HTTP_PORT
tp_check "storescu -xv pushes the CT block" storescu -xv -aec TETRAPACS 127.0.0.1 "$TP_DICOM_PORT" "$CT"/*.dcm
S=$(tp_sql "$DATA" "SELECT series_uid FROM series")
tp_log "series $S"

# the same URL: 202 with a Location while the job runs, 200 with the file when it is done
tp_wait_for 20 sh -c "curl -fsS '$B/api/v1/series/$S/results' | grep -q '\"series_state\":\"stable\"'" ||
  tp_fail "the series did not become stable"
code=$(curl -sS -o "$TP_TMP/202.json" -D "$TP_TMP/202.h" -w '%{http_code}' "$B/api/v1/series/$S/mesh?profile=ct-bone")
[ "$code" = 202 ] || { cat "$TP_TMP/202.json"; tp_fail "mesh before the job is done: $code, expected 202"; }
loc=$(sed -n 's/^Location: *\([^\r]*\).*/\1/Ip' "$TP_TMP/202.h")
grep -qi '^Retry-After:' "$TP_TMP/202.h" || tp_fail "202 without Retry-After"
case "$loc" in /api/v1/jobs/[0-9]*) ;; *) tp_fail "202 without a job Location (got '$loc')";; esac
JOB=${loc##*/}
[ "$($SVC field "$TP_TMP/202.json" job.class 2>/dev/null || $SVC field "$TP_TMP/202.json" class)" = on-demand ] ||
  tp_fail "the auto job a client now waits for is not raised to on-demand"

# a seeded ct-organ job (the spleen, label 1 of the reference) and one seeded in the air (10 mm
# inside the block's top right corner: beside the patient's left flank)
seed=$("$TP_PY" "$TP_ROOT/tests/bench/seg_seed.py" "$TP_SHARED/ct-abdomen/reference/totalsegmentator.nii.gz" 1)
corner=$(tp_dcm_tag "$(ls "$CT"/*.dcm | head -n1)" 0020,0032)
air=$(echo "$corner" | awk -F'\\' '{printf "%.2f, %.2f, %.2f", $1 + 199 * 0.9765625 - 10, $2 + 10, $3}')
post() { curl -sS -o "$TP_TMP/post.json" -D "$TP_TMP/post.h" -w '%{http_code}' -X POST -H 'Content-Type: application/json' \
  -d "$1" "$B/api/v1/series/$S/jobs"; }
code=$(post "{\"profile\": \"ct-organ\", \"params\": {\"seed_mm\": [${seed}], \"mesh\": {\"edge_mm\": 0}}}")
[ "$code" = 202 ] || { cat "$TP_TMP/post.json"; tp_fail "POST ct-organ: $code"; }
ORGAN=$($SVC field "$TP_TMP/post.json" id)
code=$(post "{\"profile\": \"ct-organ\", \"params\": {\"seed_mm\": [${air}]}}")
[ "$code" = 202 ] || { cat "$TP_TMP/post.json"; tp_fail "POST ct-organ (air seed): $code"; }
AIR=$($SVC field "$TP_TMP/post.json" id)
code=$(post "{\"profile\": \"ct-organ\", \"params\": {\"seed_mm\": [${seed}], \"mesh\": {\"edge_mm\": 0}}}")
[ "$code" = 202 ] && [ "$($SVC field "$TP_TMP/post.json" id)" = "$ORGAN" ] || tp_fail "a second identical POST did not join the job"

$SVC wait-job "$B" "$AIR" failed 120 > "$TP_TMP/air.json" || tp_fail "the air-seeded job did not fail"
grep -q 'TP_ESEED' "$TP_TMP/air.json" || tp_fail "air seed: not the seed error: $(cat "$TP_TMP/air.json")"
[ "$($SVC field "$TP_TMP/air.json" attempts)" = 1 ] || tp_fail "an input error was retried: $(cat "$TP_TMP/air.json")"
tp_log "air seed: failed at once with $($SVC field "$TP_TMP/air.json" reason)"
$SVC wait-job "$B" "$ORGAN" done 300 > "$TP_TMP/organ.json" || tp_fail "the ct-organ job did not finish"
$SVC wait-job "$B" "$JOB" done 600 > "$TP_TMP/bone.json" || { tail -n 30 "$TP_SERVER_LOG"; tp_fail "the ct-bone job did not finish"; }
tp_log "ct-bone job done: attempts $($SVC field "$TP_TMP/bone.json" attempts)"

# the mask: the same as offline, nibabel loads it
code=$(curl -sS -o "$TP_TMP/mask.nii.gz" -D "$TP_TMP/mask.h" -w '%{http_code}' "$B/api/v1/series/$S/mask?profile=ct-bone")
[ "$code" = 200 ] || tp_fail "mask: $code"
grep -qi '^Content-Type: application/gzip' "$TP_TMP/mask.h" || tp_fail "mask Content-Type"
"$W" segment "$DATA"/dicom/*/"$S"/*.dcm -o "$TP_TMP/offline.nii.gz" --profile ct-bone --threads 1 > /dev/null ||
  tp_fail "offline segment"
tp_check "served mask equals the offline segment, voxel for voxel and affine" $SVC mask-equal "$TP_TMP/mask.nii.gz" "$TP_TMP/offline.nii.gz"

# the mesh: VTK, meshio, meshinfo
code=$(curl -sS -o "$TP_TMP/mesh.vtu" -D "$TP_TMP/mesh.h" -w '%{http_code}' "$B/api/v1/series/$S/mesh?profile=ct-bone")
[ "$code" = 200 ] || tp_fail "mesh: $code"
tp_check "VTK and meshio load the mesh" $SVC vtu-check "$TP_TMP/mesh.vtu"
"$W" meshinfo "$TP_TMP/mesh.vtu" > "$TP_TMP/info.json" || { cat "$TP_TMP/info.json"; tp_fail "meshinfo: invalid"; }
grep -q '"valid":true' "$TP_TMP/info.json" || tp_fail "meshinfo did not say valid"
size=$(stat -c %s "$TP_TMP/mesh.vtu")
grep -qi "^Content-Length: $size" "$TP_TMP/mesh.h" || tp_fail "Content-Length is not the file's size"

# conditional and range GETs
etag=$(sed -n 's/^ETag: *\([^\r]*\).*/\1/Ip' "$TP_TMP/mesh.h")
lastmod=$(sed -n 's/^Last-Modified: *\([^\r]*\).*/\1/Ip' "$TP_TMP/mesh.h")
[ -n "$etag" ] && [ -n "$lastmod" ] || tp_fail "no ETag or Last-Modified"
code=$(curl -sS -o /dev/null -w '%{http_code}' -H "If-None-Match: $etag" "$B/api/v1/series/$S/mesh?profile=ct-bone")
[ "$code" = 304 ] || tp_fail "If-None-Match: $code, expected 304"
code=$(curl -sS -o /dev/null -w '%{http_code}' -H "If-Modified-Since: $lastmod" "$B/api/v1/series/$S/mesh?profile=ct-bone")
[ "$code" = 304 ] || tp_fail "If-Modified-Since: $code, expected 304"
code=$(curl -sS -o "$TP_TMP/range" -w '%{http_code}' -H 'Range: bytes=100-1099' "$B/api/v1/series/$S/mesh?profile=ct-bone")
[ "$code" = 206 ] || tp_fail "Range: $code, expected 206"
cmp "$TP_TMP/range" <(tail -c +101 "$TP_TMP/mesh.vtu" | head -c 1000) || tp_fail "the range's bytes differ from the file's"
half=$((size / 2))
head -c "$half" "$TP_TMP/mesh.vtu" > "$TP_TMP/resumed.vtu"
curl -sS -C - -o "$TP_TMP/resumed.vtu" "$B/api/v1/series/$S/mesh?profile=ct-bone" || tp_fail "resumed download"
cmp "$TP_TMP/resumed.vtu" "$TP_TMP/mesh.vtu" || tp_fail "a resumed download differs from the file"
tp_log "conditional and range GETs ok (mesh $size bytes)"

# a late instance: stale, still served and flagged, queued again, fresh after the recomputation
tp_make_copies "$TP_TMP/late" 1 "$(ls "$CT"/*.dcm | head -n1)"
tp_check "a late instance of the series is stored" storescu -xv -aec TETRAPACS 127.0.0.1 "$TP_DICOM_PORT" "$TP_TMP/late/00001.dcm"
curl -fsS "$B/api/v1/series/$S/results" > "$TP_TMP/res.json"
grep -q '"state":"stale"' "$TP_TMP/res.json" || tp_fail "results not stale after a late instance: $(cat "$TP_TMP/res.json")"
code=$(curl -sS -o /dev/null -D "$TP_TMP/stale.h" -w '%{http_code}' "$B/api/v1/series/$S/mask?profile=ct-bone")
[ "$code" = 200 ] && grep -qi '^X-Tetrapacs-Stale: 1' "$TP_TMP/stale.h" || tp_fail "the stale mask is not served flagged ($code)"
$SVC wait-profile "$B" "$S" ct-organ done 300 > /dev/null || tp_fail "ct-organ not recomputed after the late instance"
# the ct-bone recomputation runs beside the ct-organ one and may end before or after it
n=$(tp_sql "$DATA" "SELECT count(*) FROM jobs WHERE state = 'done' AND profile = 'ct-organ'")
[ "$n" = 2 ] || tp_fail "expected 2 done ct-organ jobs (the POST and the recomputation), found $n"
[ "$(tp_sql "$DATA" "SELECT count(*) FROM jobs WHERE profile = 'ct-bone'")" = 2 ] ||
  tp_fail "the stale ct-bone result was not queued again: $(tp_sql "$DATA" "SELECT id, state FROM jobs WHERE profile = 'ct-bone'")"
again=$(tp_sql "$DATA" "SELECT max(id) FROM jobs WHERE profile = 'ct-bone'")
n=$(tp_sql "$DATA" "SELECT count(*) FROM jobs WHERE state = 'done'")
h=$(tp_health_field jobs | "$TP_PY" -c 'import ast,sys; print(ast.literal_eval(sys.stdin.read())["done"])')
[ "$h" -ge "$n" ] && [ "$h" -ge 3 ] || tp_fail "health does not count the $n done jobs: $(curl -s "$B/api/v1/health")"

# the access log has the result requests, with their statuses and bytes
rows=$(tp_sql "$DATA" "SELECT count(*) FROM access_log WHERE route IN ('mask', 'mesh') AND series_uid = '$S'")
[ "$rows" -ge 8 ] || { sleep 2; rows=$(tp_sql "$DATA" "SELECT count(*) FROM access_log WHERE route IN ('mask', 'mesh')"); }
[ "$rows" -ge 8 ] || tp_fail "access log: $rows result requests, expected at least 8"
[ "$(tp_sql "$DATA" "SELECT count(*) FROM access_log WHERE status = 206")" -ge 1 ] || tp_fail "no 206 in the access log"
# a stop while a ct-bone run runs: it gets the grace period, then goes back to the queue without
# its attempt counted; nothing half-written is left. The run stopped is a fresh one (~14 s of CPU,
# against the 3 s grace): the recomputation above started with the ct-organ one waited for, so
# little of it may be left; once it is done a second late instance queues the results again
tp_wait_for 300 sh -c "[ \"\$(sqlite3 -readonly '$DATA/index.sqlite' \"SELECT state FROM jobs WHERE id = $again\")\" = done ]" ||
  tp_fail "the ct-bone recomputation did not end"
tp_make_copies "$TP_TMP/late2" 1 "$(ls "$CT"/*.dcm | sed -n 2p)"
tp_check "a second late instance is stored" storescu -xv -aec TETRAPACS 127.0.0.1 "$TP_DICOM_PORT" "$TP_TMP/late2/00001.dcm"
tp_wait_for 60 sh -c "[ -n \"\$(sqlite3 -readonly '$DATA/index.sqlite' \"SELECT id FROM jobs WHERE profile = 'ct-bone' AND id > $again AND state = 'running'\")\" ]" ||
  tp_fail "the ct-bone run after the second late instance did not start"
again=$(tp_sql "$DATA" "SELECT id FROM jobs WHERE profile = 'ct-bone' AND id > $again AND state = 'running'")
tp_stop_server_checked
[ "$(tp_sql "$DATA" "SELECT state || ' ' || attempts FROM jobs WHERE id = $again")" = "queued 0" ] ||
  tp_fail "the job interrupted by the stop: $(tp_sql "$DATA" "SELECT state, attempts, reason FROM jobs WHERE id = $again")"
if ls -a "$DATA"/results/"$S"/*/ | grep -q '^\.[^.]'; then tp_fail "a temporary file was left in a result directory"; fi
[ -z "$(ls "$DATA/tmp")" ] || tp_fail "a job spec was left in tmp/"
tp_log "service end to end ok"
