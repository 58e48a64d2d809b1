#!/usr/bin/env bash
# bench-api (issue 15): the REST API's read routes against Orthanc's, side by side in one run on
# loopback, the same data in both servers, then tetrapacsd alone on an index of 1,000,000 instances.
# Data: BENCH_STUDIES (100) studies of 4 MR series x 50 instances (the shared T1 brain's 51 KB
#   uncompressed slices, a new Study/Series/SOP UID per copy, a patient, accession number and date
#   per study) plus one 5 MB instance (1600 x 1600 16-bit, its own series in the last study):
#   20,001 instances, generated once into BENCH_CACHE (/tmp/tp-bench-api), pushed with storescu over
#   BENCH_ASSOC (8) concurrent associations into each server (both at once; Orthanc with as many
#   DICOM threads and without its per-file fsync, SyncStorageArea false, so that its push takes
#   minutes rather than a quarter of an hour: only its reads are measured);
# servers: tetrapacsd as deployed (deploy/tetrapacs.json, HTTP with --http-auth token and a read token
#   from `tetrapacsd token create --role read`; without tokens when that command does not exist yet)
#   and Orthanc (the Debian package, a private configuration and storage in the run's temp dir);
# load: wrk, BENCH_THREADS (2) threads, BENCH_CONNS (32) connections, BENCH_DURATION (15) s per route
#   after a BENCH_WARMUP (3) s warm-up, on the same 2 cores as the servers, through api_wrk.lua
#   (bearer token, round robin over a list of paths, figures into a file);
# routes: the study list with details (tetrapacs ?limit=100, Orthanc /studies?expand), the same
#   list past tetrapacsd's answer cache (64 StudyDate ranges in turn), one study's series (each of
#   the 100 studies in turn), an instance lookup (1000 instances in turn), the 5 MB file; each in
#   the order tetrapacs, Orthanc, Orthanc, tetrapacs, a row the mean of its server's two runs; a
#   route the server does not answer with 200 is "not available" in the table, not measured;
# then tetrapacsd on a copy of its index extended by tp_idxfill to BENCH_PREFILL (1,000,000)
#   instances, run beside the 20k server for the study list in the order 20k, 1M, 1M, 20k,
#   BENCH_1M_ROUNDS (4) times, BENCH_1M_DURATION (6) s each run.
# BENCH_PERF=DIR records tetrapacsd with `perf record -g` during its first study-list run.
# Prints per route and server requests/s, p50, p99, MB/s, the server's and wrk's CPU per request, then the
# ratios and the issue's bars. A benchmark, not a test: figures depend on the machine and its load.
set -euo pipefail
. "$(dirname "$0")/../lib.sh"

STUDIES=${BENCH_STUDIES:-100}
ASSOC=${BENCH_ASSOC:-8}
THREADS=${BENCH_THREADS:-2}
CONNS=${BENCH_CONNS:-32}
DUR=${BENCH_DURATION:-15}
WARM=${BENCH_WARMUP:-3}
PREFILL=${BENCH_PREFILL:-1000000}
ROUNDS_1M=${BENCH_1M_ROUNDS:-4}
DUR_1M=${BENCH_1M_DURATION:-6}
CACHE=${BENCH_CACHE:-/tmp/tp-bench-api}
ORTHANC=${TP_ORTHANC:-/usr/sbin/Orthanc}
SERIES_PER_STUDY=4 PER_SERIES=50
LUA=$TP_ROOT/tests/bench/api_wrk.lua
for t in wrk storescu dcmodify sqlite3; do command -v $t > /dev/null || tp_fail "$t not installed: run make deps"; done
[ -x "$ORTHANC" ] || tp_fail "Orthanc not installed ($ORTHANC): run make deps"
[ -x "$TP_BIN/tetrapacsd" ] || tp_fail "$TP_BIN/tetrapacsd not built"
[ -x "$TP_TOOLS/tp_idxfill" ] || tp_fail "$TP_TOOLS/tp_idxfill not built"
BRAIN=$TP_SHARED/mr-brain/dicom
[ -d "$BRAIN" ] || tp_fail "no shared data at $BRAIN"
LOAD0=$(cut -d' ' -f1-3 /proc/loadavg)
echo "bench-api: $(date -u '+%Y-%m-%d %H:%M UTC') on $(hostname), $(nproc) cores; load average $LOAD0"

# --- the load, generated once: LOAD/sNNN/KK/*.dcm (study NNN, series KK), LOAD/studies.txt
# ("NNN study_uid" lines), LOAD/big.txt ("study_uid series_uid sop_uid" of the 5 MB instance)
N_INST=$((STUDIES * SERIES_PER_STUDY * PER_SERIES + 1))
LOAD=$CACHE/load-$STUDIES
if [ ! -f "$LOAD/.done" ]; then
  tp_log "generating $N_INST instances in $LOAD"
  rm -rf "$LOAD"; mkdir -p "$LOAD"
  slices=("$BRAIN"/*.dcm)
  [ ${#slices[@]} -ge $((30 * (SERIES_PER_STUDY - 1) + PER_SERIES)) ] || tp_fail "too few slices in $BRAIN"
  root=1.2.826.0.1.3680043.10.9996.$(date +%s)
  : > "$LOAD/studies.txt"
  for ((s = 1; s <= STUDIES; s++)); do
    sn=$(printf '%03d' $s)
    st=$root.$s
    for ((k = 1; k <= SERIES_PER_STUDY; k++)); do
      d=$LOAD/s$sn/$(printf '%02d' $k)
      mkdir -p "$d"
      # series k: slices 30(k-1)+1 .. +50 of the brain, so the series of a study differ
      for ((j = 0; j < PER_SERIES; j++)); do cp "${slices[30 * (k - 1) + j]}" "$d/$(printf '%03d' $((j + 1))).dcm"; done
      chmod u+w "$d"/*.dcm
      dcmodify -q -nb -gin -m "(0020,000d)=$st" -m "(0020,000e)=$st.$k" -m "(0020,0011)=$k" \
        -m "(0010,0020)=BENCH$sn" -m "(0010,0010)=BENCH^PATIENT$sn" -m "(0008,0050)=ACC$sn" \
        -m "(0008,0020)=$(date -u -d "2026-01-01 + $((s - 1)) days" +%Y%m%d)" "$d"/*.dcm
    done
    echo "$sn $st" >> "$LOAD/studies.txt"
  done
  # the 5 MB instance: a slice of the last study given 1600 x 1600 pixels (fixed pseudo-random
  # content, so that no layer can compress it), its own series 99
  sn=$(printf '%03d' $STUDIES); st=$root.$STUDIES
  d=$LOAD/s$sn/99; mkdir -p "$d"
  cp "$LOAD/s$sn/01/001.dcm" "$d/big.dcm"
  "$TP_PY" -c 'import random, sys; random.seed(15); sys.stdout.buffer.write(random.randbytes(1600 * 1600 * 2))' > "$CACHE/pixels.raw"
  dcmodify -q -nb -gin -m "(0020,000e)=$st.99" -m "(0020,0011)=99" -m "(0028,0010)=1600" -m "(0028,0011)=1600" \
    -if "(7fe0,0010)=$CACHE/pixels.raw" "$d/big.dcm"
  rm -f "$CACHE/pixels.raw"
  echo "$st $st.99 $(tp_dcm_tag "$d/big.dcm" 0008,0018)" > "$LOAD/big.txt"
  touch "$LOAD/.done"
fi
n_files=$(find "$LOAD" -name '*.dcm' | wc -l)
[ "$n_files" = "$N_INST" ] || tp_fail "load has $n_files files, expected $N_INST"
read -r BIG_STUDY BIG_SERIES BIG_SOP < "$LOAD/big.txt"
BIG_BYTES=$(stat -c %s "$LOAD/s$(printf '%03d' $STUDIES)/99/big.dcm")
tp_log "load: $N_INST instances in $STUDIES studies, $(du -sm "$LOAD" | cut -f1) MB; big instance $BIG_BYTES bytes"

# --- the servers
sync
DATA=$TP_TMP/tp20k
TOKEN=
# tokens as deployed once the server has them (its `token create` knows --role); without, no auth
case "$("$TP_BIN/tetrapacsd" token create --help 2>&1 || true)" in *--role*) AUTH=token ;; *) AUTH=none ;; esac
if [ $AUTH = token ]; then
  mkdir -p "$DATA"
  TOKEN=$("$TP_BIN/tetrapacsd" token create --role read --name bench --config "$TP_ROOT/deploy/tetrapacs.json" --data-dir "$DATA" | tail -n 1)
  [ -n "$TOKEN" ] || tp_fail "tetrapacsd token create printed no token"
fi
tp_start_server "$DATA" --http-auth $AUTH --log-level warn
TP20_PID=$TP_SERVER_PID TP20_HTTP=$TP_HTTP_PORT TP20_DICOM=$TP_DICOM_PORT
tp_log "tetrapacsd pid $TP20_PID, HTTP $TP20_HTTP, auth $AUTH"

OR_DIR=$TP_TMP/orthanc OR_HTTP=$(tp_free_port) OR_DICOM=$(tp_free_port)
mkdir -p "$OR_DIR/db"
cat > "$OR_DIR/orthanc.json" <<EOF
{ "Name": "bench-api", "StorageDirectory": "$OR_DIR/db", "IndexDirectory": "$OR_DIR/db",
  "StorageCompression": false, "HttpPort": $OR_HTTP, "DicomPort": $OR_DICOM, "DicomAet": "ORTHANC",
  "RemoteAccessAllowed": false, "AuthenticationEnabled": false, "Plugins": [], "SaveJobs": false,
  "KeepAlive": true, "TcpNoDelay": true, "HttpCompressionEnabled": false,
  "DicomThreadsCount": $ASSOC, "SyncStorageArea": false,
  "DicomAlwaysAllowEcho": false, "DicomAlwaysAllowStore": false, "DicomCheckModalityHost": true,
  "DicomModalities": { "bench": [ "STORESCU", "127.0.0.1", 104 ] } }
EOF
"$ORTHANC" "$OR_DIR/orthanc.json" > "$OR_DIR/log" 2>&1 &
OR_PID=$!
TP_PIDS+=("$OR_PID")
or_up() { curl -fsS "http://127.0.0.1:$OR_HTTP/system" > /dev/null 2>&1; }
tp_wait_for 30 or_up || { tail -n 20 "$OR_DIR/log"; tp_fail "Orthanc did not start"; }
tp_log "Orthanc $("$ORTHANC" --version | head -n1 | cut -d' ' -f2) pid $OR_PID, HTTP $OR_HTTP"

# --- the push: both servers at once, ASSOC storescu each (one share of the studies per association)
push() { # NAME AET PORT: backgrounds ASSOC storescu, their pids appended to PUSH_PIDS
  local name=$1 aet=$2 port=$3 a dirs s
  for ((a = 0; a < ASSOC; a++)); do
    dirs=()
    for ((s = a + 1; s <= STUDIES; s += ASSOC)); do dirs+=("$LOAD/s$(printf '%03d' $s)"); done
    storescu -aec "$aet" +sd +r 127.0.0.1 "$port" "${dirs[@]}" > "$TP_TMP/push.$name.$a.log" 2>&1 &
    PUSH_PIDS+=($!)
  done
}
PUSH_PIDS=()
t0=$(date +%s.%N)
push tetrapacs TETRAPACS "$TP20_DICOM"; tp_pids=("${PUSH_PIDS[@]}"); PUSH_PIDS=()
push orthanc ORTHANC "$OR_DICOM"; or_pids=("${PUSH_PIDS[@]}")
for p in "${tp_pids[@]}"; do wait "$p" || true; done
t_tp=$(date +%s.%N)
for p in "${or_pids[@]}"; do wait "$p" || true; done
t_or=$(date +%s.%N)
n_tp=$(tp_sql "$DATA" 'SELECT count(*) FROM instances')
n_or=$(curl -fsS "http://127.0.0.1:$OR_HTTP/statistics" | "$TP_PY" -c 'import json,sys; print(json.load(sys.stdin)["CountInstances"])')
tp_log "pushed: tetrapacs $n_tp in $(awk -v a="$t0" -v b="$t_tp" 'BEGIN {printf "%.0f", b - a}') s," \
  "Orthanc $n_or in $(awk -v a="$t0" -v b="$t_or" 'BEGIN {printf "%.0f", b - a}') s (both at once, $ASSOC associations each)"
[ "$n_tp" = "$N_INST" ] || { tail -n 5 "$TP_TMP"/push.tetrapacs.*.log; tp_fail "tetrapacs holds $n_tp instances, expected $N_INST"; }
[ "$n_or" = "$N_INST" ] || { tail -n 5 "$TP_TMP"/push.orthanc.*.log; tp_fail "Orthanc holds $n_or instances, expected $N_INST"; }

# --- the paths of each route, for each server: P/<route>.<server> (same resources on both sides)
P=$TP_TMP/paths; mkdir -p "$P"
cut -d' ' -f2 "$LOAD/studies.txt" > "$P/study_uids"
# 1000 instances, every 20th row: SOP UID, series UID, its place in the series' instance list (the
# order of GET /api/v1/series/{uid}/instances: instance number, then SOP UID)
tp_sql "$DATA" "SELECT sop_uid, series_uid, pos FROM (SELECT i.pk, i.sop_uid, s.series_uid,
    row_number() OVER (PARTITION BY i.series_pk ORDER BY i.instance_number IS NULL, i.instance_number, i.sop_uid) - 1 AS pos
    FROM instances i JOIN series s ON s.pk = i.series_pk) WHERE pk % 20 = 0 ORDER BY pk LIMIT 1000" | tr '|' ' ' > "$P/instances"
echo "/api/v1/studies?limit=100" > "$P/studies.tetrapacs"
echo "/studies?expand" > "$P/studies.orthanc"
sed 's|.*|/api/v1/studies/&/series|' "$P/study_uids" > "$P/series.tetrapacs"
# the study list again, past the server's answer cache (32 answers, LRU): 64 StudyDate ranges in
# turn, each holding every study (the studies' dates are 2026's), so each request is a miss
for ((d = 0; d < 64; d++)); do
  echo "/api/v1/studies?limit=100&StudyDate=$(date -u -d "2025-01-01 + $d days" +%Y%m%d)-20991231"
done > "$P/studies_nc.tetrapacs"
echo "/api/v1/instances/$BIG_SOP/file" > "$P/file.tetrapacs"
# Orthanc's identifiers of the same studies and instances (its own hashes), by /tools/lookup
"$TP_PY" - "$OR_HTTP" "$P" "$BIG_SOP" <<'EOF'
import json, sys, urllib.request
port, p, big = sys.argv[1], sys.argv[2], sys.argv[3]
def lookup(uid, kind):
    req = urllib.request.Request(f"http://127.0.0.1:{port}/tools/lookup", data=uid.encode(), method="POST")
    hits = [h for h in json.load(urllib.request.urlopen(req)) if h["Type"] == kind]
    if len(hits) != 1: sys.exit(f"Orthanc lookup of {uid}: {hits}")
    return hits[0]["ID"]
with open(f"{p}/study_uids") as f, open(f"{p}/series.orthanc", "w") as out:
    for uid in f.read().split(): out.write(f"/studies/{lookup(uid, 'Study')}/series\n")
with open(f"{p}/instances") as f, open(f"{p}/instance.orthanc", "w") as out:
    for line in f:
        out.write(f"/instances/{lookup(line.split()[0], 'Instance')}\n")
with open(f"{p}/file.orthanc", "w") as out: out.write(f"/instances/{lookup(big, 'Instance')}/file\n")
EOF
# tetrapacs' instance lookup: GET /api/v1/instances/{uid} if it answers; else (the API of issue 15
# has no route of one instance's JSON) the series' instance list at that instance's place, one
# entry (limit=1&offset=N), checked to answer that instance
tp_get() { curl -fsS ${TOKEN:+-H "Authorization: Bearer $TOKEN"} "http://127.0.0.1:$1$2"; }
tp_code() { curl -s -o /dev/null -w '%{http_code}' ${TOKEN:+-H "Authorization: Bearer $TOKEN"} "http://127.0.0.1:$1$2"; }
read -r sop ser pos < <(sed -n "$(( ($(wc -l < "$P/instances") + 1) / 2 ))p" "$P/instances")
if [ "$(tp_code "$TP20_HTTP" "/api/v1/instances/$sop")" = 200 ]; then
  # a route of one instance, if the server has one, is the request comparable to Orthanc's
  awk '{print "/api/v1/instances/" $1}' "$P/instances" > "$P/instance.tetrapacs"
else
  awk '{print "/api/v1/series/" $2 "/instances?limit=1&offset=" $3}' "$P/instances" > "$P/instance.tetrapacs"
fi
if grep -q offset= "$P/instance.tetrapacs" && [ "$(tp_code "$TP20_HTTP" "/api/v1/series/$ser/instances?limit=1&offset=$pos")" = 200 ]; then
  got=$(tp_get "$TP20_HTTP" "/api/v1/series/$ser/instances?limit=1&offset=$pos" |
    "$TP_PY" -c 'import json,sys; print(json.dumps(json.load(sys.stdin)["instances"]))')
  case "$got" in *"\"$sop\""*) ;; *) tp_fail "series/$ser/instances?limit=1&offset=$pos does not answer $sop: $got" ;; esac
fi

# the 5 MB file: both servers answer the dataset that was pushed
if [ "$(tp_code "$TP20_HTTP" "$(cat "$P/file.tetrapacs")")" = 200 ]; then
  tp_get "$TP20_HTTP" "$(cat "$P/file.tetrapacs")" > "$TP_TMP/big.tetrapacs.dcm"
  tp_dcm_same "$TP_TMP/big.tetrapacs.dcm" "$LOAD/s$(printf '%03d' $STUDIES)/99/big.dcm" || tp_fail "tetrapacs' file of $BIG_SOP differs from the one pushed"
fi
curl -fsS "http://127.0.0.1:$OR_HTTP$(cat "$P/file.orthanc")" > "$TP_TMP/big.orthanc.dcm"
tp_dcm_same "$TP_TMP/big.orthanc.dcm" "$LOAD/s$(printf '%03d' $STUDIES)/99/big.dcm" || tp_fail "Orthanc's file of $BIG_SOP differs from the one pushed"
tp_log "5 MB file: tetrapacs $(stat -c %s "$TP_TMP/big.tetrapacs.dcm" 2>/dev/null || echo -) bytes, Orthanc $(stat -c %s "$TP_TMP/big.orthanc.dcm") bytes, same dataset as pushed"

# --- one wrk run: RPS P50 P99 MBS CPU (server CPU us per request) WCPU (wrk's) ERR keyed by "route,server"
declare -A RPS P50 P99 MBS CPU WCPU ERR NOTE
proc_cpu() { awk -v tk="$(getconf CLK_TCK)" '{print ($14 + $15) / tk}' "/proc/$1/stat" 2>/dev/null || echo 0; }
wrk_run() { # KEY PORT PID PATHS DURATION OUT: wrk's user+system CPU seconds into OUT.cpu
  local key=$1 port=$2 pid=$3 paths=$4 dur=$5 out=$6 TIMEFORMAT='%U %S' rc=0
  { time TP_BENCH_PATHS=$paths TP_BENCH_TOKEN=$TOKEN TP_BENCH_OUT=$out \
    wrk -t"$THREADS" -c"$CONNS" -d"${dur}s" --timeout 10s -s "$LUA" "http://127.0.0.1:$port" > "$out.log" 2>&1 || rc=$?; } 2> "$out.time"
  [ $rc = 0 ] || { cat "$out.log" >&2; tp_fail "wrk failed for $key"; }
  awk '{print $1 + $2}' "$out.time" > "$out.cpu"
}
measure() { # ROUTE SERVER PORT PID [TAG]: probe, warm up, measure into the arrays under ROUTE,SERVER[TAG]
  local route=$1 server=$2 port=$3 pid=$4 key=$1,$2${5:-} paths=$P/$1.$2 code c0 c1 out perf_pid=
  code=$(tp_code "$port" "$(head -n1 "$paths")")
  if [ "$code" != 200 ]; then
    NOTE[$key]="not available (HTTP $code)"; tp_log "$key: $(head -n1 "$paths") answers $code: not available"; return 0
  fi
  wrk_run "$key" "$port" "$pid" "$paths" "$WARM" "$TP_TMP/warm.$key"
  if [ -n "${BENCH_PERF:-}" ] && [ "$key" = studies,tetrapacs-a ]; then
    mkdir -p "$BENCH_PERF"
    perf record -q -g -p "$pid" -o "$BENCH_PERF/tetrapacsd-studies.data" > /dev/null 2>&1 &
    perf_pid=$!
  fi
  out=$TP_TMP/wrk.$key
  c0=$(proc_cpu "$pid")
  wrk_run "$key" "$port" "$pid" "$paths" "$DUR" "$out"
  c1=$(proc_cpu "$pid")
  if [ -n "$perf_pid" ]; then kill -INT "$perf_pid"; wait "$perf_pid" || true; fi
  local -A v=()
  while read -r k x; do v[$k]=$x; done < "$out"
  RPS[$key]=$(awk -v n="${v[requests]}" -v d="${v[duration_us]}" 'BEGIN {printf "%.0f", n / (d / 1e6)}')
  P50[$key]=$(awk -v x="${v[p50_us]}" 'BEGIN {printf "%.2f", x / 1000}')
  P99[$key]=$(awk -v x="${v[p99_us]}" 'BEGIN {printf "%.2f", x / 1000}')
  MBS[$key]=$(awk -v b="${v[bytes]}" -v d="${v[duration_us]}" 'BEGIN {printf "%.1f", b / 1048576 / (d / 1e6)}')
  CPU[$key]=$(awk -v a="$c0" -v b="$c1" -v n="${v[requests]}" 'BEGIN {printf "%.0f", (b - a) * 1e6 / n}')
  WCPU[$key]=$(awk -v n="${v[requests]}" '{printf "%.0f", $1 * 1e6 / n}' "$out.cpu")
  ERR[$key]=$((v[err_connect] + v[err_read] + v[err_write] + v[err_status] + v[err_timeout]))
  if [ "${ERR[$key]}" != 0 ]; then
    NOTE[$key]="errors:"
    for x in status connect read write timeout; do
      [ "${v[err_$x]}" = 0 ] || NOTE[$key]+=" ${v[err_$x]} $x"  # wrk's counts: read = the peer closed or reset
    done
    NOTE[$key]=${NOTE[$key]/ status/ non-2xx}
  fi
  tp_log "$key: ${RPS[$key]} req/s, p50 ${P50[$key]} ms, p99 ${P99[$key]} ms, ${MBS[$key]} MB/s, server CPU ${CPU[$key]} us/req, wrk CPU ${WCPU[$key]} us/req${NOTE[$key]:+, ${NOTE[$key]}}"
}

n=$(tp_get "$TP20_HTTP" "$(tail -n1 "$P/studies_nc.tetrapacs")" | "$TP_PY" -c 'import json,sys; print(json.load(sys.stdin)["total"])' || echo -)
[ "$n" = "$STUDIES" ] || tp_log "the uncached study list's query matches $n studies, not $STUDIES"
# combine KEY RUN_KEY...: KEY's figures are the means of the runs' (every run measured, else KEY is
# "not available" with the first run's note); a run's errors noted with its number
combine() {
  local k=$1 x r i; shift
  for r in "$@"; do
    [ -n "${RPS[$r]:-}" ] || { NOTE[$k]=${NOTE[$1]:-${NOTE[$r]:-}}; return 0; }
  done
  for x in RPS P50 P99 MBS CPU WCPU; do
    local -n arr=$x
    arr[$k]=$(for r in "$@"; do echo "${arr[$r]}"; done | awk '{s += $1} END {printf "%.4f", s / NR}')
  done
  RPS[$k]=$(printf '%.0f' "${RPS[$k]}"); CPU[$k]=$(printf '%.0f' "${CPU[$k]}"); WCPU[$k]=$(printf '%.0f' "${WCPU[$k]}")
  P50[$k]=$(printf '%.2f' "${P50[$k]}"); P99[$k]=$(printf '%.2f' "${P99[$k]}"); MBS[$k]=$(printf '%.1f' "${MBS[$k]}")
  i=0
  for r in "$@"; do
    i=$((i + 1))
    [ -z "${NOTE[$r]:-}" ] || NOTE[$k]="${NOTE[$k]:+${NOTE[$k]}; }run $i ${NOTE[$r]}"
  done
}
# each route on both servers in the order tetrapacs, Orthanc, Orthanc, tetrapacs: each side's row is
# the mean of its two runs, so that a drift of the shared machine's speed during the four cancels
ROUTES=(studies series instance file)
for r in "${ROUTES[@]}"; do
  measure "$r" tetrapacs "$TP20_HTTP" "$TP20_PID" -a
  measure "$r" orthanc "$OR_HTTP" "$OR_PID" -a
  measure "$r" orthanc "$OR_HTTP" "$OR_PID" -b
  measure "$r" tetrapacs "$TP20_HTTP" "$TP20_PID" -b
  combine "$r,tetrapacs" "$r,tetrapacs-a" "$r,tetrapacs-b"
  combine "$r,orthanc" "$r,orthanc-a" "$r,orthanc-b"
  [ $r != studies ] || measure studies_nc tetrapacs "$TP20_HTTP" "$TP20_PID"
done

# --- tetrapacsd at PREFILL instances: a consistent copy of the 20k index (sqlite3 .backup of the
# running server's), the same files (hard links), extended by tp_idxfill; the study list measured
# beside the 20k server in the order 20k, 1M, 1M, 20k, BENCH_1M_ROUNDS (4) times with runs of
# BENCH_1M_DURATION (6) s (a drift of the machine's speed that is linear within a round cancels),
# the mean of each side's runs
kill -STOP "$OR_PID"  # Orthanc idles from here on: nothing of it runs beside the two tetrapacsd
D1M=$TP_TMP/tp1m; mkdir -p "$D1M"
sqlite3 "$DATA/index.sqlite" ".backup '$D1M/index.sqlite'"
cp -al "$DATA/dicom" "$D1M/dicom"
TP_ROOT=$TP_ROOT "$TP_TOOLS/tp_idxfill" "$D1M" $((PREFILL - N_INST)) | tail -n1
sync
tp_start_server "$D1M" --http-auth $AUTH --log-level warn
TP1M_PID=$TP_SERVER_PID TP1M_HTTP=$TP_HTTP_PORT
tp_log "tetrapacsd on $(tp_sql "$D1M" 'SELECT count(*) FROM instances') instances: pid $TP1M_PID, HTTP $TP1M_HTTP"
cp "$P/studies.tetrapacs" "$P/studies.tetrapacs1M"
# ROUNDS_1M rounds of short runs (DUR_1M s, 1 s of warm-up): the other work on a shared machine
# changes its load within seconds, so many short alternations average it out better than few long
runs20=() runs1m=()
SAVE_DUR=$DUR SAVE_WARM=$WARM DUR=$DUR_1M WARM=1
for ((t = 1; t <= ROUNDS_1M; t++)); do
  measure studies tetrapacs "$TP20_HTTP" "$TP20_PID" -r${t}a
  measure studies tetrapacs1M "$TP1M_HTTP" "$TP1M_PID" -r${t}a
  measure studies tetrapacs1M "$TP1M_HTTP" "$TP1M_PID" -r${t}b
  measure studies tetrapacs "$TP20_HTTP" "$TP20_PID" -r${t}b
  runs20+=(studies,tetrapacs-r${t}a studies,tetrapacs-r${t}b) runs1m+=(studies,tetrapacs1M-r${t}a studies,tetrapacs1M-r${t}b)
done
DUR=$SAVE_DUR WARM=$SAVE_WARM
combine studies,tetrapacs20k "${runs20[@]}"
combine studies,tetrapacs1M "${runs1m[@]}"
for r in studies_nc series instance file; do cp "$P/$r.tetrapacs" "$P/$r.tetrapacs1M"; measure "$r" tetrapacs1M "$TP1M_HTTP" "$TP1M_PID"; done
kill -CONT "$OR_PID"

# --- the table
avg() { awk -v a="$1" -v b="$2" 'BEGIN {if (a != "" && b != "") printf "%.0f", (a + b) / 2}'; }
ratio() { awk -v a="$1" -v b="$2" 'BEGIN {if (a != "" && b > 0) printf "%.2f", a / b; else print "n/a"}'; }
bar() { # VALUE OP LIMIT
  [ "$1" = n/a ] || [ -z "$1" ] && { echo "not available"; return; }
  awk -v v="$1" -v op="$2" -v m="$3" 'BEGIN {ok = (op == ">=") ? (v + 0 >= m) : (v + 0 <= m); print ok ? "met" : "NOT MET"}'
}
ROW='| %-10s | %-13s | %-52s | %10s | %8s | %8s | %7s | %8s | %8s |\n'
desc() { # ROUTE SERVER
  case "$1,$2" in
    studies,tetrapacs*) echo "GET /api/v1/studies?limit=100" ;;  studies,orthanc) echo "GET /studies?expand" ;;
    studies_nc,*) echo "GET /api/v1/studies?limit=100&StudyDate=(64 ranges)" ;;
    series,tetrapacs*) echo "GET /api/v1/studies/{uid}/series" ;;  series,orthanc) echo "GET /studies/{id}/series" ;;
    instance,tetrapacs*) if grep -q offset= "$P/instance.tetrapacs"; then echo "GET /api/v1/series/{uid}/instances?limit=1&offset=N"
                         else echo "GET /api/v1/instances/{uid}"; fi ;;
    instance,orthanc) echo "GET /instances/{id}" ;;
    file,tetrapacs*) echo "GET /api/v1/instances/{uid}/file (5 MB)" ;; file,orthanc) echo "GET /instances/{id}/file (5 MB)" ;;
  esac
}
row() { # KEY (route,server[tag]) LABEL
  local k=$1 r=${1%%,*} s=${1#*,}
  if [ -n "${RPS[$k]:-}" ]; then
    printf "$ROW" "$r" "$2" "$(desc "$r" "${s%-*}")" "${RPS[$k]}" "${P50[$k]}" "${P99[$k]}" "${MBS[$k]}" "${CPU[$k]}" "${WCPU[$k]}"
  else
    printf "$ROW" "$r" "$2" "$(desc "$r" "${s%-*}")" - - - - - -
  fi
  [ -z "${NOTE[$k]:-}" ] || printf "$ROW" '' '' "  ^ ${NOTE[$k]}" '' '' '' '' '' 
}
{
  echo
  echo "bench-api $(date -u '+%Y-%m-%d %H:%M UTC') on $(hostname), $(nproc) cores (load average at the start $LOAD0, at the end $(cut -d' ' -f1-3 /proc/loadavg));" \
    "$N_INST instances in $STUDIES studies in each server; wrk -t$THREADS -c$CONNS ${DUR}s per run (20k/1M: ${DUR_1M}s), loopback;" \
    "tetrapacsd auth $AUTH, Orthanc $("$ORTHANC" --version | head -n1 | cut -d' ' -f2)"
  printf "$ROW" route server request requests/s 'p50 ms' 'p99 ms' 'MB/s' 'CPU us/r' 'wrk us/r'
  printf '|%s|%s|%s|%s|%s|%s|%s|%s|%s|\n' ------------ --------------- ------------------------------------------------------ \
    ------------ ---------- ---------- --------- ---------- ----------
  for r in "${ROUTES[@]}"; do
    row "$r,tetrapacs" tetrapacs; row "$r,orthanc" Orthanc
    [ $r != studies ] || row "studies_nc,tetrapacs" "tetrapacs"
  done
  row "studies,tetrapacs20k" "tetrapacs 20k"; row "studies,tetrapacs1M" "tetrapacs 1M"
  for r in studies_nc series instance file; do row "$r,tetrapacs1M" "tetrapacs 1M"; done
  echo "(CPU us/r: the server's user+system CPU per request during the row; wrk us/r: the load generator's. Rows of both servers: the mean" \
    "of two runs, tetrapacs, Orthanc, Orthanc, tetrapacs; 20k/1M study list: the mean of $((2 * ROUNDS_1M)) runs, 20k, 1M, 1M, 20k, $ROUNDS_1M times;" \
    "1M rows: an index of $(tp_sql "$D1M" 'SELECT count(*) FROM instances') instances; each run is logged above)"
  echo
  echo "ratios tetrapacs/Orthanc (requests/s; p99 Orthanc/tetrapacs):"
  for r in "${ROUTES[@]}"; do
    echo "  $r: $(ratio "${RPS[$r,tetrapacs]:-}" "${RPS[$r,orthanc]:-}")x requests/s," \
      "p99 $(ratio "${P99[$r,orthanc]:-}" "${P99[$r,tetrapacs]:-}")x lower"
  done
  s20=${RPS[studies,tetrapacs20k]:-}
  s1m=${RPS[studies,tetrapacs1M]:-}
  r1m=$(ratio "$s1m" "$s20")
  echo "  study list 1M/20k: $s1m / $s20 requests/s = $r1m; server CPU per request" \
    "$(ratio "${CPU[studies,tetrapacs1M]:-}" "${CPU[studies,tetrapacs20k]:-}")x"
  echo "  study list past the answer cache (studies_nc) 1M/20k:" \
    "$(ratio "${RPS[studies_nc,tetrapacs1M]:-}" "${RPS[studies_nc,tetrapacs]:-}"); against Orthanc at 20k:" \
    "$(ratio "${RPS[studies_nc,tetrapacs]:-}" "${RPS[studies,orthanc]:-}")x"
  echo
  echo "bars (issue 15):"
  echo "  study list >= 5,000 requests/s: ${RPS[studies,tetrapacs]:-n/a}: $(bar "${RPS[studies,tetrapacs]:-n/a}" '>=' 5000)"
  echo "  study list p99 <= 20 ms: ${P99[studies,tetrapacs]:-n/a} ms: $(bar "${P99[studies,tetrapacs]:-n/a}" '<=' 20)"
  r=$(ratio "${RPS[studies,tetrapacs]:-}" "${RPS[studies,orthanc]:-}")
  echo "  study list >= 10x Orthanc: ${r}x: $(bar "$r" '>=' 10)"
  echo "  study list at 1M >= 0.8x of itself at 20k: $r1m: $(bar "$r1m" '>=' 0.8)"
  r=$(ratio "${MBS[file,tetrapacs]:-}" "${MBS[file,orthanc]:-}")
  echo "  download >= Orthanc's throughput: ${MBS[file,tetrapacs]:-n/a} / ${MBS[file,orthanc]:-n/a} MB/s = ${r}x: $(bar "$r" '>=' 1)"
} | tee "$CACHE/last-table.txt"
