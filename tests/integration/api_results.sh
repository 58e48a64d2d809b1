#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# api_results: a result asked for over HTTP and downloaded, against a real tetrapacsd and worker on
# loopback with curl. A 128 x 128 x 3 block of the shared CT (slices 009-011 about the spine, cut
# by api_helpers/small_ct.sh: the real worker's whole ct-bone job on a small real series, about
# 3 s of CPU instead of 50) is pushed with `storescu -xv`; GET .../mask?profile=ct-bone
# answers 202 with the job's Location (the request creates it), the same URL later 200 with the
# file, sent whole with Content-Length, ETag (the result row's hash, which is the file's XXH3-128),
# Last-Modified, Content-Disposition, Accept-Ranges; the bytes are DATA/results' file. Then:
# If-None-Match (exact, weak, list, *) and If-Modified-Since 304; Range a-b, a-, -n 206 with the
# right bytes and Content-Range; several ranges 200; unsatisfiable 416 with bytes */size; If-Range
# with the tag 206, with another tag 200; HEAD; a resumed download (curl -C -) equal to the file;
# the mesh (application/vnd.vtk.vtu); GET .../results done with both files; a late instance marks the
# result stale and it is still served, flagged X-Tetrapacs-Stale: 1.
set -euo pipefail
. "$(dirname "$0")/../lib.sh"

. "$(dirname "$0")/api_helpers/small_ct.sh"
CT=$TP_TMP/ct
UID_CT=$(tp_small_ct "$CT" 192 280 128 128 009 011)
DATA=$TP_TMP/data
tp_start_server "$DATA" --stable-age-s 2 --workers 1 --auto-profile none
B=http://127.0.0.1:$TP_HTTP_PORT
S=/api/v1/series/$UID_CT

# get PATH [curl args...]: CODE, $TP_TMP/body, $TP_TMP/headers
get() {
  local p=$1; shift
  rm -f "$TP_TMP/body"   # curl writes no file for an empty body
  CODE=$(curl -sS -o "$TP_TMP/body" -D "$TP_TMP/headers" -w '%{http_code}' "$@" "$B$p")
}
header() { tr -d '\r' < "$TP_TMP/headers" | sed -n "s/^$1: //Ip" | tail -n1; }
json() { "$TP_PY" -c 'import json,sys; o=json.load(open(sys.argv[1])); print(eval(sys.argv[2]))' "$TP_TMP/body" "$1"; }

tp_check "storescu -xv pushes the CT" storescu -xv -aec TETRAPACS 127.0.0.1 "$TP_DICOM_PORT" "$CT"/*.dcm > /dev/null 2>&1
stable() { [ "$(tp_sql "$DATA" "SELECT state FROM series WHERE series_uid = '$UID_CT'")" = stable ]; }
tp_check "the series turns stable" tp_wait_for 20 stable

# ---- 202 then 200 for the same URL ----
get "$S/mask?profile=ct-bone"
[ "$CODE" = 202 ] || tp_fail "first GET of the mask: $CODE $(cat "$TP_TMP/body")"
JOB=$(header Location)
[ "$(header Retry-After)" = 5 ] || tp_fail "202 without Retry-After: 5"
[ "$(json 'o["state"] in ("queued","running") and o["class"]=="on-demand" and o["joined"]==False')" = True ] ||
  tp_fail "202 body: $(cat "$TP_TMP/body")"
get "$S/mesh?profile=ct-bone"
[ "$CODE" = 202 ] && [ "$(header Location)" = "$JOB" ] || tp_fail "GET mesh while the job runs: $CODE, Location $(header Location) (not $JOB)"
[ "$(json 'o["joined"]')" = True ] || tp_fail "the mesh request did not join the job"
tp_log "ok: 202, job $JOB created once"
done_() { get "$JOB"; [ "$(json 'o["state"]')" = done ]; }
failed_() { get "$JOB"; [ "$(json 'o["state"]')" = failed ]; }
for _ in $(seq 1500); do done_ && break; failed_ && tp_fail "the job failed: $(cat "$TP_TMP/body")"; sleep 0.2; done
done_ || tp_fail "the job is not done after 300 s: $(cat "$TP_TMP/body")"
[ "$(json 'o["progress"]["fraction"] == 1')" = True ] || tp_fail "a done job's fraction is not 1"
tp_log "ok: job done"

get "$S/mask?profile=ct-bone"
[ "$CODE" = 200 ] || tp_fail "GET of the mask after the job: $CODE"
FILE=$DATA/results/$UID_CT/ct-bone/mask.nii.gz
[ -f "$FILE" ] || tp_fail "no $FILE"
cmp -s "$TP_TMP/body" "$FILE" || tp_fail "the mask served differs from $FILE"
SIZE=$(stat -c %s "$FILE")
HASH=$("$TP_PY" -c 'import sys, xxhash; print(xxhash.xxh3_128_hexdigest(open(sys.argv[1], "rb").read()))' "$FILE")
ETAG=$(header ETag)
LM=$(header Last-Modified)
[ "$ETAG" = "\"$HASH\"" ] || tp_fail "ETag $ETAG, the file's XXH3-128 is $HASH"
[ "$(header Content-Length)" = "$SIZE" ] || tp_fail "Content-Length $(header Content-Length), size $SIZE"
[ "$(header Content-Type)" = application/gzip ] || tp_fail "Content-Type $(header Content-Type)"
[ "$(header Accept-Ranges)" = bytes ] || tp_fail "Accept-Ranges $(header Accept-Ranges)"
[ "$(header Content-Disposition)" = "attachment; filename=\"${UID_CT}_ct-bone_mask.nii.gz\"" ] ||
  tp_fail "Content-Disposition $(header Content-Disposition)"
echo "$LM" | grep -Eq '^(Mon|Tue|Wed|Thu|Fri|Sat|Sun), [0-9]{2} [A-Z][a-z]{2} [0-9]{4} [0-9]{2}:[0-9]{2}:[0-9]{2} GMT$' ||
  tp_fail "Last-Modified '$LM' is not an IMF-fixdate"
"$TP_PY" -c 'import gzip,sys; d=gzip.open(sys.argv[1]).read(348); assert int.from_bytes(d[:4],"little")==348' "$TP_TMP/body" ||
  tp_fail "the mask is not a gzip'd NIfTI-1"
tp_log "ok: 200 mask $SIZE bytes, ETag $ETAG, Last-Modified $LM"

# ---- conditional ----
for inm in "$ETAG" "W/$ETAG" "\"other\", $ETAG" '*'; do
  get "$S/mask?profile=ct-bone" -H "If-None-Match: $inm"
  [ "$CODE" = 304 ] || tp_fail "If-None-Match: $inm gave $CODE"
  [ ! -s "$TP_TMP/body" ] || tp_fail "304 with a body"
  [ "$(header ETag)" = "$ETAG" ] || tp_fail "304 without the ETag"
done
get "$S/mask?profile=ct-bone" -H 'If-None-Match: "other"'
[ "$CODE" = 200 ] || tp_fail "a non-matching If-None-Match gave $CODE"
get "$S/mask?profile=ct-bone" -H "If-Modified-Since: $LM"
[ "$CODE" = 304 ] || tp_fail "If-Modified-Since: Last-Modified gave $CODE"
get "$S/mask?profile=ct-bone" -H "If-Modified-Since: Thu, 01 Jan 1970 00:00:00 GMT"
[ "$CODE" = 200 ] || tp_fail "If-Modified-Since 1970 gave $CODE"
LATER=$("$TP_PY" -c 'import sys, email.utils as u; print(u.formatdate(u.parsedate_to_datetime(sys.argv[1]).timestamp() + 3600, usegmt=True))' "$LM")
get "$S/mask?profile=ct-bone" -H "If-Modified-Since: $LATER"
[ "$CODE" = 304 ] || tp_fail "If-Modified-Since an hour after Last-Modified gave $CODE"
get "$S/mask?profile=ct-bone" -H "If-Modified-Since: not a date"
[ "$CODE" = 200 ] || tp_fail "an If-Modified-Since that is no date gave $CODE"
tp_log "ok: If-None-Match and If-Modified-Since 304"

# ---- ranges ----
slice() { "$TP_PY" -c 'import sys; d=open(sys.argv[1],"rb").read(); a,b=int(sys.argv[2]),int(sys.argv[3]); sys.stdout.buffer.write(d[a:b+1])' "$FILE" "$1" "$2"; }
check_range() { # RANGE FIRST LAST
  get "$S/mask?profile=ct-bone" -H "Range: $1"
  [ "$CODE" = 206 ] || tp_fail "Range: $1 gave $CODE"
  [ "$(header Content-Range)" = "bytes $2-$3/$SIZE" ] || tp_fail "Range: $1: Content-Range $(header Content-Range)"
  [ "$(header Content-Length)" = $(($3 - $2 + 1)) ] || tp_fail "Range: $1: Content-Length $(header Content-Length)"
  slice "$2" "$3" | cmp -s - "$TP_TMP/body" || tp_fail "Range: $1: wrong bytes"
}
check_range "bytes=0-99" 0 99
check_range "bytes=100-" 100 $((SIZE - 1))
check_range "bytes=-500" $((SIZE - 500)) $((SIZE - 1))
check_range "bytes=$((SIZE - 1))-$((SIZE + 1000))" $((SIZE - 1)) $((SIZE - 1))
check_range "bytes=-$((SIZE * 2))" 0 $((SIZE - 1))
get "$S/mask?profile=ct-bone" -H "Range: bytes=0-9,20-29"
[ "$CODE" = 200 ] && [ "$(stat -c %s "$TP_TMP/body")" = "$SIZE" ] || tp_fail "several ranges gave $CODE"
get "$S/mask?profile=ct-bone" -H "Range: bytes=$SIZE-"
[ "$CODE" = 416 ] && [ "$(header Content-Range)" = "bytes */$SIZE" ] || tp_fail "an unsatisfiable range gave $CODE $(header Content-Range)"
get "$S/mask?profile=ct-bone" -H "Range: bytes=0-9" -H "If-Range: $ETAG"
[ "$CODE" = 206 ] || tp_fail "If-Range with the ETag gave $CODE"
get "$S/mask?profile=ct-bone" -H "Range: bytes=0-9" -H 'If-Range: "older"'
[ "$CODE" = 200 ] && [ "$(stat -c %s "$TP_TMP/body")" = "$SIZE" ] || tp_fail "If-Range with another tag gave $CODE"
get "$S/mask?profile=ct-bone" -H "Range: bytes=0-9" -H "If-Range: $LM"
[ "$CODE" = 206 ] || tp_fail "If-Range with Last-Modified gave $CODE"
# a download cut short and resumed (curl -C -): the same bytes
head -c $((SIZE / 3)) "$FILE" > "$TP_TMP/resumed"
curl -sS -C - -o "$TP_TMP/resumed" "$B$S/mask?profile=ct-bone"
cmp -s "$TP_TMP/resumed" "$FILE" || tp_fail "the resumed download differs"
CODE=$(curl -sS -I -o /dev/null -w '%{http_code}' "$B$S/mask?profile=ct-bone")
[ "$CODE" = 200 ] || tp_fail "HEAD gave $CODE"
tp_log "ok: ranges 206/416/200, If-Range, resume, HEAD"

# ---- the mesh, the results ----
get "$S/mesh?profile=ct-bone"
[ "$CODE" = 200 ] || tp_fail "GET mesh: $CODE"
[ "$(header Content-Type)" = application/vnd.vtk.vtu ] || tp_fail "mesh Content-Type $(header Content-Type)"
cmp -s "$TP_TMP/body" "$DATA/results/$UID_CT/ct-bone/mesh.vtu" || tp_fail "the mesh served differs from the file"
grep -q '<VTKFile type="UnstructuredGrid"' "$TP_TMP/body" || tp_fail "the mesh is not a VTU"
get "$S/results"
[ "$CODE" = 200 ] || tp_fail "GET results: $CODE"
[ "$(json '[p["state"] for p in o["profiles"]]')" = "['done']" ] || tp_fail "results: $(cat "$TP_TMP/body")"
[ "$(json 'sorted(f["kind"] for f in o["profiles"][0]["result"]["files"])')" = "['mask', 'mesh', 'report', 'volume']" ] ||
  tp_fail "result files: $(cat "$TP_TMP/body")"
[ "$(json '[f["hash"] for f in o["profiles"][0]["result"]["files"] if f["kind"]=="mask"][0]')" = "$HASH" ] ||
  tp_fail "the mask's hash in results is not the file's"
tp_log "ok: mesh 200, results done with mask, mesh and report"

# ---- a late instance: stale, still served and flagged ----
late=$TP_TMP/late.dcm
cp "$CT/009.dcm" "$late" && chmod u+w "$late" && dcmodify -q -nb -gin "$late"
tp_check "the late instance is stored" storescu -xv -aec TETRAPACS 127.0.0.1 "$TP_DICOM_PORT" "$late" > /dev/null 2>&1
stale() { get "$S/results"; [ "$(json 'o["profiles"][0]["state"]')" = stale ]; }
tp_check "the result turns stale" tp_wait_for 20 stale
get "$S/mask?profile=ct-bone"
[ "$CODE" = 200 ] || tp_fail "GET of a stale mask: $CODE"
[ "$(header X-Tetrapacs-Stale)" = 1 ] || tp_fail "a stale mask without X-Tetrapacs-Stale: 1"
tp_log "ok: stale result served with X-Tetrapacs-Stale: 1"

tp_stop_server_checked
n=$(tp_sql "$DATA" "SELECT count(*) FROM access_log WHERE route = 'mask' AND status = 206 AND bytes = 100")
[ "$n" -ge 1 ] || tp_fail "no access_log row of the 100-byte range"
tp_log "PASS api_results"
