#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# service_faults: what goes wrong around a job, with real processes on loopback. The shared CT is
# pushed twice (the second copy under a new series UID), and seeded ct-organ jobs (the spleen, the
# surface meshed as extracted: ~15 s each) are run through POST .../jobs while:
#   - the worker is killed with SIGKILL mid-job: retried, then done, attempts 2;
#   - a running job is cancelled (DELETE): its process group is gone, state cancelled, nothing left;
#   - the server is killed with SIGKILL while two jobs run: their workers die with it (within
#     seconds, never writing beside the next start's retry); after a restart both finish, each
#     result once, no half-written file;
#   - a job exceeds job_timeout_s, or job_memory_mb: failed with that reason after the retries;
#   - the worker prints garbage on stdout: failed cleanly (protocol error), not retried;
#   - the disk fills during a job (a small tmpfs): failed with the reason after the retries, no
#     temporary left, the server healthy.
set -euo pipefail
. "$(dirname "$0")/../lib.sh"
SVC="$TP_PY $TP_ROOT/tests/integration/service_helpers/svc.py"
CT=$TP_SHARED/ct-abdomen/dicom
DATA=$TP_TMP/data
FLAGS=(--stable-age-s 1 --workers 2 --job-retry-s 0 --shutdown-grace-s 1)
seed=$("$TP_PY" "$TP_ROOT/tests/bench/seg_seed.py" "$TP_SHARED/ct-abdomen/reference/totalsegmentator.nii.gz" 1)

tp_start_server "$DATA" "${FLAGS[@]}"
B=http://127.0.0.1:$TP_HTTP_PORT
tp_check "the CT is stored" storescu -xv -aec TETRAPACS 127.0.0.1 "$TP_DICOM_PORT" "$CT"/*.dcm
mkdir -p "$TP_TMP/ct2"
cp "$CT"/*.dcm "$TP_TMP/ct2/"
chmod u+w "$TP_TMP"/ct2/*.dcm
dcmodify -q -nb -gin -m "(0020,000e)=1.2.826.0.1.3680043.10.1001.1.2.77" "$TP_TMP"/ct2/*.dcm
tp_check "its copy under another series UID is stored" storescu -xv -aec TETRAPACS 127.0.0.1 "$TP_DICOM_PORT" "$TP_TMP"/ct2/*.dcm
S1=$(tp_sql "$DATA" "SELECT series_uid FROM series ORDER BY pk LIMIT 1")
S2=1.2.826.0.1.3680043.10.1001.1.2.77
tp_wait_for 20 sh -c "curl -fsS '$B/api/v1/series/$S2/results' | grep -q '\"series_state\":\"stable\"'" || tp_fail "not stable"

# post SERIES EXTRA_PARAMS: a ct-organ job; prints its id
post() {
  local out=$TP_TMP/post.json code
  code=$(curl -sS -o "$out" -w '%{http_code}' -X POST -H 'Content-Type: application/json' \
    -d "{\"profile\": \"ct-organ\", \"params\": {\"seed_mm\": [$seed], \"mesh\": {\"edge_mm\": 0}$2}}" "$B/api/v1/series/$1/jobs")
  [ "$code" = 202 ] || { cat "$out" >&2; tp_fail "POST job on $1: $code"; }
  $SVC field "$out" id
}
jq_sql() { tp_sql "$DATA" "$1"; }
# wait_running ID: until the job runs with a worker pid (prints the pid)
wait_running() {
  local i pid
  for i in $(seq 1 300); do
    pid=$(jq_sql "SELECT coalesce(pid, '') FROM jobs WHERE id = $1 AND state = 'running'")
    [ -n "$pid" ] && { echo "$pid"; return 0; }
    sleep 0.1
  done
  tp_fail "job $1 did not start"
}
no_temporaries() {
  if find "$DATA/results" -name '.*' | grep -q .; then find "$DATA/results" -name '.*' >&2; tp_fail "temporaries left: $1"; fi
}

# 1. the worker killed mid-job: retried, then done
J=$(post "$S1" "")
pid=$(wait_running "$J")
tp_wait_for 30 sh -c "[ \"\$(sqlite3 -readonly '$DATA/index.sqlite' \"SELECT stage FROM jobs WHERE id = $J\")\" = segment ]" || true
kill -9 "$pid"
tp_log "worker $pid of job $J killed"
$SVC wait-job "$B" "$J" done 180 > "$TP_TMP/j.json" || tp_fail "job $J not done after its worker was killed"
[ "$($SVC field "$TP_TMP/j.json" attempts)" = 2 ] || tp_fail "job $J: expected 2 attempts: $(cat "$TP_TMP/j.json")"
[ "$(jq_sql "SELECT count(*) FROM results WHERE series_uid = '$S1'")" = 1 ] || tp_fail "not one result"
no_temporaries "after the killed worker"
tp_log "killed worker: retried and done in 2 attempts"

# 2. cancel of a running job
J=$(post "$S2" "")
pid=$(wait_running "$J")
code=$(curl -sS -o "$TP_TMP/del.json" -w '%{http_code}' -X DELETE "$B/api/v1/jobs/$J")
[ "$code" = 200 ] || tp_fail "DELETE: $code"
$SVC wait-job "$B" "$J" cancelled 30 > /dev/null || tp_fail "job $J not cancelled"
tp_wait_for 5 sh -c "! kill -0 $pid 2>/dev/null" || tp_fail "the cancelled job's worker $pid still runs"
[ "$(jq_sql "SELECT count(*) FROM results WHERE series_uid = '$S2'")" = 0 ] || tp_fail "a cancelled job left a result"
no_temporaries "after a cancel"
tp_log "cancel: the worker is gone, the job cancelled"

# 3. the server killed while two jobs run
J1=$(post "$S1" ", \"lbf\": {\"max_iter\": 400}")
J2=$(post "$S2" "")
p1=$(wait_running "$J1")
p2=$(wait_running "$J2")
kill -9 "$TP_SERVER_PID"
wait "$TP_SERVER_PID" 2>/dev/null || true
tp_wait_for 5 sh -c "! kill -0 $p1 2>/dev/null && ! kill -0 $p2 2>/dev/null" ||
  tp_fail "workers $p1 $p2 outlived their server by 5 s"
tp_log "server killed: its workers stopped with it"
tp_start_server "$DATA" "${FLAGS[@]}"
B=http://127.0.0.1:$TP_HTTP_PORT
$SVC wait-job "$B" "$J1" done 240 > "$TP_TMP/j1.json" || tp_fail "job $J1 not done after the restart"
$SVC wait-job "$B" "$J2" done 240 > "$TP_TMP/j2.json" || tp_fail "job $J2 not done after the restart"
[ "$($SVC field "$TP_TMP/j1.json" attempts)" = 2 ] && [ "$($SVC field "$TP_TMP/j2.json" attempts)" = 2 ] ||
  tp_fail "the interrupted attempts are not counted"
[ "$(jq_sql "SELECT count(*) FROM results")" = 2 ] || tp_fail "not one result per series"
[ "$(jq_sql "SELECT count(*) FROM result_files WHERE kind = 'mesh'")" = 2 ] || tp_fail "not one mesh per result"
for s in "$S1" "$S2"; do
  for k in mask mesh; do
    curl -fsS -o "$TP_TMP/r" "$B/api/v1/series/$s/$k?profile=ct-organ" || tp_fail "$k of $s not served"
    h=$(jq_sql "SELECT hash FROM result_files WHERE series_uid = '$s' AND kind = '$k'")
    [ "$("$TP_PY" -c 'import sys, xxhash; print(xxhash.xxh3_128_hexdigest(open(sys.argv[1], "rb").read()))' "$TP_TMP/r")" = "$h" ] ||
      tp_fail "$k of $s: served bytes do not match the committed hash"
  done
done
no_temporaries "after the server was killed"
tp_log "server killed: after the restart both jobs done, each result once"
tp_stop_server_checked

# 4. a time-out, 5. a memory limit, 6. a worker that prints garbage
# fails_with NAME GREP ATTEMPTS MAXITER FLAG...: a server with FLAG... runs one new job (another
# max_iter each time, so that it joins no finished one); it must fail with a reason matching GREP
# after ATTEMPTS runs, and the server stay healthy
fails_with() {
  local name=$1 re=$2 attempts=$3 iter=$4 out=$TP_TMP/$1.json J; shift 4
  tp_start_server "$DATA" "${FLAGS[@]}" "$@"
  B=http://127.0.0.1:$TP_HTTP_PORT
  J=$(post "$S1" ", \"lbf\": {\"max_iter\": $iter}")
  $SVC wait-job "$B" "$J" failed 60 > "$out" || tp_fail "$name: job $J did not fail"
  grep -q "$re" "$out" && [ "$($SVC field "$out" attempts)" = "$attempts" ] || tp_fail "$name: $(cat "$out")"
  tp_check "the server is healthy after it" curl -fsS "$B/api/v1/health" -o /dev/null
  tp_log "$name: $($SVC field "$out" reason)"
  tp_stop_server_checked
}
fails_with "time limit" 'timed out' 2 401 --job-timeout-s 2 --job-max-attempts 2
fails_with "memory limit" 'TP_ENOMEM' 2 402 --job-memory-mb 40 --job-max-attempts 2
printf '#!/bin/sh\necho "this is not an event line"\nsleep 1\nexit 0\n' > "$TP_TMP/garbage"
chmod +x "$TP_TMP/garbage"
fails_with "garbage on stdout" 'protocol error' 1 403 --worker-path "$TP_TMP/garbage"

# 7. the disk fills during a job: the data directory on a 6 MiB tmpfs (the CT is 3.1 MB; the job's
# first output, volume.nii.gz, 4.7 MB, written before the segmentation, does not fit)
MNT=$TP_TMP/mnt
tp_mount_tmpfs "$MNT" 6m
DATA=$MNT/data
tp_start_server "$DATA" "${FLAGS[@]}" --min-free-mb 0 --job-max-attempts 2
B=http://127.0.0.1:$TP_HTTP_PORT
tp_check "the CT is stored on the small disk" storescu -xv -aec TETRAPACS 127.0.0.1 "$TP_DICOM_PORT" "$CT"/*.dcm
tp_wait_for 20 sh -c "curl -fsS '$B/api/v1/series/$S1/results' | grep -q '\"series_state\":\"stable\"'" || tp_fail "not stable"
J=$(post "$S1" "")
$SVC wait-job "$B" "$J" failed 180 > "$TP_TMP/d.json" || tp_fail "job $J on a full disk did not fail"
grep -q 'No space left on device' "$TP_TMP/d.json" || tp_fail "disk full: reason $(cat "$TP_TMP/d.json")"
[ "$($SVC field "$TP_TMP/d.json" attempts)" = 2 ] || tp_fail "disk full: not retried: $(cat "$TP_TMP/d.json")"
no_temporaries "after the disk filled"
[ "$(jq_sql "SELECT count(*) FROM results")" = 0 ] || tp_fail "a result was committed on a full disk"
tp_check "the server is healthy after it" curl -fsS "$B/api/v1/health" -o /dev/null
tp_log "disk full: $($SVC field "$TP_TMP/d.json" reason)"
tp_stop_server_checked
tp_log "service faults ok"
