#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# ingest_fsyncfail: a disk that reports a write-back error. tetrapacsd runs with the fsyncfail
# fault injector (tests/preload/fsyncfail.c, LD_PRELOAD): while a rule is set, fsync/fdatasync of
# the matching descriptor fail with EIO. For each of the three flushes a new instance waits for
# (its file, its series directory, the index's WAL flush), one instance is sent while that flush
# fails: it must be refused with a 0xA7xx status and an ErrorComment, leave no row and no file, the
# injector must have fired (so the refusal is the flush's), and the association and the server go
# on. After a failed file or directory fsync, or a failed sync of a new WAL header inside SQLite's
# COMMIT (rolled back by SQLite), the same instance sent again once the rule is gone is stored
# (Success, indexed, the stored dataset equal to the one sent). After a failed WAL flush by the
# index's syncer threads the index takes no writes until a restart (committed frames may be lost,
# and later commits would be chained after them): health answers 503 with status "error" and
# why, the next instance is refused too although the disk is back; after a restart (which runs
# recovery: no clean-stop marker) both are stored. A replacement (duplicates=replace) whose WAL
# flush fails keeps both files, and recovery keeps the one its row names. At the end the data
# directory is consistent (every file has its row and the reverse, tmp/ empty), also after a
# restart of the server.
set -euo pipefail
. "$(dirname "$0")/../lib.sh"

[ -x "$TP_SEND" ] || tp_fail "$TP_SEND not built"
SHIM=$TP_TOOLS/fsyncfail.so
[ -f "$SHIM" ] || tp_fail "$SHIM not built"
CTL=$TP_TMP/fault.rule
export TP_FAULT_CTL=$CTL
# an ASan build wants its runtime first in the library list; the injector comes before it
[ -z "${TP_SANITIZE:-}" ] || export ASAN_OPTIONS="${ASAN_OPTIONS:-}${ASAN_OPTIONS:+:}verify_asan_link_order=0"

tp_make_copies "$TP_TMP/load" 8 "$TP_SHARED"/ct-abdomen/dicom/*.dcm
files=("$TP_TMP"/load/*.dcm)
DATA=$TP_TMP/data
LD_PRELOAD=$SHIM tp_start_server "$DATA"

# send FILE OUT: one association, one instance; prints its STATUS line.
send() { "$TP_SEND" 127.0.0.1 "$TP_DICOM_PORT" "$1" > "$2" || { cat "$2" >&2; tp_fail "tp_send: the association did not run to its end"; }; }

# stored_ok FILE: FILE was answered Success (in $TP_TMP/ok.out), is indexed and its stored copy
# holds the dataset that was sent.
stored_ok() {
  local f=$1 sop path
  grep -q "^$f STATUS=0x0000 " "$TP_TMP/ok.out" || { cat "$TP_TMP/ok.out" >&2; tp_fail "$f: not answered Success"; }
  sop=$(tp_dcm_tag "$f" 0008,0018)
  path=$(tp_sql "$DATA" "SELECT path FROM instances WHERE sop_uid = '$sop'")
  [ -n "$path" ] || tp_fail "$f: Success but not indexed"
  tp_dcm_same "$f" "$DATA/$path" || tp_fail "$f: the stored copy differs from what was sent"
}

# A first instance makes the study and series directories (their creation fsyncs the parents,
# which the directory rule below must not hit).
send "${files[0]}" "$TP_TMP/ok.out"
stored_ok "${files[0]}"
series=$(tp_dcm_tag "${files[0]}" 0020,000e)

# refused LABEL FILE COMMENT_RE: FILE was refused (in $TP_TMP/fail.out) with 0xA7xx and a comment
# matching COMMENT_RE, and left no row and no file.
refused() {
  local label=$1 f=$2 re=$3 sop line
  sop=$(tp_dcm_tag "$f" 0008,0018)
  line=$(grep "^$f " "$TP_TMP/fail.out" | cut -d' ' -f2-)
  [[ "$line" =~ ^STATUS=0xA7[0-9A-F][0-9A-F]\ COMMENT=(.+)$ ]] ||
    tp_fail "$label: expected a 0xA7xx refusal with a comment, got '$line'"
  [[ "${BASH_REMATCH[1]}" =~ $re ]] || tp_fail "$label: comment '${BASH_REMATCH[1]}' does not say why ($re)"
  [ "$(tp_sql "$DATA" "SELECT count(*) FROM instances WHERE sop_uid = '$sop'")" = 0 ] ||
    tp_fail "$label: refused, but indexed"
  [ -z "$(find "$DATA/dicom" -name "$sop*")" ] || tp_fail "$label: refused, but a file of it is left"
  tp_check "$label: consistent after the refusal" tp_check_store "$DATA"
  tp_log "$label: refused ($line)"
}

# fault_case RULE LABEL FILE COMMENT_RE [sticky]: FILE sent while RULE holds is refused, the
# injector fired; unless sticky, FILE sent again once the rule is gone is stored.
fault_case() {
  local rule=$1 label=$2 f=$3 re=$4
  : > "$CTL.hits"
  echo "$rule" > "$CTL"
  send "$f" "$TP_TMP/fail.out"
  rm -f "$CTL"
  [ -s "$CTL.hits" ] || tp_fail "$label: the injector never fired (rule '$rule')"
  refused "$label" "$f" "$re"
  tp_log "$label: injected $(wc -l < "$CTL.hits") time(s): $(cut -d' ' -f1 "$CTL.hits" | sort -u | tr '\n' ' ')"
  [ "${5:-}" = sticky ] && return 0
  send "$f" "$TP_TMP/ok.out"
  stored_ok "$f"
  tp_log "$label: the same instance stored once the disk is back"
}

fault_case "file .dcm" "the file's fsync" "${files[1]}" 'durably'
fault_case "dir $series" "the series directory's fsync" "${files[2]}" 'durably'
[ "$(tp_health_field status)" = ok ] || tp_fail "health is not ok after failed file and directory fsyncs"
fault_case "file index.sqlite-wal tp-walsync" "the index's WAL flush" "${files[3]}" 'index' sticky

# the index takes no writes now, although the disk is back: health says so (503), the next
# instance is refused
code=$(curl -sS -o "$TP_TMP/health.json" -w '%{http_code}' "http://127.0.0.1:$TP_HTTP_PORT/api/v1/health")
[ "$code" = 503 ] || tp_fail "health answered $code after a failed WAL flush, expected 503"
"$TP_PY" - "$TP_TMP/health.json" <<'PY' || tp_fail "health after a failed WAL flush: $(cat "$TP_TMP/health.json")"
import json, sys
h = json.load(open(sys.argv[1]))
assert h["status"] == "error" and "restart" in h["error"], h
PY
send "${files[4]}" "$TP_TMP/fail.out"
refused "an instance after the failed WAL flush" "${files[4]}" 'index'
tp_log "health: $(cat "$TP_TMP/health.json")"
tp_stop_server_checked
grep -q "the next start runs recovery" "$TP_SERVER_LOG" || tp_fail "the stop after a failed WAL flush does not say that recovery follows"
LD_PRELOAD=$SHIM tp_start_server "$DATA"
grep -q "recovery after unclean stop" "$TP_SERVER_LOG" || tp_fail "no recovery at the start after a failed WAL flush"
[ "$(tp_health_field status)" = ok ] || tp_fail "health not ok after the restart"
# The first commit after a start writes a new WAL header, which SQLite fsyncs inside COMMIT (on the
# committer, not a syncer): a failure there is SQLite's own, rolled back, and nothing is sticky.
# (On a real disk the kernel reports that write-back error to every open descriptor of the WAL,
# the syncers' own too, and their next flush stops the index as above; the injector fails only
# the call it matches, which isolates SQLite's handling.)
fault_case "file index.sqlite-wal" "SQLite's own WAL header sync" "${files[3]}" 'index'
grep -q ' tp-walsync$' "$CTL.hits" && tp_fail "the header sync case hit a syncer: $(cat "$CTL.hits")"
[ "$(tp_health_field status)" = ok ] || tp_fail "health not ok after a failed WAL header sync (not sticky)"
send "${files[4]}" "$TP_TMP/ok.out"
stored_ok "${files[4]}"
tp_log "after a restart: both refused instances stored"

# the rest in one association, no fault: all stored; then a restart finds everything in order
"$TP_SEND" 127.0.0.1 "$TP_DICOM_PORT" "${files[@]:5}" > "$TP_TMP/ok.out" || tp_fail "tp_send: the last association did not run to its end"
for f in "${files[@]:5}"; do stored_ok "$f"; done
[ "$(tp_health_field instances)" = ${#files[@]} ] || tp_fail "health does not count the ${#files[@]} stored"
tp_stop_server_checked
tp_start_server "$DATA"
[ "$(tp_health_field instances)" = ${#files[@]} ] || tp_fail "after a restart, the index does not hold the ${#files[@]} stored"
tp_check "consistent after a restart" tp_check_store "$DATA"
tp_stop_server_checked

# A replacement (duplicates=replace) whose WAL flush fails: its row was committed (now naming the
# new file, under the SOP's other name) but not acknowledged, so both files stay, each complete;
# the next start's recovery keeps the one the row names and removes the other; the replacement
# sent again is stored.
f=${files[0]}
sop=$(tp_dcm_tag "$f" 0008,0018)
mod=$TP_TMP/modified.dcm
cp "$f" "$mod" && chmod u+w "$mod"
dcmodify -q -nb -m "(0010,0010)=Changed^Patient" "$mod"
tp_dcm_same "$f" "$mod" && tp_fail "dcmodify did not change the copy"
LD_PRELOAD=$SHIM tp_start_server "$DATA" --duplicates replace
: > "$CTL.hits"
echo "file index.sqlite-wal tp-walsync" > "$CTL"
send "$mod" "$TP_TMP/fail.out"
rm -f "$CTL"
[ -s "$CTL.hits" ] || tp_fail "replacement: the injector never fired"
line=$(grep "^$mod " "$TP_TMP/fail.out" | cut -d' ' -f2-)
[[ "$line" =~ ^STATUS=0xA7[0-9A-F][0-9A-F]\ COMMENT=.*index ]] || tp_fail "replacement: expected a 0xA7xx index refusal, got '$line'"
n=$(find "$DATA/dicom" -name "$sop*" | wc -l)
[ "$n" = 2 ] || tp_fail "replacement refused after a failed WAL flush: $n files of the SOP, expected both (2)"
tp_log "replacement: refused ($line), both files kept"
tp_stop_server_checked
LD_PRELOAD=$SHIM tp_start_server "$DATA" --duplicates replace
grep -q "recovery after unclean stop" "$TP_SERVER_LOG" || tp_fail "replacement: no recovery at the next start"
n=$(find "$DATA/dicom" -name "$sop*" | wc -l)
[ "$n" = 1 ] || tp_fail "replacement: after recovery $n files of the SOP, expected 1"
path=$(tp_sql "$DATA" "SELECT path FROM instances WHERE sop_uid = '$sop'")
tp_dcm_same "$f" "$DATA/$path" || tp_dcm_same "$mod" "$DATA/$path" || tp_fail "replacement: the row names neither version"
tp_check "replacement: consistent after recovery" tp_check_store "$DATA"
send "$mod" "$TP_TMP/ok.out"
grep -q "^$mod STATUS=0x0000 " "$TP_TMP/ok.out" || tp_fail "replacement sent again: $(cat "$TP_TMP/ok.out")"
path=$(tp_sql "$DATA" "SELECT path FROM instances WHERE sop_uid = '$sop'")
tp_dcm_same "$mod" "$DATA/$path" || tp_fail "replacement sent again: the stored file is not the new content"
tp_check "replacement: consistent at the end" tp_check_store "$DATA"
tp_stop_server_checked
tp_log "PASS ingest_fsyncfail"
