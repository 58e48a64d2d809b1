#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# api_files: a stored file larger than the connection's memory pool, which tetrapacsd sends from
# a read-only mapping of the file (server/http.c), against a real server on loopback with curl.
# The instance: an MR brain slice given 4096 x 3072 16-bit pseudo-random pixels (24 MiB, pushed
# with storescu). Checked: GET byte-identical to DATA's file with its Content-Length and ETag;
# ranges that start and end off page boundaries, a suffix, an open end, the last byte; HEAD and
# 304 (no body, the 200's Content-Length); 8 downloads at once all identical; no mapping of the
# file left in the server once they are done; a slow download is sent from a mapping of the
# file; the file truncated in place during it (never done by tetrapacsd, which renames files
# into place): that download ends short (curl 18), the server keeps running and serves the other
# files, and the file restored is served whole again.
set -euo pipefail
. "$(dirname "$0")/../lib.sh"

MR=$TP_SHARED/mr-brain/dicom
[ -f "$MR/0001.dcm" ] || tp_fail "no shared MR brain at $MR"
SRC=$TP_TMP/big.dcm
cp "$MR/0001.dcm" "$SRC" && chmod u+w "$SRC"
"$TP_PY" -c 'import random, sys; random.seed(16); sys.stdout.buffer.write(random.randbytes(4096 * 3072 * 2))' > "$TP_TMP/px.raw"
newuid() { "$TP_PY" -c 'import uuid; print("2.25.%d" % uuid.uuid4().int)'; }
dcmodify -q -nb -m "(0020,000d)=$(newuid)" -m "(0020,000e)=$(newuid)" -m "(0008,0018)=$(newuid)" \
  -m "(0028,0010)=3072" -m "(0028,0011)=4096" -if "(7fe0,0010)=$TP_TMP/px.raw" "$SRC"
rm -f "$TP_TMP/px.raw"
SOP=$(tp_dcm_tag "$SRC" 0008,0018)
SMALL=$MR/0002.dcm
SOP_SMALL=$(tp_dcm_tag "$SMALL" 0008,0018)

DATA=$TP_TMP/data
tp_start_server "$DATA" --auto-profile none
A=http://127.0.0.1:$TP_HTTP_PORT/api/v1
tp_check "storescu pushes the 24 MiB instance and a small one" \
  storescu -aec TETRAPACS 127.0.0.1 "$TP_DICOM_PORT" "$SRC" "$SMALL" > /dev/null 2>&1
ROW=$(tp_sql "$DATA" "SELECT path || '|' || size || '|' || hash FROM instances WHERE sop_uid = '$SOP'")
IFS='|' read -r RPATH RSIZE RHASH <<< "$ROW"
[ -n "$RPATH" ] && [ "$RSIZE" -gt $((24 * 1024 * 1024)) ] || tp_fail "the big instance's row: $ROW"
FILE=$DATA/$RPATH
F=$A/instances/$SOP/file

# get URL [curl args...]: CODE, $TP_TMP/body, $TP_TMP/headers
get() {
  local u=$1; shift
  rm -f "$TP_TMP/body"
  CODE=$(curl -sS -g -o "$TP_TMP/body" -D "$TP_TMP/headers" -w '%{http_code}' "$@" "$u")
}
header() { tr -d '\r' < "$TP_TMP/headers" | sed -n "s/^$1: //Ip" | tail -n1; }
# part FIRST LAST: bytes FIRST..LAST (inclusive) of the stored file
part() { tail -c +$(($1 + 1)) "$FILE" | head -c $(($2 - $1 + 1)); }

get "$F"
[ "$CODE" = 200 ] || tp_fail "GET: $CODE $(head -c 200 "$TP_TMP/body")"
cmp -s "$TP_TMP/body" "$FILE" || tp_fail "the body is not DATA/$RPATH"
tp_dcm_same "$TP_TMP/body" "$SRC" || tp_fail "the body is not the dataset pushed"
[ "$(header Content-Length)" = "$RSIZE" ] && [ "$(header ETag)" = "\"$RHASH\"" ] &&
  [ "$(header Content-Type)" = application/dicom ] ||
  tp_fail "headers: Content-Length $(header Content-Length) ETag $(header ETag) Content-Type $(header Content-Type)"
tp_log "ok: GET byte-identical ($RSIZE bytes), Content-Length, ETag"

# ranges: the mapping starts at the page below the first byte; none of these is page-aligned
for r in "70001-9000000" "4097-4196" "$((RSIZE - 1))-$((RSIZE - 1))" "5000000-"; do
  first=${r%-*} last=${r#*-}
  [ -n "$last" ] || last=$((RSIZE - 1))
  get "$F" -H "Range: bytes=$r"
  [ "$CODE" = 206 ] && [ "$(header Content-Range)" = "bytes $first-$last/$RSIZE" ] ||
    tp_fail "Range $r: $CODE $(header Content-Range)"
  cmp -s "$TP_TMP/body" <(part "$first" "$last") || tp_fail "Range $r: not bytes $first-$last of the file"
done
get "$F" -H "Range: bytes=-100000"
[ "$CODE" = 206 ] && [ "$(header Content-Range)" = "bytes $((RSIZE - 100000))-$((RSIZE - 1))/$RSIZE" ] &&
  cmp -s "$TP_TMP/body" <(part $((RSIZE - 100000)) $((RSIZE - 1))) || tp_fail "Range -100000: $CODE $(header Content-Range)"
tp_log "ok: 206 for ranges off page boundaries, a suffix, an open end and the last byte"

get "$F" -I
[ "$CODE" = 200 ] && [ "$(header Content-Length)" = "$RSIZE" ] && cmp -s "$TP_TMP/body" "$TP_TMP/headers" ||
  tp_fail "HEAD: $CODE Content-Length $(header Content-Length)"
get "$F" -H "If-None-Match: \"$RHASH\""
[ "$CODE" = 304 ] && [ ! -s "$TP_TMP/body" ] || tp_fail "If-None-Match: $CODE"
tp_log "ok: HEAD and 304 without a body"

# 8 at once, then no mapping of the file left in the server
pids=()
for i in 1 2 3 4 5 6 7 8; do
  curl -sS -o "$TP_TMP/par.$i" "$F" & pids+=($!)
done
for p in "${pids[@]}"; do wait "$p" || tp_fail "a concurrent download failed"; done
for i in 1 2 3 4 5 6 7 8; do cmp -s "$TP_TMP/par.$i" "$FILE" || tp_fail "concurrent download $i differs"; done
rm -f "$TP_TMP"/par.*
ino=$(stat -c %i "$FILE")
unmapped() { ! awk -v ino="$ino" '$5 == ino' "/proc/$TP_SERVER_PID/maps" | grep -q .; }
tp_wait_for 5 unmapped || tp_fail "the server still maps the file after the downloads: $(awk -v ino="$ino" '$5 == ino' "/proc/$TP_SERVER_PID/maps")"
tp_log "ok: 8 concurrent downloads identical, no mapping left after them"

# truncated in place during a slow download (2 MB/s against 24 MiB: the socket buffers hold a
# few MB of it after 1 s, the rest is still to be read from the mapping)
cp "$FILE" "$TP_TMP/saved.dcm"
curl -sS --limit-rate 2M -o "$TP_TMP/slow" "$F" 2> "$TP_TMP/slow.err" & slow=$!
sleep 1
mapped() { awk -v ino="$ino" '$5 == ino' "/proc/$TP_SERVER_PID/maps" | grep -q .; }
mapped || tp_fail "the server does not send the file from a mapping of it"
chmod u+w "$FILE" && truncate -s 12000000 "$FILE"
rc=0
wait "$slow" || rc=$?
got=$(stat -c %s "$TP_TMP/slow")
[ "$rc" = 18 ] && [ "$got" -lt "$RSIZE" ] || tp_fail "the download of the truncated file: curl $rc with $got of $RSIZE bytes ($(cat "$TP_TMP/slow.err"))"
kill -0 "$TP_SERVER_PID" 2>/dev/null || { tail -n 20 "$TP_SERVER_LOG" >&2; tp_fail "tetrapacsd died when a file it was sending was truncated"; }
get "$A/instances/$SOP_SMALL/file"
[ "$CODE" = 200 ] && tp_dcm_same "$TP_TMP/body" "$SMALL" || tp_fail "the small file after the truncation: $CODE"
get "$F"
[ "$CODE" = 503 ] || tp_fail "the truncated file (another size than its row's): $CODE, expected 503"
cp "$TP_TMP/saved.dcm" "$FILE"
get "$F"
[ "$CODE" = 200 ] && cmp -s "$TP_TMP/body" "$FILE" || tp_fail "the restored file: $CODE"
tp_log "ok: a file truncated in place mid-download: that download short (curl 18, $got bytes), the server serves on"
