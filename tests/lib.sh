# Shared helpers for integration and data tests (bash). Source it: . "$TP_ROOT/tests/lib.sh"
# Every test gets its own temporary directory ($TP_TMP, removed on exit) and free loopback ports.
set -euo pipefail
TP_ROOT=${TP_ROOT:-$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)}
TP_BUILD=${TP_BUILD:-build}
case "$TP_BUILD" in /*) ;; *) TP_BUILD=$TP_ROOT/$TP_BUILD ;; esac
TP_SHARED=${TP_SHARED:-$TP_ROOT/../shared/data}
TP_BIN=$TP_BUILD/bin
TP_TOOLS=$TP_BUILD/tools
TP_PY=/usr/bin/python3
TP_TMP=$(mktemp -d /tmp/tp-test.XXXXXX)
TP_PIDS=()
TP_MOUNTS=()

tp_cleanup() {
  local p m
  for p in "${TP_PIDS[@]:-}"; do [ -n "$p" ] && kill -9 "$p" 2>/dev/null || true; done
  if [ ${#TP_MOUNTS[@]} -gt 0 ]; then
    sleep 0.3  # the killed processes let go of their files
    for m in "${TP_MOUNTS[@]}"; do umount "$m" 2>/dev/null || umount -l "$m" 2>/dev/null || true; done
  fi
  rm -rf "$TP_TMP"
}
trap tp_cleanup EXIT

# tp_mount_tmpfs DIR SIZE: a small file system (tmpfs of SIZE, e.g. 24m) at DIR for the disk-full
# tests, unmounted at exit after the test's processes are killed. Needs root.
tp_mount_tmpfs() {
  mkdir -p "$1"
  mount -t tmpfs -o size="$2" tp-test-tmpfs "$1" || tp_fail "cannot mount a tmpfs at $1 (need root and mount permission)"
  TP_MOUNTS+=("$1")
}

tp_log() { printf '[%s] %s\n' "$(date +%T)" "$*"; }
tp_fail() { printf 'FAIL: %s\n' "$*" >&2; exit 1; }
# tp_check DESCRIPTION COMMAND...: runs the command, fails the test with DESCRIPTION if it fails.
tp_check() { local d=$1; shift; if "$@"; then tp_log "ok: $d"; else tp_fail "$d"; fi; }

# A free TCP port on loopback (asks the kernel; a small race with other programs is acceptable in
# tests). The kernel may hand the same port out again once it is released (a server's DICOM and
# HTTP ports, asked for one after the other, once came out equal), so the ports this test got
# are kept in $TP_TMP/ports (a file: callers use $(tp_free_port), a subshell) and never given twice.
tp_free_port() {
  local p i
  for i in $(seq 1 50); do
    p=$("$TP_PY" -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1]); s.close()')
    if ! grep -qx "$p" "$TP_TMP/ports" 2>/dev/null; then
      echo "$p" >> "$TP_TMP/ports"
      echo "$p"
      return 0
    fi
  done
  tp_fail "no new free port on loopback after 50 tries"
}

# tp_check_dice DESC REF LABEL MASK MIN: the Dice of MASK against label LABEL of REF (through both
# geometries, tests/bench/seg_seeds.py), logged, and checked to be at least MIN
tp_check_dice() {
  local d
  d=$("$TP_PY" "$TP_ROOT/tests/bench/seg_seeds.py" dice "$2" "$3" "$4")
  tp_log "$1: Dice vs TotalSegmentator $d"
  tp_check "$1: Dice $d >= $5" awk -v a="$d" -v b="$5" 'BEGIN {exit !(a != "" && a >= b)}'
}

# tp_check_vs_region DESC REF LABEL INPUT SEED PREFIX MIN: ct-organ on INPUT from SEED (LPS mm), by
# its own method (PREFIX-lbf.nii.gz, report PREFIX-lbf.json) and by region growing (PREFIX-region.*);
# the first's Dice against label LABEL of REF at least MIN and at least region growing's (issue 17)
tp_check_vs_region() {
  local m d r
  for m in lbf region; do
    tp_check "$1: ct-organ --method $m" "$TP_BIN/tetrapacs-worker" segment "$4" -o "$6-$m.nii.gz" \
      --profile ct-organ --method "$m" --seed-mm "$5" --report "$6-$m.json" -q
  done
  tp_check_dice "$1: ct-organ" "$2" "$3" "$6-lbf.nii.gz" "$7"
  d=$("$TP_PY" "$TP_ROOT/tests/bench/seg_seeds.py" dice "$2" "$3" "$6-lbf.nii.gz")
  r=$("$TP_PY" "$TP_ROOT/tests/bench/seg_seeds.py" dice "$2" "$3" "$6-region.nii.gz")
  tp_log "$1: ct-organ $d, region growing $r"
  tp_check "$1: ct-organ $d >= region growing $r" awk -v a="$d" -v b="$r" 'BEGIN {exit !(a >= b)}'
}

# tp_check_mesh_valid VTU SURFACE: `tetrapacs-worker meshinfo VTU --surface SURFACE` says valid, every
# check passes (each logged) and the mesh is not degraded
tp_check_mesh_valid() {
  "$TP_BIN/tetrapacs-worker" meshinfo "$1" --surface "$2" > "$TP_TMP/meshinfo.json" ||
    { cat "$TP_TMP/meshinfo.json"; tp_fail "meshinfo $1: invalid"; }
  "$TP_PY" -c 'import json, sys
j = json.load(open(sys.argv[1]))
for c in j["checks"]: print("  %s %s: %s" % ("ok  " if c["ok"] else "FAIL", c["name"], c["detail"]))
sys.exit(0 if j["valid"] and all(c["ok"] for c in j["checks"]) and j["degraded"] is False else 1)' "$TP_TMP/meshinfo.json" ||
    tp_fail "meshinfo $1 did not say valid and not degraded"
}

# tp_start_server DATA_DIR [extra tetrapacsd flags...]
# Starts tetrapacsd on fresh loopback ports, without access control (a test that checks tokens passes
# --http-auth token) and with no automatic jobs unless the flags ask for some
# (--auto-profile CT=ct-bone: a later --auto-profile adds to the empty map); sets TP_DICOM_PORT, TP_HTTP_PORT, TP_SERVER_PID,
# TP_SERVER_LOG and waits until /api/v1/health answers (30 s at most). A server started with HTTPS
# flags is probed as TP_SCHEME=https with TP_HEALTH_CURL's curl options (e.g. "--cacert CA.pem").
tp_start_server() {
  local data=$1; shift
  TP_DICOM_PORT=$(tp_free_port)
  TP_HTTP_PORT=$(tp_free_port)
  TP_SERVER_LOG=$TP_TMP/server.$TP_DICOM_PORT.log
  mkdir -p "$data"
  # an ASan worker maps terabytes of shadow memory: the job's address-space limit would kill it
  local san=()
  [ -n "${TP_SANITIZE:-}" ] && san=(--job-memory-mb 0)
  "$TP_BIN/tetrapacsd" --config "$TP_ROOT/deploy/tetrapacs.json" --data-dir "$data" \
    --dicom-bind 127.0.0.1 --http-bind 127.0.0.1 --dicom-port "$TP_DICOM_PORT" --http-port "$TP_HTTP_PORT" \
    --http-auth none --auto-profile none "${san[@]}" "$@" \
    > "$TP_SERVER_LOG" 2>&1 &
  TP_SERVER_PID=$!
  TP_PIDS+=("$TP_SERVER_PID")
  local i
  for i in $(seq 1 300); do
    # shellcheck disable=SC2086 # TP_HEALTH_CURL: options split on purpose
    if curl -fsS ${TP_HEALTH_CURL:-} "${TP_SCHEME:-http}://127.0.0.1:$TP_HTTP_PORT/api/v1/health" > /dev/null 2>&1; then
      return 0
    fi
    kill -0 "$TP_SERVER_PID" 2>/dev/null || { cat "$TP_SERVER_LOG" >&2; tp_fail "tetrapacsd exited at start-up"; }
    sleep 0.1
  done
  cat "$TP_SERVER_LOG" >&2
  tp_fail "tetrapacsd did not answer /api/v1/health within 30 s"
}

# tp_stop_server: SIGTERM and wait (graceful shutdown), failing if it takes over 30 s.
tp_stop_server() {
  kill -TERM "$TP_SERVER_PID" 2>/dev/null || return 0
  local i
  for i in $(seq 1 300); do
    kill -0 "$TP_SERVER_PID" 2>/dev/null || { wait "$TP_SERVER_PID" 2>/dev/null || true; return 0; }
    sleep 0.1
  done
  tp_fail "tetrapacsd did not stop within 30 s of SIGTERM"
}

# tp_sql DATA_DIR SQL: query the index read-only with the sqlite3 shell.
tp_sql() { sqlite3 -readonly -batch -noheader "$1/index.sqlite" "$2"; }

# ---- ingestion helpers (issue 2: tests/integration/ingest_*.sh) ----
TP_SEND=$TP_TOOLS/tp_send
TP_INGEST_HELPERS=$TP_ROOT/tests/integration/ingest_helpers

# tp_dcm_tag FILE TAG: the value of TAG ("0008,0018") in FILE, UIDs as numbers (empty if absent).
tp_dcm_tag() { tp_dcm_tags "$1" "$2" | head -n1 | cut -d' ' -f2-; }

# tp_dcm_same A B: true if A and B hold the same dataset, pixel data included, whatever their meta
# headers say: dcmconv re-encodes each as a bare dataset in its own transfer syntax without group
# lengths, and the two byte streams are compared.
tp_dcm_same() {
  local a=$TP_TMP/canon.a.$$ b=$TP_TMP/canon.b.$$ rc=0
  dcmconv -q -F +t= -g "$1" "$a" && dcmconv -q -F +t= -g "$2" "$b" && cmp -s "$a" "$b" || rc=1
  rm -f "$a" "$b"
  return $rc
}

# tp_health_field FIELD: one field of GET /api/v1/health on the running server.
tp_health_field() {
  curl -fsS "http://127.0.0.1:$TP_HTTP_PORT/api/v1/health" |
    "$TP_PY" -c 'import json,sys; print(json.load(sys.stdin)[sys.argv[1]])' "$1"
}

# tp_storescu_acked LOG: the files that a `storescu -v` log shows answered Success, one a line.
tp_storescu_acked() {
  awk '/Sending file: /{f=$NF} /Received Store Response \(Success\)/{if (f!="") print f; f=""}' "$1"
}

# tp_check_store DATA [--allow-nonempty-tmp]: the data directory is consistent: every indexed file
# exists with its size and content hash (XXH3-128; SHA-256 in rows of schema version 1), sits at
# dicom/<study>/<series>/<sop>.dcm (or <sop>.r.dcm, a replacement's other name), every file under dicom/
# is indexed, tmp/ is empty, PRAGMA integrity_check says ok. Prints what is wrong and fails.
tp_check_store() { "$TP_PY" "$TP_INGEST_HELPERS/check_store.py" "$@"; }

# tp_wait_for SECONDS COMMAND...: retries COMMAND every 0.1 s until it succeeds or time runs out.
tp_wait_for() {
  local n=$(( $1 * 10 )) i; shift
  for ((i = 0; i < n; i++)); do "$@" && return 0; sleep 0.1; done
  return 1
}

# tp_dcm_tags FILE TAG...: "TAG VALUE" lines for the TAGs present in FILE (UIDs as numbers).
tp_dcm_tags() {
  local f=$1 t args=(); shift
  for t in "$@"; do args+=(+P "$t"); done
  dcmdump -q -Un "${args[@]}" "$f" 2>/dev/null |
    sed -n 's/^(\([0-9a-fA-F]*,[0-9a-fA-F]*\)) [A-Z][A-Z] \[\(.*\)\] *#.*/\1 \2/p; s/^(\([0-9a-fA-F]*,[0-9a-fA-F]*\)) [A-Z][A-Z] \([^[(][^ ]*\) *#.*/\1 \2/p'
}

# tp_make_copies OUTDIR N FILE...: N copies of the FILEs (round robin) in OUTDIR, each given a new
# SOP Instance UID by dcmodify -gin (same study and series), named 00001.dcm ... in send order.
tp_make_copies() {
  local out=$1 n=$2 i; shift 2
  local src=("$@")
  mkdir -p "$out"
  for ((i = 0; i < n; i++)); do cp "${src[i % ${#src[@]}]}" "$out/$(printf '%05d' $((i + 1))).dcm"; done
  chmod u+w "$out"/*.dcm
  dcmodify -q -nb -gin "$out"/*.dcm
}

# tp_check_acked DATA STORESCU_LOG: every file the `storescu -v` log shows answered Success is in the
# index of DATA, and its stored file holds the same dataset (one dcmdump per side, one query).
# Prints the number checked.
tp_check_acked() {
  local data=$1 log=$2 f sop ts rows cols pos path n=0
  local -A where=()
  while IFS='|' read -r sop path; do where[$sop]=$path; done < <(tp_sql "$data" 'SELECT sop_uid, path FROM instances')
  mapfile -t acked < <(tp_storescu_acked "$log")
  [ ${#acked[@]} -gt 0 ] || { echo 0; return 0; }
  : > "$TP_TMP/acked.pairs"
  while read -r f sop ts rows cols pos; do
    [ -n "${where[$sop]:-}" ] || tp_fail "acknowledged Success but not indexed: $f (SOP $sop)"
    echo "$f $data/${where[$sop]}" >> "$TP_TMP/acked.pairs"
    n=$((n + 1))
  done < <("$TP_PY" "$TP_INGEST_HELPERS/dcm_compare.py" --tags "${acked[@]}")
  [ $n = ${#acked[@]} ] || tp_fail "read $n of ${#acked[@]} acknowledged files"
  "$TP_PY" "$TP_INGEST_HELPERS/dcm_compare.py" "$TP_TMP/acked.pairs" > /dev/null ||
    { "$TP_PY" "$TP_INGEST_HELPERS/dcm_compare.py" "$TP_TMP/acked.pairs" | head -5 >&2; tp_fail "acknowledged instances stored with a different dataset"; }
  echo "$n"
}

# tp_stop_server_checked: like tp_stop_server, but the server must exit 0 within 30 s of SIGTERM and
# its log must hold no sanitizer report (AddressSanitizer, LeakSanitizer, UBSan runtime error).
tp_stop_server_checked() {
  local rc=0 i
  kill -TERM "$TP_SERVER_PID" 2>/dev/null || tp_fail "tetrapacsd (pid $TP_SERVER_PID) was not running at stop"
  for i in $(seq 1 300); do kill -0 "$TP_SERVER_PID" 2>/dev/null || break; sleep 0.1; done
  kill -0 "$TP_SERVER_PID" 2>/dev/null && tp_fail "tetrapacsd did not stop within 30 s of SIGTERM"
  wait "$TP_SERVER_PID" 2>/dev/null || rc=$?
  tp_check_server_log
  [ $rc = 0 ] || { tail -n 20 "$TP_SERVER_LOG" >&2; tp_fail "tetrapacsd exited $rc on SIGTERM"; }
}

# tp_check_server_log: fails if any tetrapacsd log of this test holds a sanitizer report.
tp_check_server_log() {
  local f
  for f in "$TP_TMP"/server.*.log; do
    [ -f "$f" ] || continue
    if grep -q -E 'ERROR: (AddressSanitizer|LeakSanitizer)|runtime error:' "$f"; then
      grep -E -A 15 'ERROR: (AddressSanitizer|LeakSanitizer)|runtime error:' "$f" | head -n 40 >&2
      tp_fail "sanitizer report in $f"
    fi
  done
}
