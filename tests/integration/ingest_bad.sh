#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# ingest_bad: bad input gets a clear answer and loses nothing. On ONE association (tp_send), the
# published files with empty UIDs, empty Study/Series UIDs, a path-traversal Series UID, a Rows value
# larger than the pixel data, and a dataset whose SOP Instance differs from the C-STORE command are
# each refused with their status and an ErrorComment (a SOP Class differing from the command too, and
# a made-up SOP Class is refused at negotiation); nothing of them is stored anywhere (no row, no
# file, nothing outside the data directory); a good file sent after them on the same association is
# stored. Then duplicates: identical -> Success, nothing changes; different content -> the first is
# kept (logged); the same 20 instances from 4 associations at once -> one row each; with
# --duplicates replace -> replaced.
set -euo pipefail
. "$(dirname "$0")/../lib.sh"

[ -x "$TP_SEND" ] || tp_fail "$TP_SEND not built"
# The data dir sits deep in $TP_TMP so that a traversal of ../../../../ from dicom/<study>/ would land
# inside $TP_TMP (at a/b/tmp/pwned), where the test can look, as well as /tmp/pwned for a shallower one.
DATA=$TP_TMP/a/b/c/data
CT=$TP_SHARED/ct-abdomen
MRB=$TP_SHARED/mr-brain/bad-input
CT_CLASS=1.2.840.10008.5.1.4.1.1.2
touch "$TP_TMP/marker"
pwned_before=$(ls -ld /tmp/pwned /tmp/tmp/pwned 2>/dev/null || true)
tp_start_server "$DATA"
P=$TP_DICOM_PORT

out=$TP_TMP/bad.out
"$TP_SEND" 127.0.0.1 "$P" \
  --sop-class $CT_CLASS --sop-inst 1.2.826.0.1.3680043.10.1001.1.2.8001 "$CT/bad-input/published-empty-uids-1.dcm" \
  --sop-class $CT_CLASS --sop-inst 1.2.826.0.1.3680043.10.1001.1.2.8002 "$CT/bad-input/published-empty-uids-2.dcm" \
  "$CT/bad-input/no-study-series-uid.dcm" \
  "$CT/bad-input/traversal-uid.dcm" \
  "$MRB/rows-mismatch.dcm" \
  --sop-inst 1.2.826.0.1.3680043.10.1001.1.2.8003 "$CT/dicom/002.dcm" \
  --sop-class 1.2.840.10008.5.1.4.1.1.4 "$CT/dicom/003.dcm" \
  --sop-class 1.2.826.0.1.3680043.10.9999.1 "$CT/dicom/004.dcm" \
  "$CT/dicom/001.dcm" > "$out" || { cat "$out"; tp_fail "tp_send: association did not run to its end (exit $?)"; }
cat "$out"

expect() { # FILE STATUS: the line for FILE has STATUS, and a non-empty comment when not Success
  local line
  line=$(grep -F "$1 STATUS=" "$out" | tail -n1)
  [ -n "$line" ] || tp_fail "no answer for $1"
  [[ "$line" == *"STATUS=$2 "* ]] || tp_fail "$1: expected STATUS=$2, got: $line"
  if [ "$2" != 0x0000 ]; then
    [[ "$line" =~ COMMENT=.+ ]] || tp_fail "$1: refused without an ErrorComment: $line"
  fi
  tp_log "ok: $(basename "$1") -> $2 ${line#*COMMENT=}"
}
expect "$CT/bad-input/published-empty-uids-1.dcm" 0xC000
expect "$CT/bad-input/published-empty-uids-2.dcm" 0xC000
expect "$CT/bad-input/no-study-series-uid.dcm" 0xC000
expect "$CT/bad-input/traversal-uid.dcm" 0xC000
expect "$MRB/rows-mismatch.dcm" 0xA900
expect "$CT/dicom/002.dcm" 0xA900
expect "$CT/dicom/003.dcm" 0xA900
grep -qF "$CT/dicom/004.dcm STATUS=NONE ERROR=presentation context not accepted" "$out" ||
  tp_fail "a made-up SOP Class was accepted as a presentation context"
tp_log "ok: 004.dcm under a made-up SOP Class: presentation context refused"
expect "$CT/dicom/001.dcm" 0x0000

# Nothing of the refused ones is stored: one row (001), one file, nothing outside DATA.
# (002, 003 and 004 were sent under a wrong command or context: none of them may be stored either.)
good_sop=$(tp_dcm_tag "$CT/dicom/001.dcm" 0008,0018)
[ "$(tp_sql "$DATA" 'SELECT group_concat(sop_uid) FROM instances')" = "$good_sop" ] ||
  tp_fail "index holds more than the good instance: $(tp_sql "$DATA" 'SELECT group_concat(sop_uid) FROM instances')"
[ "$(tp_sql "$DATA" "SELECT count(*) FROM series WHERE series_uid LIKE '%pwned%' OR series_uid = ''")" = 0 ] ||
  tp_fail "a series row was made for a refused instance"
[ "$(tp_sql "$DATA" 'SELECT count(*) FROM studies')" = 1 ] || tp_fail "a study row was made for a refused instance"
n=$(find "$DATA/dicom" -type f | wc -l)
[ "$n" = 1 ] || { find "$DATA/dicom" -type f; tp_fail "$n files under dicom/, expected 1"; }
found=$(find "$TP_TMP" -path "$DATA" -prune -o \( -name '*pwned*' -o -name '*.dcm' -newer "$TP_TMP/marker" \) -print)
[ -z "$found" ] || tp_fail "files written outside the data directory: $found"
[ "$(ls -ld /tmp/pwned /tmp/tmp/pwned 2>/dev/null || true)" = "$pwned_before" ] || tp_fail "/tmp/pwned was created or changed"
tp_check "store consistent, tmp/ empty" tp_check_store "$DATA"
tp_check "the server is still up after the refusals" curl -fsS -o /dev/null "http://127.0.0.1:$TP_HTTP_PORT/api/v1/health"

# Duplicates. Identical resend: Success, row and file unchanged.
row_q="SELECT pk, path, size, hash, received_at FROM instances WHERE sop_uid = '$good_sop'"
row0=$(tp_sql "$DATA" "$row_q")
file0=$DATA/$(tp_sql "$DATA" "SELECT path FROM instances WHERE sop_uid = '$good_sop'")
ino0=$(stat -c '%i %Y %s' "$file0")
"$TP_SEND" 127.0.0.1 "$P" "$CT/dicom/001.dcm" > "$out" || tp_fail "tp_send (identical duplicate) failed"
expect "$CT/dicom/001.dcm" 0x0000
[ "$(tp_sql "$DATA" "$row_q")" = "$row0" ] || tp_fail "identical duplicate changed the row: $(tp_sql "$DATA" "$row_q") was $row0"
[ "$(stat -c '%i %Y %s' "$file0")" = "$ino0" ] || tp_fail "identical duplicate rewrote the file"
tp_log "ok: identical duplicate -> Success, nothing changed"

# Different content under the same SOP Instance UID: the first is kept, and it is logged.
mod=$TP_TMP/modified.dcm
cp "$CT/dicom/001.dcm" "$mod" && chmod u+w "$mod"
dcmodify -q -nb -m "(0010,0010)=Changed^Patient" -m "(0008,103e)=modified copy" "$mod"
tp_dcm_same "$CT/dicom/001.dcm" "$mod" && tp_fail "dcmodify did not change the copy"
"$TP_SEND" 127.0.0.1 "$P" "$mod" > "$out" || tp_fail "tp_send (different duplicate) failed"
expect "$mod" 0x0000
[ "$(tp_sql "$DATA" "$row_q")" = "$row0" ] || tp_fail "duplicates=keep: the row changed: $(tp_sql "$DATA" "$row_q")"
tp_dcm_same "$CT/dicom/001.dcm" "$file0" || tp_fail "duplicates=keep: the stored file is no longer the first"
grep -i duplicate "$TP_SERVER_LOG" | grep -qF "$good_sop" || tp_fail "duplicates=keep: no log line names the duplicate $good_sop"
tp_log "ok: different duplicate -> Success, first kept, logged"

# The same 20 instances from 4 associations at once: every one answered Success, one row each.
pids=()
for i in 1 2 3 4; do "$TP_SEND" -aet "RACE$i" 127.0.0.1 "$P" "$CT"/dicom/*.dcm > "$TP_TMP/race.$i" & pids+=($!); done
for p in "${pids[@]}"; do wait "$p" || tp_fail "a racing association failed: $(cat "$TP_TMP"/race.*)"; done
n_ok=$(cat "$TP_TMP"/race.* | grep -c 'STATUS=0x0000 ' || true)
[ "$n_ok" = 80 ] || { cat "$TP_TMP"/race.*; tp_fail "$n_ok of 80 racing stores answered Success"; }
[ "$(tp_sql "$DATA" 'SELECT count(*) FROM instances')" = 20 ] || tp_fail "racing duplicates: not exactly 20 rows"
[ "$(tp_sql "$DATA" "$row_q")" = "$row0" ] || tp_fail "racing duplicates changed the first instance's row"
tp_check "store consistent after racing duplicates" tp_check_store "$DATA"
tp_stop_server_checked

# With --duplicates replace, the different content replaces the first.
tp_start_server "$DATA" --duplicates replace
P=$TP_DICOM_PORT
"$TP_SEND" 127.0.0.1 "$P" "$mod" > "$out" || tp_fail "tp_send (replace) failed"
expect "$mod" 0x0000
row1=$(tp_sql "$DATA" "SELECT count(*), hash FROM instances WHERE sop_uid = '$good_sop'")
file1=$DATA/$(tp_sql "$DATA" "SELECT path FROM instances WHERE sop_uid = '$good_sop'")
tp_dcm_same "$mod" "$file1" || tp_fail "duplicates=replace: the stored file is not the new content"
[ "$row1" = "1|$(xxhsum -H2 "$file1" | cut -d' ' -f1)" ] || tp_fail "duplicates=replace: row is '$row1'"
[ "$(tp_sql "$DATA" 'SELECT count(*) FROM instances')" = 20 ] || tp_fail "duplicates=replace: the row count changed"
tp_check "store consistent after replace" tp_check_store "$DATA"
tp_stop_server_checked
tp_log "PASS ingest_bad"
