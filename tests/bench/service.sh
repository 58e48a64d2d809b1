#!/usr/bin/env bash
# bench-service (issue 13): from a stored series to a served result, through the real service on
# loopback, side by side in one run with its peers:
#  1. Latency, per series pushed with `storescu -xv` to tetrapacsd (--workers 1, --job-threads
#     BENCH_THREADS, --stable-age-s BENCH_STABLE_S): the shared CT (ct-bone, asked for by GET
#     .../mesh, which creates the on-demand job), a copy of it under new UIDs with a ct-organ job
#     on the spleen (POST .../jobs, seed: tests/bench/seg_seed.py's deepest point of
#     TotalSegmentator's label 1), the MR brain and phantom group1 (mr-brain by GET: its mesh of
#     every tissue, the whole brain, a minute or more; BENCH_MR_LABEL=N meshes label N through
#     POST params "mesh": {"label": N} instead, but the white matter's folded surface, 3, took
#     longer here than the whole brain's). A client (tests/bench/service_client.py, one
#     kept-alive connection, a request every 50 ms) starts as storescu exits and stops when the
#     mesh is served (200, body read). Split: stable wait (the index's stable_at - last_instance_at: stable_age_s
#     plus the sweep's granularity), accept (stable -> the job created: the client's poll and
#     the enqueue), queue wait (created -> started), the run (started -> finished: process
#     start, the stages of report.json, fsync, hashing, the result's check and commit), serve
#     (finished -> the 200 read). The peer: the same offline commands (`tetrapacs-worker
#     segment` then `mesh --profile` on the mask, same profile, seed, label, thread count and niceness as
#     the job) run on the same files just before (the pushed files) and just after (the stored
#     files) the service's run; their mean is the offline time (the brains too: a mesh of minutes
#     varies by ~8 % from one run to the next, so one offline run decides the bar by that drift;
#     BENCH_MR_REPS=1 runs theirs once, after). Overhead = served - stable wait - offline; own = served - stable
#     wait - the stages (the service's part inside its one run, free of the drift between runs). CPU and peak memory per command: report.json has neither, so the offline
#     commands are measured (/usr/bin/time: user + sys, maximum resident set) per command,
#     `segment` (stages volume + segment) and `mesh` (surface ... write); the service's job CPU
#     is tetrapacsd's reaped children's (/proc/PID/stat cutime + cstime) over the case.
#  2. Throughput: BENCH_TPUT_N copies of the CT (new Study / Series / SOP UIDs) pushed in one
#     association to a fresh tetrapacsd with --workers 1 and --workers 2 (job threads: the
#     server's default, cores / workers); once all are stable, one ct-organ spleen job each (POST,
#     the latency part's seed) is queued at once; jobs per hour = N x 3600 / (last finished -
#     first created). ct-organ, not ct-bone: a ct-bone job meshes every bone of the CT (minutes).
#  3. Serving a ready mesh: the CT's ct-bone mesh.vtu (part 1's) downloaded by wrk (16 connections, 2
#     threads, BENCH_WRK_S seconds) from tetrapacsd's /api/v1/series/{uid}/mesh?profile=ct-bone
#     and from Debian's nginx (its own config in a temp dir: sendfile on, tcp_nopush on,
#     worker_processes auto, an access log, like tetrapacsd's), same file, same duration, in the
#     order tetrapacsd, nginx, nginx, tetrapacsd; each side's requests per second is its two runs'
#     mean. Both bodies are checked against the file first.
# Bars (issue 13): beyond the stable wait, the service adds at most 2 s to the offline commands;
# serving >= 0.8x nginx's throughput. Prints the logs, then one table.
# Environment: TP_BUILD, TP_SHARED; BENCH_PARTS (default "latency throughput serve"; serve needs
# latency's CT), BENCH_STABLE_S (2), BENCH_THREADS (cores), BENCH_NICE (0: the job's niceness,
# --job-nice, and the offline commands'; at the service's default 10 both sides would get what
# CPU the machine's other nice-0 processes leave, and comparing them would measure that load),
# BENCH_TPUT_N (6), BENCH_WRK_S (10), BENCH_MR_REPS (2), BENCH_MR_LABEL (0:
# the whole brain), BENCH_CASE_TIMEOUT (600 s per series), BENCH_SERIES
# (the latency rows to run, default "ct-bone ct-organ-spleen mr-brain phantom-g1"), BENCH_STATE (where
# the figures are saved, /tmp/tp-bench-service.state), BENCH_TABLE_FROM=FILE (print the table of a
# saved run again, nothing run).
# A benchmark, not a test: figures depend on the machine and its load.
set -euo pipefail
. "$(dirname "$0")/../lib.sh"

W=$TP_BIN/tetrapacs-worker
PY=$TP_PY
CLIENT=$TP_ROOT/tests/bench/service_client.py
SEEDPY=$TP_ROOT/tests/bench/seg_seed.py
PARTS=${BENCH_PARTS:-latency throughput serve}
STABLE=${BENCH_STABLE_S:-2}
THREADS=${BENCH_THREADS:-$(nproc)}
NICE=${BENCH_NICE:-0}
TPUT_N=${BENCH_TPUT_N:-6}
WRK_S=${BENCH_WRK_S:-10}
MR_LABEL=${BENCH_MR_LABEL:-0}
MR_REPS=${BENCH_MR_REPS:-2}
CASE_TO=${BENCH_CASE_TIMEOUT:-600}
CT=$TP_SHARED/ct-abdomen/dicom
TS=$TP_SHARED/ct-abdomen/reference/totalsegmentator.nii.gz
MR=$TP_SHARED/mr-brain/dicom
PH=$TP_SHARED/phantom/group1_n3_rf0/dicom
for x in "$TP_BIN/tetrapacsd" "$W"; do [ -x "$x" ] || tp_fail "$x not built (make all)"; done
for c in storescu dcmodify wrk nginx sqlite3; do command -v "$c" > /dev/null || tp_fail "$c not installed (deploy/install-deps.sh)"; done
want() { case " $PARTS " in *" $1 "*) return 0 ;; esac; return 1; }
LOAD0=$(cut -d' ' -f1-3 /proc/loadavg)
echo "bench-service: $(date -u '+%Y-%m-%d %H:%M UTC') on $(hostname), $(nproc) cores, load average $LOAD0;" \
  "stable_age_s $STABLE, job threads $THREADS, nice $NICE"

f3() { awk -v x="$1" 'BEGIN {if (x == "") print "-"; else printf "%.2f", x}'; }
sub() { awk -v a="$1" -v b="$2" 'BEGIN {printf "%.3f", a - b}'; }
jget() { "$PY" -c 'import json,sys; o=json.load(open(sys.argv[1])); v=eval(sys.argv[2]); print("" if v is None else v)' "$1" "$2"; }
child_cpu() { awk -v tk="$(getconf CLK_TCK)" '{print ($16 + $17) / tk}' "/proc/$1/stat"; }
own_cpu() { awk -v tk="$(getconf CLK_TCK)" '{print ($14 + $15) / tk}' "/proc/$1/stat"; }

# copy_series SRC OUT K: the files of SRC with Study UID ROOT.K.1, Series UID ROOT.K.2 and new SOP
# Instance UIDs (dcmodify keeps the JPEG 2000 pixel data as it is); prints the Series UID
UIDROOT=1.2.826.0.1.3680043.10.9997.$(date +%s)
copy_series() {
  mkdir -p "$2"
  cp "$1"/*.dcm "$2"/
  chmod u+w "$2"/*.dcm
  dcmodify -q -nb -gin -m "(0020,000d)=$UIDROOT.$3.1" -m "(0020,000e)=$UIDROOT.$3.2" "$2"/*.dcm
  echo "$UIDROOT.$3.2"
}

# offline IDX DIR PROFILE SEG_ARGS MESH_ARGS: segment then mesh as a job would, timed per command
# into $TP_TMP/off.NAME.IDX.{seg,mesh}.time ("wall user sys maxrss_kb"); a degraded mesh is a
# result, as the job stores and serves it flagged (--allow-degraded)
offline() {
  local idx=$1 dir=$2 prof=$3 sargs=$4 margs=$5 o=$TP_TMP/off
  mkdir -p "$o"
  # shellcheck disable=SC2086
  /usr/bin/time -f '%e %U %S %M' -o "$o/$CASE.$idx.seg.time" nice -n "$NICE" "$W" segment "$dir" \
    -o "$o/mask.nii.gz" --profile "$prof" --threads "$THREADS" $sargs > "$o/$CASE.$idx.seg.json" 2> "$o/seg.err" ||
    { cat "$o/seg.err" >&2; tp_fail "$CASE: offline segment failed"; }
  # shellcheck disable=SC2086
  /usr/bin/time -f '%e %U %S %M' -o "$o/$CASE.$idx.mesh.time" nice -n "$NICE" "$W" mesh "$o/mask.nii.gz" \
    -o "$o/mesh.vtu" --profile "$prof" --allow-degraded $margs > "$o/$CASE.$idx.mesh.json" 2> "$o/mesh.err" ||
    { cat "$o/mesh.err" >&2; tp_fail "$CASE: offline mesh failed"; }
  tp_log "$CASE offline run $idx: segment $(tail -1 "$o/$CASE.$idx.seg.time" | cut -d' ' -f1) s," \
    "mesh $(tail -1 "$o/$CASE.$idx.mesh.time" | cut -d' ' -f1) s (wall)"
  rm -f "$o/mask.nii.gz" "$o/mesh.vtu"
}
tfield() { tail -1 "$TP_TMP/off/$CASE.$1.$2.time" | cut -d' ' -f"$3"; }

declare -A R TP SV
CASES=()
# lat_case NAME SRC_DIR PROFILE MODE(get|post) PARAMS_JSON SEG_ARGS MESH_ARGS [REPS]: REPS 2 (default)
# runs the offline peer before and after the service, 1 only after (a case of minutes)
lat_case() {
  case " ${BENCH_SERIES:-ct-bone ct-organ-spleen mr-brain phantom-g1} " in *" $1 "*) ;; *) return 0 ;; esac
  CASE=$1
  local src=$2 prof=$3 mode=$4 params=$5 sargs=$6 margs=$7 reps=${8:-2} uid n cli=$TP_TMP/client.$1.json
  CASES+=("$CASE")
  uid=$(tp_dcm_tag "$(ls "$src"/*.dcm | head -1)" 0020,000e)
  n=$(ls "$src"/*.dcm | wc -l)
  R[$CASE,profile]=$prof R[$CASE,n]=$n R[$CASE,uid]=$uid
  R[$CASE,reps]=$reps
  [ "$reps" = 2 ] && offline 1 "$src" "$prof" "$sargs" "$margs"
  local c0 c1 l0 o0 o1
  l0=$(cut -d' ' -f1 /proc/loadavg)
  c0=$(child_cpu "$TP_SERVER_PID")
  o0=$(own_cpu "$TP_SERVER_PID")
  storescu -xv -aec TETRAPACS 127.0.0.1 "$TP_DICOM_PORT" "$src"/*.dcm > "$TP_TMP/storescu.$CASE.log" 2>&1 ||
    { tail -5 "$TP_TMP/storescu.$CASE.log" >&2; tp_fail "$CASE: storescu failed"; }
  if [ "$mode" = get ]; then
    "$PY" "$CLIENT" get "$B" "$uid" "$prof" --timeout "$CASE_TO" > "$cli"
  else
    "$PY" "$CLIENT" post "$B" "$uid" "$prof" "$params" --timeout "$CASE_TO" > "$cli"
  fi
  c1=$(child_cpu "$TP_SERVER_PID")
  o1=$(own_cpu "$TP_SERVER_PID")
  R[$CASE,srv_cpu]=$(sub "$o1" "$o0")
  if [ "$(jget "$cli" 'o["ok"]')" != True ]; then
    tp_log "$CASE: not served: $(jget "$cli" 'o.get("error")'); job: $(curl -sS "$B/api/v1/jobs/$(jget "$cli" 'o["job"]')" 2>/dev/null | head -c 400)"
    R[$CASE,fail]=$(jget "$cli" 'o.get("error")')
    return 0
  fi
  local job li st cr sa fin rep
  job=$(jget "$cli" 'o["job"]')
  IFS='|' read -r li st < <(tp_sql "$DATA" "SELECT printf('%.6f', last_instance_at), printf('%.6f', stable_at) FROM series WHERE series_uid = '$uid'")
  IFS='|' read -r cr sa fin "R[$CASE,attempts]" < <(tp_sql "$DATA" "SELECT printf('%.6f', created_at), printf('%.6f', started_at), printf('%.6f', finished_at), attempts FROM jobs WHERE id = $job")
  rep=$DATA/results/$uid/$prof/report.json
  cp "$rep" "$TP_TMP/report.$CASE.json"
  local ts
  ts=$(jget "$cli" 'o["t_served"]')
  R[$CASE,stable]=$(sub "$st" "$li")
  # a GET while the series is still receiving creates the job at once (it starts once the series
  # is stable): accept is then 0 and the queue wait counts from stable_at, so that the columns
  # add up to served
  R[$CASE,accept]=$(awk -v c="$cr" -v s="$st" 'BEGIN {printf "%.3f", (c > s ? c - s : 0)}')
  R[$CASE,queue]=$(awk -v a="$sa" -v c="$cr" -v s="$st" 'BEGIN {printf "%.3f", a - (c > s ? c : s)}')
  R[$CASE,run]=$(sub "$fin" "$sa")
  R[$CASE,serve]=$(sub "$ts" "$fin")
  R[$CASE,served]=$(sub "$ts" "$li")
  R[$CASE,mb]=$(awk -v b="$(jget "$cli" 'o["bytes"]')" 'BEGIN {printf "%.1f", b / 1048576}')
  R[$CASE,svc_cpu]=$(sub "$c1" "$c0")
  local s
  # report.json's timings end before its own write: "write" (the VTU, fsyncs, hashes) is the total
  # less the other stages
  for s in volume segment surface remesh tetrahedra check total; do
    R[$CASE,$s]=$(jget "$rep" "o['timings'].get('$s')")
  done
  R[$CASE,write]=$(jget "$rep" "round(o['timings']['total'] - sum(v for k, v in o['timings'].items() if k != 'total'), 3)")
  R[$CASE,tets]=$(jget "$rep" "(o.get('mesh') or {}).get('tets')")
  R[$CASE,degraded]=$(jget "$rep" "o.get('degraded')")
  # the offline peer after the service's run, on the stored files
  local sdir
  sdir=$DATA/$(dirname "$(tp_sql "$DATA" "SELECT i.path FROM instances i JOIN series s ON s.pk = i.series_pk WHERE s.series_uid = '$uid' LIMIT 1")")
  offline 2 "$sdir" "$prof" "$sargs" "$margs"
  # the mean of the runs (or the one run after), CPU the mean of user + sys, peak RSS the larger
  local runs=2; [ "$reps" = 2 ] && runs="1 2"
  agg() { # CMD FIELD(1 wall, 23 cpu, 4 rss) -> mean (max for rss)
    local i v out=
    for i in $runs; do
      case $2 in 1) v=$(tfield "$i" "$1" 1) ;; 23) v=$(awk -v a="$(tfield "$i" "$1" 2)" -v b="$(tfield "$i" "$1" 3)" 'BEGIN {print a + b}') ;;
                 4) v=$(tfield "$i" "$1" 4) ;; esac
      out="$out $v"
    done
    echo "$out" | awk -v f="$2" '{m = 0; s = 0; for (i = 1; i <= NF; i++) {s += $i; if ($i > m) m = $i}
      if (f == 4) printf "%.0f", m / 1024; else if (f == 23) printf "%.2f", s / NF; else printf "%.3f", s / NF}'
  }
  R[$CASE,off_seg]=$(agg seg 1)
  R[$CASE,off_mesh]=$(agg mesh 1)
  R[$CASE,off]=$(awk -v a="${R[$CASE,off_seg]}" -v b="${R[$CASE,off_mesh]}" 'BEGIN {printf "%.3f", a + b}')
  R[$CASE,over]=$(awk -v s="${R[$CASE,served]}" -v w="${R[$CASE,stable]}" -v o="${R[$CASE,off]}" 'BEGIN {printf "%.3f", s - w - o}')
  # the service's own part, measured inside one run: served - stable wait - the stages' total
  R[$CASE,direct]=$(awk -v s="${R[$CASE,served]}" -v w="${R[$CASE,stable]}" -v t="${R[$CASE,total]}" 'BEGIN {printf "%.3f", s - w - t}')
  R[$CASE,seg_cpu]=$(agg seg 23)
  R[$CASE,mesh_cpu]=$(agg mesh 23)
  R[$CASE,seg_rss]=$(agg seg 4)
  R[$CASE,mesh_rss]=$(agg mesh 4)
  R[$CASE,load]=$l0
  tp_log "$CASE: served $(f3 "${R[$CASE,served]}") s after the last instance (stable $(f3 "${R[$CASE,stable]}")," \
    "accept $(f3 "${R[$CASE,accept]}"), queue $(f3 "${R[$CASE,queue]}"), run $(f3 "${R[$CASE,run]}") of which" \
    "stages $(f3 "${R[$CASE,total]}"), serve $(f3 "${R[$CASE,serve]}")); offline $(f3 "${R[$CASE,off]}");" \
    "overhead $(f3 "${R[$CASE,over]}") s; job $job, attempts ${R[$CASE,attempts]}, requests $(jget "$cli" 'o["codes"]')"
}

STATE=${BENCH_STATE:-/tmp/tp-bench-service.state}
if [ -n "${BENCH_TABLE_FROM:-}" ]; then
  # only the table, from a run's saved figures (BENCH_PARTS as that run's)
  . "$BENCH_TABLE_FROM"
  PARTS=$SAVED_PARTS
  RUN=0
else
  RUN=1
fi
if [ $RUN = 1 ] && want latency; then
  tp_log "latency: tetrapacsd --workers 1 --job-threads $THREADS --stable-age-s $STABLE"
  SEED=$("$PY" "$SEEDPY" "$TS" 1)
  tp_log "spleen seed (deepest point of TotalSegmentator label 1): $SEED LPS mm"
  CT2=$TP_TMP/series/ct-copy
  copy_series "$CT" "$CT2" 1 > /dev/null
  DATA=$TP_TMP/lat
  tp_start_server "$DATA" --stable-age-s "$STABLE" --workers 1 --job-threads "$THREADS" --job-nice "$NICE" --log-level warn
  B=http://127.0.0.1:$TP_HTTP_PORT
  LAT_PID=$TP_SERVER_PID
  lat_case ct-bone "$CT" ct-bone get "" "" ""
  lat_case ct-organ-spleen "$CT2" ct-organ post "{\"seed_mm\": [${SEED}]}" "--seed-mm $SEED" ''
  # the brains: BENCH_MR_LABEL=N meshes label N only (the white matter's surface, 3, took longer
  # than the whole brain's here)
  if [ "$MR_LABEL" = 0 ]; then
    lat_case mr-brain "$MR" mr-brain get '' '' '' "$MR_REPS"
    lat_case phantom-g1 "$PH" mr-brain get '' '' '' "$MR_REPS"
  else
    lat_case mr-brain "$MR" mr-brain post "{\"mesh\": {\"label\": $MR_LABEL}}" '' "--label $MR_LABEL" "$MR_REPS"
    lat_case phantom-g1 "$PH" mr-brain post "{\"mesh\": {\"label\": $MR_LABEL}}" '' "--label $MR_LABEL" "$MR_REPS"
  fi
fi

if [ $RUN = 1 ] && want throughput; then
  SEED=${SEED:-$("$PY" "$SEEDPY" "$TS" 1)}
  for k in $(seq 1 "$TPUT_N"); do copy_series "$CT" "$TP_TMP/series/tput/$k" $((100 + k)) > /dev/null; done
  tfiles=("$TP_TMP"/series/tput/*/*.dcm)
  for wk in 1 2; do
    D=$TP_TMP/tput-$wk
    # the latency server (if any) keeps running, idle, to serve part 3
    tp_start_server "$D" --stable-age-s "$STABLE" --workers "$wk" --job-nice "$NICE" --log-level warn
    TB=$TP_SERVER_PID
    TBASE=http://127.0.0.1:$TP_HTTP_PORT
    c0=$(child_cpu "$TB")
    storescu -xv -aec TETRAPACS 127.0.0.1 "$TP_DICOM_PORT" "${tfiles[@]}" > "$TP_TMP/storescu.tput.$wk.log" 2>&1 ||
      tp_fail "throughput: storescu failed"
    all_stable() { [ "$(tp_sql "$D" "SELECT count(*) FROM series WHERE state = 'stable'")" = "$TPUT_N" ]; }
    tp_wait_for 60 all_stable || tp_fail "throughput: the copies did not turn stable"
    # every job queued at once: the pool's slots decide the rate
    for k in $(seq 1 "$TPUT_N"); do
      code=$(curl -sS -o "$TP_TMP/post.out" -w '%{http_code}' -H 'Content-Type: application/json' \
        -d "{\"profile\": \"ct-organ\", \"params\": {\"seed_mm\": [${SEED}]}}" "$TBASE/api/v1/series/$UIDROOT.$((100 + k)).2/jobs")
      [ "$code" = 202 ] || tp_fail "throughput: POST jobs gave $code $(cat "$TP_TMP/post.out")"
    done
    done_n() { tp_sql "$D" "SELECT count(*) FROM jobs WHERE state IN ('done', 'failed', 'cancelled')"; }
    t_end=$(( $(date +%s) + CASE_TO * 2 ))
    while [ "$(done_n)" -lt "$TPUT_N" ] && [ "$(date +%s)" -lt "$t_end" ]; do sleep 0.5; done
    c1=$(child_cpu "$TB")
    IFS='|' read -r "TP[$wk,done]" "TP[$wk,span]" "TP[$wk,runavg]" "TP[$wk,qmax]" < <(tp_sql "$D" \
      "SELECT sum(state = 'done'), printf('%.3f', max(finished_at) - min(created_at)), printf('%.3f', avg(finished_at - started_at)),
              printf('%.3f', max(started_at - created_at)) FROM jobs")
    TP[$wk,threads]=$(jget "$(ls "$D"/results/*/ct-organ/report.json | head -1)" 'o["threads"]')
    TP[$wk,jph]=$(awk -v n="${TP[$wk,done]}" -v s="${TP[$wk,span]}" 'BEGIN {printf "%.0f", n * 3600 / s}')
    TP[$wk,cpu]=$(awk -v a="$c0" -v b="$c1" -v n="$TPUT_N" 'BEGIN {printf "%.1f", (b - a) / n}')
    tp_log "throughput, $wk worker(s) x ${TP[$wk,threads]} thread(s): ${TP[$wk,done]}/$TPUT_N done in ${TP[$wk,span]} s" \
      "(first created -> last finished) = ${TP[$wk,jph]} jobs/h; run per job ${TP[$wk,runavg]} s, longest queue wait ${TP[$wk,qmax]} s"
    tp_stop_server
  done
fi

# wrk_run NAME URL: one wrk run; appends "req/s non2xx p50 p99" to $TP_TMP/wrk.NAME
wrk_run() {
  wrk -t2 -c16 -d"${WRK_S}s" --latency "$2" > "$TP_TMP/wrk.$1.out" 2>&1 || { cat "$TP_TMP/wrk.$1.out" >&2; tp_fail "wrk $1 failed"; }
  cat "$TP_TMP/wrk.$1.out" >> "$TP_TMP/wrk.$1.log"
  awk '/^Requests\/sec:/ {r = $2} /Non-2xx or 3xx responses:/ {e = $NF} $1 == "50%" {p50 = $2} $1 == "99%" {p99 = $2}
       END {print r, e + 0, p50, p99}' "$TP_TMP/wrk.$1.out" >> "$TP_TMP/wrk.$1"
  tp_log "wrk $1: $(tail -1 "$TP_TMP/wrk.$1") (req/s, non-2xx, p50, p99)"
}
if [ $RUN = 1 ] && want serve; then
  # the CT's ct-bone mesh; without it (BENCH_SERIES without ct-bone) the first mesh served
  SCASE=
  for c in "${CASES[@]}"; do [ -n "${R[$c,fail]:-}" ] || { SCASE=${SCASE:-$c}; [ "$c" = ct-bone ] && SCASE=$c; }; done
  [ -n "$SCASE" ] || tp_fail "serve: needs a mesh served by the latency part"
  TP_SERVER_PID=$LAT_PID
  FILE=$DATA/results/${R[$SCASE,uid]}/${R[$SCASE,profile]}/mesh.vtu
  SIZE=$(stat -c %s "$FILE")
  NG=$TP_TMP/nginx
  mkdir -p "$NG/logs"
  NPORT=$(tp_free_port)
  cat > "$NG/nginx.conf" <<EOF
# bench-service: Debian's nginx serving the same mesh.vtu (runs as root: the file is in a 0700 dir)
user root;
worker_processes auto;
daemon off;
pid $NG/nginx.pid;
error_log $NG/logs/error.log warn;
events { worker_connections 1024; }
http {
  sendfile on;
  tcp_nopush on;
  keepalive_timeout 65;
  types { application/vnd.vtk.vtu vtu; }
  access_log $NG/logs/access.log;
  client_body_temp_path $NG/tmp-body;
  proxy_temp_path $NG/tmp-proxy;
  fastcgi_temp_path $NG/tmp-fastcgi;
  uwsgi_temp_path $NG/tmp-uwsgi;
  scgi_temp_path $NG/tmp-scgi;
  server {
    listen 127.0.0.1:$NPORT;
    location = /mesh.vtu { root $(dirname "$FILE"); }
  }
}
EOF
  nginx -c "$NG/nginx.conf" -p "$NG" > "$NG/logs/stdout" 2>&1 &
  NG_PID=$!
  TP_PIDS+=("$NG_PID")
  tp_wait_for 10 curl -fsS -o /dev/null "http://127.0.0.1:$NPORT/mesh.vtu" || { cat "$NG/logs/"* >&2; tp_fail "nginx did not start"; }
  U_TP="$B/api/v1/series/${R[$SCASE,uid]}/mesh?profile=${R[$SCASE,profile]}"
  U_NG="http://127.0.0.1:$NPORT/mesh.vtu"
  curl -fsS -o "$TP_TMP/get.tp" "$U_TP" && cmp -s "$TP_TMP/get.tp" "$FILE" || tp_fail "tetrapacsd's mesh differs from $FILE"
  curl -fsS -o "$TP_TMP/get.ng" "$U_NG" && cmp -s "$TP_TMP/get.ng" "$FILE" || tp_fail "nginx's mesh differs from $FILE"
  tp_log "serve: $SIZE bytes, wrk -t2 -c16 -d${WRK_S}s, tetrapacsd $U_TP, nginx $U_NG ($(nginx -v 2>&1 | sed 's/.*: //'))"
  wrk_run tetrapacs "$U_TP"; wrk_run nginx "$U_NG"; wrk_run nginx "$U_NG"; wrk_run tetrapacs "$U_TP"
  for s in tetrapacs nginx; do
    read -r "SV[$s,rps]" "SV[$s,err]" < <(awk '{r += $1; e += $2} END {printf "%.0f %d\n", r / NR, e}' "$TP_TMP/wrk.$s")
    SV[$s,mbs]=$(awk -v r="${SV[$s,rps]}" -v b="$SIZE" 'BEGIN {printf "%.0f", r * b / 1048576}')
    SV[$s,p50]=$(awk '{print $3}' "$TP_TMP/wrk.$s" | paste -sd/)
    SV[$s,p99]=$(awk '{print $4}' "$TP_TMP/wrk.$s" | paste -sd/)
  done
  kill -TERM "$NG_PID" 2>/dev/null || true
  wait "$NG_PID" 2>/dev/null || true
fi
[ -n "${LAT_PID:-}" ] && { TP_SERVER_PID=$LAT_PID; tp_stop_server; }
if [ $RUN = 1 ]; then
  # the figures, for BENCH_TABLE_FROM (the table printed again without a run)
  { declare -p R TP SV CASES; echo "SAVED_PARTS='$PARTS' LOAD0='$LOAD0' SIZE='${SIZE:-}' SCASE='${SCASE:-}'"
    echo "STABLE='$STABLE' THREADS='$THREADS' NICE='$NICE' TPUT_N='$TPUT_N' WRK_S='$WRK_S' T_END='$(date -u '+%Y-%m-%d %H:%M UTC')'"; } > "$STATE"
  tp_log "figures saved in $STATE"
fi

# ---- the table ----
bar() { awk -v r="$1" -v m="$2" -v op="$3" 'BEGIN {if (r == "") print "n/a"; else if (op == "le") print (r + 0 <= m) ? "meets" : "MISSES"; else print (r + 0 >= m) ? "meets" : "MISSES"}'; }
echo
echo "bench-service ${T_END:-$(date -u '+%Y-%m-%d %H:%M UTC')}, $(nproc) cores (load average at the start $LOAD0), loopback;" \
  "stable_age_s $STABLE, 1 worker x $THREADS threads, nice $NICE (offline too)"
if want latency; then
  echo
  once=$(for c in "${CASES[@]}"; do [ "${R[$c,reps]:-2}" = 1 ] && echo "$c"; done | paste -sd, || true)
  echo "1. last instance stored -> mesh served (s); offline = segment + mesh, the mean of a run before and one after"
  echo "   the service's${once:+ (${once}: one run, after)}"
  L='| %-15s | %-8s | %4s | %6s | %6s | %5s | %6s | %6s | %5s | %7s | %7s | %8s | %-6s | %5s | %6s |\n'
  printf "$L" series profile inst stable accept queue run stages serve served offline overhead 'bar' own 'CPU +'
  printf '|%s|%s|%s|%s|%s|%s|%s|%s|%s|%s|%s|%s|%s|%s|%s|\n' ----------------- ---------- ------ -------- -------- ------- \
    -------- -------- ------- --------- --------- ---------- -------- ------- --------
  for c in "${CASES[@]}"; do
    if [ -n "${R[$c,fail]:-}" ]; then printf '| %-15s | %-8s | not served: %s\n' "$c" "${R[$c,profile]}" "${R[$c,fail]}"; continue; fi
    printf "$L" "$c" "${R[$c,profile]}" "${R[$c,n]}" "$(f3 "${R[$c,stable]}")" "$(f3 "${R[$c,accept]}")" "$(f3 "${R[$c,queue]}")" \
      "$(f3 "${R[$c,run]}")" "$(f3 "${R[$c,total]}")" "$(f3 "${R[$c,serve]}")" "$(f3 "${R[$c,served]}")" "$(f3 "${R[$c,off]}")" \
      "$(f3 "${R[$c,over]}")" "$(bar "${R[$c,over]}" 2 le)" "$(f3 "${R[$c,direct]}")" \
      "$(awk -v j="${R[$c,svc_cpu]}" -v a="${R[$c,seg_cpu]}" -v b="${R[$c,mesh_cpu]}" 'BEGIN {printf "%+.2f", j - a - b}')"
  done
  echo "   overhead = served - stable - offline (the bar's figure: two runs compared, so it carries the machine's"
  echo "   drift between them); own = served - stable - stages = accept + queue + (run - stages) + serve, the"
  echo "   service's part measured inside its one run; CPU + = the job's CPU - the offline commands' CPU"
  echo
  echo "   stages of the service's run (report.json timings, s; write = total - the others) | offline per command:"
  echo "   wall s, CPU s (user+sys), peak RSS MB | CPU s over the case of the job (tetrapacsd's reaped children) and of tetrapacsd"
  L='| %-15s | %6s | %7s | %7s | %6s | %6s | %6s | %6s | %6s | %-22s | %-22s | %7s | %7s | %7s |\n'
  printf "$L" series volume segment surface remesh tetra check write tets 'segment wall/CPU/MB' 'mesh wall/CPU/MB' 'job CPU' 'srv CPU' 'mesh MB'
  printf '|%s|%s|%s|%s|%s|%s|%s|%s|%s|%s|%s|%s|%s|%s|\n' ----------------- -------- --------- --------- -------- -------- \
    -------- -------- -------- ------------------------ ------------------------ --------- --------- ---------
  for c in "${CASES[@]}"; do
    [ -n "${R[$c,fail]:-}" ] && continue
    printf "$L" "$c" "$(f3 "${R[$c,volume]}")" "$(f3 "${R[$c,segment]}")" "$(f3 "${R[$c,surface]}")" "$(f3 "${R[$c,remesh]}")" \
      "$(f3 "${R[$c,tetrahedra]}")" "$(f3 "${R[$c,check]}")" "$(f3 "${R[$c,write]}")" "${R[$c,tets]:--}" \
      "$(f3 "${R[$c,off_seg]}")/${R[$c,seg_cpu]}/${R[$c,seg_rss]}" "$(f3 "${R[$c,off_mesh]}")/${R[$c,mesh_cpu]}/${R[$c,mesh_rss]}" \
      "$(f3 "${R[$c,svc_cpu]}")" "$(f3 "${R[$c,srv_cpu]}")" "${R[$c,mb]}"
  done
fi
if want throughput; then
  echo
  echo "2. throughput: $TPUT_N ct-organ spleen jobs (POST, queued at once) on $TPUT_N copies of the CT, first created -> last finished"
  L='| %-7s | %7s | %5s | %8s | %6s | %10s | %10s | %11s |\n'
  printf "$L" workers threads done span_s jobs/h 'run/job s' 'CPU/job s' 'max queue s'
  printf '|%s|%s|%s|%s|%s|%s|%s|%s|\n' --------- --------- ------- ---------- -------- ------------ ------------ -------------
  for wk in 1 2; do
    printf "$L" "$wk" "${TP[$wk,threads]}" "${TP[$wk,done]}/$TPUT_N" "${TP[$wk,span]}" "${TP[$wk,jph]}" "${TP[$wk,runavg]}" "${TP[$wk,cpu]}" "${TP[$wk,qmax]}"
  done
  echo "   2 workers / 1 worker: $(awk -v a="${TP[2,jph]}" -v b="${TP[1,jph]}" 'BEGIN {if (b > 0) printf "%.2f", a / b}')x"
fi
if want serve; then
  echo
  echo "3. serving the ready mesh.vtu of $SCASE ($SIZE bytes): wrk -t2 -c16, ${WRK_S} s per run, ABBA, mean of 2 runs"
  L='| %-10s | %9s | %7s | %7s | %-17s | %-17s |\n'
  printf "$L" server 'req/s' 'MiB/s' non-2xx 'p50 (runs)' 'p99 (runs)'
  printf '|%s|%s|%s|%s|%s|%s|\n' ------------ ----------- --------- --------- ------------------- -------------------
  for s in tetrapacs nginx; do
    printf "$L" "$s" "${SV[$s,rps]}" "${SV[$s,mbs]}" "${SV[$s,err]}" "${SV[$s,p50]}" "${SV[$s,p99]}"
  done
  SR=$(awk -v a="${SV[tetrapacs,rps]}" -v b="${SV[nginx,rps]}" 'BEGIN {if (b > 0) printf "%.2f", a / b}')
fi
echo
echo "bars:"
if want latency; then
  worst= wown= nf=0
  for c in "${CASES[@]}"; do
    if [ -n "${R[$c,fail]:-}" ]; then nf=$((nf + 1)); continue; fi
    worst=$(printf '%s\n' ${worst:+"$worst"} "${R[$c,over]}" | sort -g | tail -1)
    wown=$(printf '%s\n' ${wown:+"$wown"} "${R[$c,direct]}" | sort -g | tail -1)
  done
  echo "  overhead beyond the stable wait <= 2 s over the offline commands: worst $(f3 "$worst") s" \
    "($(bar "$worst" 2 le)$([ "$nf" -gt 0 ] && echo " for those served; $nf series NOT served")); own part: worst $(f3 "$wown") s ($(bar "$wown" 2 le))"
fi
if want serve; then
  echo "  serving >= 0.8x nginx (requests/s): ${SR} ($(bar "$SR" 0.8 ge))"
fi
