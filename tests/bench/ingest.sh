#!/usr/bin/env bash
# bench-ingest (issue 2): C-STORE ingestion throughput, side by side in one run on loopback, same load:
#   tetrapacsd (durable: fsync + rename + SQLite commit before Success; indexed), DCMTK storescp
#   writing files (-od, --fork: one process per association, no fsync, no index), and Orthanc
#   (private config and storage dir), each started fresh for every case;
# load: BENCH_N (1000) CT instances 512x512 16-bit uncompressed: the ct-abdomen slices decompressed with
#   `gdcmconv --raw`, copied with a new SOP Instance UID each and a new Series UID per 20-slice copy,
#   prepared once in /tmp/tp-bench-ingest (BENCH_CACHE);
# senders: DCMTK storescu as is ("default") and with TCP_NODELAY=1 in its environment ("nodelay");
#   one association (one storescu, all files) and 4 concurrent (4 storescu, N/4 files each);
# plus tetrapacsd on an index pre-filled with 1,000,000 instances by tp_idxfill (BENCH_PREFILL), run
#   beside the same server on an empty index (tetrapacs-0) in the order empty, 1M, 1M, empty, twice
#   (each kind's four runs reported together), so that the 1M/empty ratio compares rates measured
#   in the same minutes; tetrapacsd's own cases run before and after their peers' (reported
#   together, each run logged); and
#   storescp --ignore (one process, receives and discards) as the CPU floor of the DICOM transport.
#   tetrapacsd with `--sync filesystem` (tetrapacs-fs: one syncfs per instance instead of two fsyncs).
# Each row also has the CPU per instance (user+system, ms) of the receiver (with its reaped children)
#   and of the senders (/usr/bin/time), how many cores they kept busy together, and the disk writes
#   and device flushes completed per instance (/proc/diskstats of the disk under TP_TMP: on a quiet
#   machine, the receiver's); the ratios end with the 4-association CPU ceiling (cores / CPU per
#   instance).
# BENCH_PREPARE_ONLY=1 only prepares the cache (load and pre-filled index); BENCH_CASES="KIND,MODE,ASSOC ..."
#   runs only those cases (rows only, no ratios), for before/after comparisons; BENCH_PERF=DIR records
#   each tetrapacsd case with `perf record -g` into DIR.
# Prints a table (receiver, sender, associations, instances/s, MB/s, stored) and the ratios against
# the issue's bars. A benchmark, not a test: figures depend on the machine and its load.
set -euo pipefail
. "$(dirname "$0")/../lib.sh"

N=${BENCH_N:-1000}
CACHE=${BENCH_CACHE:-/tmp/tp-bench-ingest}
ORTHANC=${TP_ORTHANC:-/usr/sbin/Orthanc}
PREFILL=${BENCH_PREFILL:-1000000}
[ -x "$TP_TOOLS/tp_idxfill" ] || tp_fail "$TP_TOOLS/tp_idxfill not built"
[ $((N % 4)) = 0 ] || tp_fail "BENCH_N must be a multiple of 4"
echo "bench-ingest: $(date -u '+%Y-%m-%d %H:%M UTC') on $(hostname), $(nproc) cores; $N instances; load average $(cut -d' ' -f1-3 /proc/loadavg)"

# --- the load, prepared once
LOAD=$CACHE/load-$N
if [ ! -f "$LOAD/.done" ]; then
  tp_log "preparing $N uncompressed CT instances in $LOAD"
  rm -rf "$CACHE/raw" "$LOAD"; mkdir -p "$CACHE/raw" "$LOAD"
  for f in "$TP_SHARED"/ct-abdomen/dicom/*.dcm; do gdcmconv --raw "$f" "$CACHE/raw/$(basename "$f")"; done
  raw=("$CACHE"/raw/*.dcm)
  root=1.2.826.0.1.3680043.10.9998.$(date +%s)
  for ((k = 0; k * ${#raw[@]} < N; k++)); do
    batch=()
    for ((j = 0; j < ${#raw[@]} && k * ${#raw[@]} + j < N; j++)); do
      out=$LOAD/$(printf '%05d' $((k * ${#raw[@]} + j + 1))).dcm
      cp "${raw[j]}" "$out"; batch+=("$out")
    done
    chmod u+w "${batch[@]}"
    dcmodify -q -nb -gin -m "(0020,000e)=$root.$((k + 1))" "${batch[@]}"
  done
  touch "$LOAD/.done"
fi
files=("$LOAD"/*.dcm)
[ ${#files[@]} = "$N" ] || tp_fail "load has ${#files[@]} files, expected $N"
[ "$(tp_dcm_tag "${files[0]}" 0002,0010)" = 1.2.840.10008.1.2.1 ] || tp_fail "load is not uncompressed"
bytes=$(cat "${files[@]}" | wc -c)
MB=$(awk -v b="$bytes" 'BEGIN {printf "%.1f", b / 1048576}')
tp_log "load: $N files, $MB MiB, $(tp_dcm_tag "${files[0]}" 0028,0010)x$(tp_dcm_tag "${files[0]}" 0028,0011)"

# --- the 1M-instance index, prepared once per schema version: an index of an older version would
# be migrated at every start of the case and measured as an upgraded one (an older cache, 470 MB,
# is removed)
SCHEMA_V=$(sed -n 's/^PRAGMA user_version = \([0-9]*\);.*/\1/p' "$TP_ROOT/schema.sql")
[ -n "$SCHEMA_V" ] || tp_fail "no PRAGMA user_version in $TP_ROOT/schema.sql"
IDX1M=$CACHE/idx-$PREFILL-v$SCHEMA_V
if [ ! -f "$IDX1M/.done" ]; then
  rm -rf "$CACHE/idx-$PREFILL" "$CACHE/idx-$PREFILL"-v*
  TP_ROOT=$TP_ROOT "$TP_TOOLS/tp_idxfill" "$IDX1M" "$PREFILL"
  touch "$IDX1M/.done"
fi

[ -z "${BENCH_PREPARE_ONLY:-}" ] || exit 0   # only fill the cache
# On ext4 without a journal the inode allocator skips every inode freed in the last 60 s, or 360 s
# while its inode table block is dirty (recently_deleted(), one check per freed inode on every new
# file): a test run's `rm -rf` just before the bench made creating each instance's file 20% of
# tetrapacsd's CPU. sync writes those blocks, so only the last minute's deletions still count.
sync
[ -x "$TP_BIN/tetrapacsd" ] || tp_fail "$TP_BIN/tetrapacsd not built"

LOAD0=$(cut -d' ' -f1-3 /proc/loadavg)
declare -A RATE MBS STORED RCPU SCPU BUSY TOTAL_N ACC_N ACC_STORED ACC_T ACC_R ACC_S ACC_W ACC_F DWR DFL
ROW_FMT='| %-13s | %-7s | %5s | %11s | %7s | %9s | %12s | %11s | %10s | %10s | %8s |\n'
print_header() {
  printf "$ROW_FMT" receiver sender assoc instances/s MB/s stored 'recv CPU ms' 'send CPU ms' 'cores busy' \
    'disk wr/i' 'flush/i'
}
print_row() { # KIND,MODE,ASSOC
  local k=$1 kk km ka
  IFS=, read -r kk km ka <<< "$k"
  printf "$ROW_FMT" "$kk" "$km" "$ka" "${RATE[$k]}" "${MBS[$k]}" "${STORED[$k]}/${TOTAL_N[$k]}" "${RCPU[$k]}" \
    "${SCPU[$k]}" "${BUSY[$k]}" "${DWR[$k]:--}" "${DFL[$k]:--}"
}
RECV_PID=
RECV_PORT=
RECV_AET=
RECV_DIR=

start_receiver() { # KIND: sets RECV_PID, RECV_PORT, RECV_AET, RECV_DIR
  local kind=$1 i
  # every receiver starts with nothing of the previous one's left to write back: storescp does
  # not fsync, and the kernel would write its 500 MB out during the next case, beside that
  # receiver's own flushes
  sync
  RECV_DIR=$TP_TMP/recv
  rm -rf "$RECV_DIR"; mkdir -p "$RECV_DIR"
  case "$kind" in
    tetrapacs|tetrapacs-0|tetrapacs-1M|tetrapacs-fs)
      mkdir -p "$RECV_DIR/data"
      # the copy written out before the start, as an index in use is: its 470 MB of write-back
      # during the case took the device from the receiver's flushes (its interrupts, the CPU).
      # The empty-index reference gets a copy of the same bytes beside its data directory (not
      # an index): on this VM a case right after writing 470 MB there costs 20-90 % more CPU per
      # instance whatever the file is (measured with a plain file in place of the index), so
      # only the same copy on both sides leaves the index's own cost in the ratio
      case "$kind" in
        tetrapacs-1M) cp "$IDX1M"/index.sqlite* "$RECV_DIR/data/"; sync ;;
        tetrapacs-0) cp "$IDX1M"/index.sqlite "$RECV_DIR/ballast"; sync ;;
      esac
      local sync=file; [ "$kind" = tetrapacs-fs ] && sync=filesystem
      tp_start_server "$RECV_DIR/data" --log-level warn --sync $sync
      RECV_PID=$TP_SERVER_PID RECV_PORT=$TP_DICOM_PORT RECV_AET=TETRAPACS ;;
    storescp|storescp-null)
      RECV_PORT=$(tp_free_port) RECV_AET=STORESCP
      mkdir -p "$RECV_DIR/out"
      if [ "$kind" = storescp ]; then
        storescp --fork -aet STORESCP -od "$RECV_DIR/out" "$RECV_PORT" > "$RECV_DIR/log" 2>&1 &
      else # one process (no per-association start-up), discarding, not stalled (TCP_NODELAY)
        TCP_NODELAY=1 storescp --ignore -aet STORESCP -od "$RECV_DIR/out" "$RECV_PORT" > "$RECV_DIR/log" 2>&1 &
      fi
      RECV_PID=$!
      for i in $(seq 100); do echoscu -aec STORESCP 127.0.0.1 "$RECV_PORT" 2>/dev/null && break; sleep 0.1; done ;;
    orthanc)
      RECV_PORT=$(tp_free_port) RECV_AET=ORTHANC
      local http; http=$(tp_free_port)
      mkdir -p "$RECV_DIR/db"
      cat > "$RECV_DIR/orthanc.json" <<EOF
{ "Name": "bench", "StorageDirectory": "$RECV_DIR/db", "IndexDirectory": "$RECV_DIR/db",
  "StorageCompression": false, "HttpPort": $http, "DicomPort": $RECV_PORT, "DicomAet": "ORTHANC",
  "RemoteAccessAllowed": false, "AuthenticationEnabled": false, "Plugins": [], "SaveJobs": false,
  "DicomAlwaysAllowEcho": false, "DicomAlwaysAllowStore": false, "DicomCheckModalityHost": true,
  "DicomModalities": { "bench": [ "STORESCU", "127.0.0.1", 104 ] } }
EOF
      "$ORTHANC" "$RECV_DIR/orthanc.json" > "$RECV_DIR/log" 2>&1 &
      RECV_PID=$!
      ORTHANC_HTTP=$http
      for i in $(seq 300); do curl -fsS "http://127.0.0.1:$http/system" > /dev/null 2>&1 && break; sleep 0.1; done ;;
  esac
  TP_PIDS+=("$RECV_PID")
}

count_stored() { # KIND
  case "$1" in
    tetrapacs|tetrapacs-0|tetrapacs-fs) tp_sql "$RECV_DIR/data" 'SELECT count(*) FROM instances' ;;
    tetrapacs-1M) echo $(($(tp_sql "$RECV_DIR/data" 'SELECT count(*) FROM instances') - PREFILL)) ;;
    storescp|storescp-null) find "$RECV_DIR/out" -type f | wc -l ;;
    orthanc) curl -fsS "http://127.0.0.1:$ORTHANC_HTTP/statistics" | "$TP_PY" -c 'import json,sys; print(json.load(sys.stdin)["CountInstances"])' ;;
  esac
}

# A case's files are removed only at the end of the run (with TP_TMP): on ext4 without a journal,
# creating a file skips every inode freed in the last seconds (recently_deleted() in the inode
# allocator, one check per freed inode), so removing 1000 files right before the next case made
# that case's file creation cost more CPU than its own work.
DONE_N=0
stop_receiver() {
  kill -TERM "$RECV_PID" 2>/dev/null || true
  wait "$RECV_PID" 2>/dev/null || true
  sleep 0.2
  DONE_N=$((DONE_N + 1))
  rm -f "$RECV_DIR"/data/index.sqlite* "$RECV_DIR/ballast"  # a few inodes; the 1M index copy is 470 MB
  mv "$RECV_DIR" "$TP_TMP/done.$DONE_N"
}

# The disk under the receivers' data: writes and flushes completed (/proc/diskstats fields 8 and
# 19), per instance in the table; on a quiet machine they are the receiver's (and the WAL's).
DISK=$(lsblk -no PKNAME "$(findmnt -no SOURCE -T "$TP_TMP" 2>/dev/null)" 2>/dev/null | head -n1 || true)
[ -n "$DISK" ] || DISK=$(basename "$(findmnt -no SOURCE -T "$TP_TMP" 2>/dev/null)" 2>/dev/null || true)
disk_io() { awk -v d="$DISK" '$3 == d {print $8, ($19 == "" ? 0 : $19); f = 1} END {if (!f) print "0 0"}' /proc/diskstats; }

proc_cpu() { # PID: user+system CPU seconds of the process and its reaped children (storescp --fork)
  awk -v tk="$(getconf CLK_TCK)" '{print ($14 + $15 + $16 + $17) / tk}' "/proc/$1/stat" 2>/dev/null || echo 0
}

run_case() { # KIND MODE(default|nodelay) ASSOC(1|4)
  local kind=$1 mode=$2 assoc=$3 t0 t1 i per pids=() env=() c0 c1 scpu
  [ "$mode" = nodelay ] && env=(TCP_NODELAY=1)
  start_receiver "$kind"
  per=$((N / assoc))
  rm -f "$TP_TMP"/storescu.*.time
  local perf_pid=
  if [ -n "${BENCH_PERF:-}" ] && [ "${kind%%-*}" = tetrapacs ]; then  # BENCH_PERF=DIR: perf record of the receiver
    mkdir -p "$BENCH_PERF"
    perf record -q -g -p "$RECV_PID" -o "$BENCH_PERF/$kind-$mode-$assoc.data" > /dev/null 2>&1 &
    perf_pid=$!
    sleep 0.5
  fi
  local io0 io1
  io0=$(disk_io)
  c0=$(proc_cpu "$RECV_PID")
  t0=$(date +%s.%N)
  for ((i = 0; i < assoc; i++)); do
    env "${env[@]}" /usr/bin/time -f '%U %S' -o "$TP_TMP/storescu.$i.time" \
      storescu -aec "$RECV_AET" 127.0.0.1 "$RECV_PORT" "${files[@]:i*per:per}" > "$TP_TMP/storescu.$i.log" 2>&1 &
    pids+=($!)
  done
  for i in "${pids[@]}"; do wait "$i" || true; done
  t1=$(date +%s.%N)
  c1=$(proc_cpu "$RECV_PID")
  io1=$(disk_io)
  if [ -n "$perf_pid" ]; then kill -INT "$perf_pid"; wait "$perf_pid" || true; fi
  local k=$kind,$mode,$assoc stored w0 f0 w1 f1
  stored=$(count_stored "$kind")
  stop_receiver
  scpu=$(cat "$TP_TMP"/storescu.*.time | awk '{s += $1 + $2} END {print s + 0}')
  # a case run more than once (the ABBA pairs below, or BENCH_CASES) is reported as its runs
  # together: instances over total time, CPU over total instances
  ACC_N[$k]=$(( ${ACC_N[$k]:-0} + N )); ACC_STORED[$k]=$(( ${ACC_STORED[$k]:-0} + stored ))
  ACC_T[$k]=$(awk -v x="${ACC_T[$k]:-0}" -v a="$t0" -v b="$t1" 'BEGIN {print x + b - a}')
  ACC_R[$k]=$(awk -v x="${ACC_R[$k]:-0}" -v a="$c0" -v b="$c1" 'BEGIN {print x + b - a}')
  ACC_S[$k]=$(awk -v x="${ACC_S[$k]:-0}" -v s="$scpu" 'BEGIN {print x + s}')
  read -r w0 f0 <<< "$io0"; read -r w1 f1 <<< "$io1"
  ACC_W[$k]=$(( ${ACC_W[$k]:-0} + w1 - w0 )); ACC_F[$k]=$(( ${ACC_F[$k]:-0} + f1 - f0 ))
  DWR[$k]=$(awk -v n="${ACC_N[$k]}" -v w="${ACC_W[$k]}" 'BEGIN {printf "%.2f", w / n}')
  DFL[$k]=$(awk -v n="${ACC_N[$k]}" -v f="${ACC_F[$k]}" 'BEGIN {printf "%.2f", f / n}')
  STORED[$k]=${ACC_STORED[$k]}
  TOTAL_N[$k]=${ACC_N[$k]}
  RATE[$k]=$(awk -v n="${ACC_N[$k]}" -v t="${ACC_T[$k]}" 'BEGIN {printf "%.1f", n / t}')
  MBS[$k]=$(awk -v m="$MB" -v r="${ACC_N[$k]}" -v n="$N" -v t="${ACC_T[$k]}" 'BEGIN {printf "%.1f", m * r / n / t}')
  RCPU[$k]=$(awk -v n="${ACC_N[$k]}" -v c="${ACC_R[$k]}" 'BEGIN {printf "%.2f", c * 1000 / n}')
  SCPU[$k]=$(awk -v n="${ACC_N[$k]}" -v s="${ACC_S[$k]}" 'BEGIN {printf "%.2f", s * 1000 / n}')
  BUSY[$k]=$(awk -v t="${ACC_T[$k]}" -v r="${ACC_R[$k]}" -v s="${ACC_S[$k]}" 'BEGIN {printf "%.2f", (r + s) / t}')
  tp_log "$kind $mode x$assoc (this run): $(awk -v n="$N" -v a="$t0" -v b="$t1" 'BEGIN {printf "%.1f", n / (b - a)}') inst/s," \
    "stored $stored/$N, CPU ms/instance receiver $(awk -v n="$N" -v a="$c0" -v b="$c1" 'BEGIN {printf "%.2f", (b - a) * 1000 / n}')" \
    "senders $(awk -v n="$N" -v s="$scpu" 'BEGIN {printf "%.2f", s * 1000 / n}')"
  [ "${ACC_N[$k]}" = "$N" ] || tp_log "$kind $mode x$assoc (its ${ACC_N[$k]} instances so far): ${RATE[$k]} inst/s, CPU ms/instance receiver ${RCPU[$k]} senders ${SCPU[$k]}"
}

if [ -n "${BENCH_CASES:-}" ]; then
  # only the cases named (e.g. BENCH_CASES="tetrapacs,default,4 tetrapacs-1M,default,1"), each
  # printed as a row; no ratios (a development comparison, A/B/A on the same load)
  for k in $BENCH_CASES; do IFS=, read -r kk km ka <<< "$k"; run_case "$kk" "$km" "$ka"; done
  echo
  print_header
  for k in $BENCH_CASES; do print_row "$k"; done | awk '!seen[$0]++'
  exit 0
fi
for mode in default nodelay; do
  for assoc in 1 4; do
    # tetrapacsd runs before and after its peers and its row is the two runs together: its rate
    # follows the machine's speed of the minute (CPU and disk bound), the peers' hardly (stalled
    # ~40 ms per instance by delayed ACKs), so one short run would sample one minute only
    for kind in tetrapacs storescp orthanc tetrapacs; do run_case $kind $mode $assoc; done
  done
  # the 1M-index bar compares two rates of one association, which drift with the machine's speed
  # over minutes: so the empty-index reference (tetrapacs-0, the same server on an empty index)
  # runs right beside the 1M-index case, in the order empty, 1M, 1M, empty, twice (ABBA ABBA: a
  # drift that is linear in time cancels, and a step in the machine's speed counts half as much
  # as in one ABBA), each kind's four runs taken together
  for kind in tetrapacs-0 tetrapacs-1M tetrapacs-1M tetrapacs-0 tetrapacs-0 tetrapacs-1M tetrapacs-1M tetrapacs-0; do
    run_case $kind $mode 1
  done
done
# the CPU floor of the transport: storescp receiving and discarding (--ignore), one association
run_case storescp-null default 1
# the other durability mode (--sync filesystem: one syncfs per instance instead of two fsyncs)
run_case tetrapacs-fs default 1
run_case tetrapacs-fs default 4

ratio() { awk -v a="$1" -v b="$2" 'BEGIN {if (b > 0) printf "%.2f", a / b; else print "n/a"}'; }
bar() { awk -v r="$1" -v m="$2" 'BEGIN {print (r + 0 >= m) ? "meets" : "BELOW"}'; }
{
  echo
  echo "bench-ingest $(date -u '+%Y-%m-%d %H:%M UTC') (load average at the start $LOAD0), $N x $(tp_dcm_tag "${files[0]}" 0028,0010)x$(tp_dcm_tag "${files[0]}" 0028,0011) 16-bit CT ($MB MiB), loopback, $(nproc) cores"
  print_header
  printf '|%s|%s|%s|%s|%s|%s|%s|%s|%s|%s|%s|\n' --------------- --------- ------- ------------- --------- ----------- \
    -------------- ------------- ------------ ------------ ----------
  for mode in default nodelay; do
    for assoc in 1 4; do
      for kind in tetrapacs storescp orthanc; do print_row "$kind,$mode,$assoc"; done
    done
    for kind in tetrapacs-0 tetrapacs-1M; do print_row "$kind,$mode,1"; done
  done
  for k in storescp-null,default,1 tetrapacs-fs,default,1 tetrapacs-fs,default,4; do print_row "$k"; done
  echo
  echo "ratios (bar):"
  for mode in default nodelay; do
    for assoc in 1 4; do
      r=$(ratio "${RATE[tetrapacs,$mode,$assoc]}" "${RATE[storescp,$mode,$assoc]}")
      m=1.0; [ $mode = nodelay ] && m=0.8
      echo "  tetrapacs/storescp  $mode x$assoc: $r (bar >= $m: $(bar "$r" $m))"
      r=$(ratio "${RATE[tetrapacs,$mode,$assoc]}" "${RATE[orthanc,$mode,$assoc]}")
      if [ $mode = default ]; then echo "  tetrapacs/Orthanc   $mode x$assoc: $r (bar >= 10: $(bar "$r" 10))"
      else echo "  tetrapacs/Orthanc   $mode x$assoc: $r"; fi
    done
  done
  for mode in default nodelay; do
    for kind in tetrapacs storescp orthanc; do
      r=$(ratio "${RATE[$kind,$mode,4]}" "${RATE[$kind,$mode,1]}")
      if [ $kind = tetrapacs ] && [ $mode = default ]; then echo "  4-assoc/1-assoc $kind $mode: $r (bar >= 3: $(bar "$r" 3))"
      else echo "  4-assoc/1-assoc $kind $mode: $r"; fi
    done
  done
  # CPU ceiling of four associations: every core busy with the receiver's and the senders' CPU
  k=tetrapacs,default,4
  cap=$(awk -v c="$(nproc)" -v r="${RCPU[$k]}" -v s="${SCPU[$k]}" 'BEGIN {if (r + s > 0) printf "%.0f", c * 1000 / (r + s)}')
  echo "  CPU ceiling tetrapacs default x4: $(nproc) cores / (${RCPU[$k]} + ${SCPU[$k]} ms per instance) = $cap/s;" \
    "3x one association needs $(awk -v r="${RATE[tetrapacs,default,1]}" 'BEGIN {printf "%.0f", 3 * r}')/s," \
    "10x Orthanc x4 needs $(awk -v r="${RATE[orthanc,default,4]}" 'BEGIN {printf "%.0f", 10 * r}')/s"
  k=storescp-null,default,1
  echo "  transport floor (storescp --ignore, one process): receiver ${RCPU[$k]} + senders ${SCPU[$k]} ms per instance" \
    "= at most $(awk -v c="$(nproc)" -v r="${RCPU[$k]}" -v s="${SCPU[$k]}" 'BEGIN {if (r + s > 0) printf "%.0f", c * 1000 / (r + s)}')/s on $(nproc) cores for a receiver that stores nothing"
  r=$(ratio "${RATE[tetrapacs-fs,default,4]}" "${RATE[tetrapacs-fs,default,1]}")
  echo "  --sync filesystem: x Orthanc default x1 $(ratio "${RATE[tetrapacs-fs,default,1]}" "${RATE[orthanc,default,1]}")," \
    "x4 $(ratio "${RATE[tetrapacs-fs,default,4]}" "${RATE[orthanc,default,4]}"); 4-assoc/1-assoc $r"
  for mode in default nodelay; do
    r=$(ratio "${RATE[tetrapacs-1M,$mode,1]}" "${RATE[tetrapacs-0,$mode,1]}")
    echo "  1M-index/empty tetrapacs $mode x1 (tetrapacs-1M / tetrapacs-0, run ABBA ABBA side by side): $r (bar >= 0.9: $(bar "$r" 0.9));" \
      "CPU per instance $(ratio "${RCPU[tetrapacs-1M,$mode,1]}" "${RCPU[tetrapacs-0,$mode,1]}")x"
  done
} | tee "$CACHE/last-table.txt"
