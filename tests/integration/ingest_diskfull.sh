#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# ingest_diskfull: the free-space rule on a real small filesystem. The data directory is a 24 MiB
# tmpfs; with --min-free-mb 12 a push of 150 CT slices (~157 kB each) must hit the limit part-way:
# every instance is either stored (Success, indexed, intact) or refused with 0xA700 and an
# ErrorComment, with nothing partial left (tmp/ empty, every file has its row and vice versa). Then,
# with --min-free-mb 0, the filesystem really fills up (ENOSPC): refusals are again 0xA7xx, nothing
# partial remains, the index stays consistent, and the server still answers.
set -euo pipefail
. "$(dirname "$0")/../lib.sh"

[ -x "$TP_SEND" ] || tp_fail "$TP_SEND not built"
MNT=$TP_TMP/mnt
tp_mount_tmpfs "$MNT" 24m
DATA=$MNT/data
MIN_FREE=12
tp_make_copies "$TP_TMP/load" 300 "$TP_SHARED"/ct-abdomen/dicom/*.dcm
files=("$TP_TMP"/load/*.dcm)

# check_phase OUT FIRST LAST STATUS_RE: files FIRST..LAST of the load were sent with output OUT; each
# is Success (indexed, equal) or a refusal matching STATUS_RE (with comment, not indexed, no file).
# Prints "OK REFUSED". Batched: one dcmdump for the tags, one query, one find, one comparison.
check_phase() {
  local out=$1 first=$2 last=$3 re=$4 f sop rest line ok=0 refused=0
  local -A status=() where=() ondisk=()
  while read -r f rest; do status[$f]=$rest; done < <(grep ' STATUS=' "$out")
  while IFS='|' read -r sop rest; do where[$sop]=$rest; done < <(tp_sql "$DATA" 'SELECT sop_uid, path FROM instances')
  while read -r f; do f=${f##*/}; ondisk[${f%.dcm}]=1; done < <(find "$DATA/dicom" -type f 2>/dev/null)
  : > "$TP_TMP/pairs"
  while read -r f sop rest; do
    line=${status[$f]:-}
    case "$line" in
      "STATUS=0x0000 "*)
        ok=$((ok + 1))
        [ -n "${where[$sop]:-}" ] || tp_fail "$f: Success but not indexed"
        echo "$f $DATA/${where[$sop]}" >> "$TP_TMP/pairs" ;;
      *)
        [[ "$line" =~ ^STATUS=($re)\ COMMENT=.+ ]] || tp_fail "$f: expected Success or $re with a comment, got: '$line'"
        refused=$((refused + 1))
        [ -z "${where[$sop]:-}" ] || tp_fail "$f: refused but indexed"
        [ -z "${ondisk[$sop]:-}" ] || tp_fail "$f: refused but a file $sop.dcm exists" ;;
    esac
  done < <("$TP_PY" "$TP_INGEST_HELPERS/dcm_compare.py" --tags "${files[@]:first:last-first+1}")
  [ $((ok + refused)) = $((last - first + 1)) ] || tp_fail "checked $((ok + refused)) of $((last - first + 1))"
  if [ $ok -gt 0 ]; then
    "$TP_PY" "$TP_INGEST_HELPERS/dcm_compare.py" "$TP_TMP/pairs" >&2 || tp_fail "stored copies differ from what was sent"
  fi
  echo "$ok $refused"
}

# Phase 1: --min-free-mb 12 on 24 MiB.
tp_start_server "$DATA" --min-free-mb $MIN_FREE
out=$TP_TMP/phase1.out
tp_log "phase 1: sending 150 instances, --min-free-mb $MIN_FREE"
"$TP_SEND" 127.0.0.1 "$TP_DICOM_PORT" "${files[@]:0:150}" > "$out" || { tail -n 5 "$out"; tp_fail "tp_send: the association did not run to its end"; }
tp_log "phase 1: sent"
check_phase "$out" 0 149 '0xA700' > "$TP_TMP/counts1"
read -r ok refused < "$TP_TMP/counts1"
tp_log "phase 1: $ok stored, $refused refused with 0xA700"
[ "$ok" -ge 20 ] || tp_fail "only $ok stored before the limit (expected the limit part-way)"
[ "$refused" -ge 20 ] || tp_fail "only $refused refused: the limit was not hit"
free_mb=$(df -Pm "$MNT" | awk 'NR==2 {print $4}')
[ "$free_mb" -ge $((MIN_FREE - 1)) ] || tp_fail "free space $free_mb MB: the server went well below --min-free-mb $MIN_FREE"
[ "$(tp_health_field instances)" = "$ok" ] || tp_fail "health does not count the $ok stored"
tp_check "no partial file, no orphan, tmp/ empty" tp_check_store "$DATA"
tp_stop_server_checked

# Phase 2: --min-free-mb 0, the filesystem really fills up.
tp_start_server "$DATA" --min-free-mb 0
out=$TP_TMP/phase2.out
tp_log "phase 2: sending 150 more, --min-free-mb 0"
"$TP_SEND" 127.0.0.1 "$TP_DICOM_PORT" "${files[@]:150:150}" > "$out" || { tail -n 5 "$out"; tp_fail "tp_send: the association did not survive ENOSPC"; }
tp_log "phase 2: sent"
check_phase "$out" 150 299 '0xA7[0-9A-F][0-9A-F]' > "$TP_TMP/counts2"
read -r ok2 refused2 < "$TP_TMP/counts2"
tp_log "phase 2: $ok2 stored, $refused2 refused on a full filesystem ($(df -Pk "$MNT" | awk 'NR==2 {print $4}') kB left)"
[ "$refused2" -ge 1 ] || tp_fail "the filesystem never filled (no refusal in phase 2)"
tp_check "server answers when the disk is full" curl -fsS -o /dev/null "http://127.0.0.1:$TP_HTTP_PORT/api/v1/health"
tp_check "no partial file, no orphan, tmp/ empty on a full disk" tp_check_store "$DATA"
[ "$(tp_sql "$DATA" 'SELECT count(*) FROM instances')" = $((ok + ok2)) ] || tp_fail "index does not hold exactly the $((ok + ok2)) stored"
tp_stop_server_checked
tp_log "PASS ingest_diskfull"
