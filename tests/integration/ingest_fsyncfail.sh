#!/usr/bin/env bash
# ingest_fsyncfail: a disk that reports a write-back error. tetrapacsd runs with the fsyncfail
# fault injector (tests/preload/fsyncfail.c, LD_PRELOAD): while a rule is set, fsync/fdatasync of
# the matching descriptor fail with EIO. For each of the three flushes a new instance waits for
# (its file, its series directory, the index's WAL commit), one instance is sent while that flush
# fails: it must be refused with a 0xA7xx status and an ErrorComment, leave no row and no file, the
# injector must have fired (so the refusal is the flush's), and the association and the server go
# on: the same instance sent again once the rule is gone is stored (Success, indexed, the stored
# dataset equal to the one sent). At the end the data directory is consistent (every file has its
# row and the reverse, tmp/ empty), also after a restart of the server.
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

# fault_case RULE LABEL FILE COMMENT_RE
fault_case() {
  local rule=$1 label=$2 f=$3 re=$4 sop line
  sop=$(tp_dcm_tag "$f" 0008,0018)
  : > "$CTL.hits"
  echo "$rule" > "$CTL"
  send "$f" "$TP_TMP/fail.out"
  rm -f "$CTL"
  line=$(grep "^$f " "$TP_TMP/fail.out" | cut -d' ' -f2-)
  [[ "$line" =~ ^STATUS=0xA7[0-9A-F][0-9A-F]\ COMMENT=(.+)$ ]] ||
    tp_fail "$label: expected a 0xA7xx refusal with a comment, got '$line'"
  [[ "${BASH_REMATCH[1]}" =~ $re ]] || tp_fail "$label: comment '${BASH_REMATCH[1]}' does not say why ($re)"
  [ -s "$CTL.hits" ] || tp_fail "$label: the injector never fired (rule '$rule')"
  [ "$(tp_sql "$DATA" "SELECT count(*) FROM instances WHERE sop_uid = '$sop'")" = 0 ] ||
    tp_fail "$label: refused, but indexed"
  [ -z "$(find "$DATA/dicom" -name "$sop*")" ] || tp_fail "$label: refused, but a file of it is left"
  tp_check "$label: consistent after the refusal" tp_check_store "$DATA"
  tp_log "$label: refused ($line), injected $(wc -l < "$CTL.hits") time(s): $(cut -d' ' -f1 "$CTL.hits" | sort -u | tr '\n' ' ')"
  send "$f" "$TP_TMP/ok.out"
  stored_ok "$f"
  tp_log "$label: the same instance stored once the disk is back"
}

fault_case "file .dcm" "the file's fsync" "${files[1]}" 'durably'
fault_case "dir $series" "the series directory's fsync" "${files[2]}" 'durably'
fault_case "file index.sqlite-wal" "the index's WAL flush" "${files[3]}" 'index'

# the rest in one association, no fault: all stored; then a restart finds everything in order
"$TP_SEND" 127.0.0.1 "$TP_DICOM_PORT" "${files[@]:4}" > "$TP_TMP/ok.out" || tp_fail "tp_send: the last association did not run to its end"
for f in "${files[@]:4}"; do stored_ok "$f"; done
[ "$(tp_health_field instances)" = ${#files[@]} ] || tp_fail "health does not count the ${#files[@]} stored"
tp_stop_server_checked
tp_start_server "$DATA"
[ "$(tp_health_field instances)" = ${#files[@]} ] || tp_fail "after a restart, the index does not hold the ${#files[@]} stored"
tp_check "consistent after a restart" tp_check_store "$DATA"
tp_stop_server_checked
tp_log "PASS ingest_fsyncfail"
