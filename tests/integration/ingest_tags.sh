#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# ingest_tags: a study's urgency and requested time go from real pushes through ingest, the index
# and the queue to the API (docs/scheduler.md, "A study's urgency and requested time"). Nine copies
# of a 64 x 64 x 2 block of the shared CT (tp_small_ct), each its own series with its own tags
# (dcmodify), pushed with storescu or, for the C-STORE Priority HIGH, tp_send --priority high
# (storescu has no priority option), to a server on a virtual clock (Tuesday 2026-12-22 03:00
# Europe/Berlin, 1x: the next peak is 08:00 local, 07:00Z) with the auto profile CT=ct-bone and a
# worker that only sleeps (the jobs stay queued or running). Checked through GET /series/{uid},
# GET /jobs?series= and GET /schedule (each valid against proto/openapi.yaml): urgency, wanted_at
# and deadline per series and job: the Request Attributes Sequence and the top level, the dataset's
# Timezone Offset From UTC and the wall clock of --timezone, STAT (due when queued), HIGH (due an
# hour after, or at its requested time if sooner), an undefined priority and unreadable or
# non-existent times ignored with one log line per series, the C-STORE HIGH used only without a
# priority in the dataset, storescu's MEDIUM ignored; a later instance without tags leaves them.
set -euo pipefail
. "$(dirname "$0")/../lib.sh"
. "$(dirname "$0")/api_helpers/small_ct.sh"

BASE=$TP_TMP/base
tp_small_ct "$BASE" 200 250 64 64 009 010 > /dev/null
S='(0040,0275)[0].'   # the Request Attributes Sequence's item
declare -A UID_OF=()
# make_case NAME [dcmodify -i/-m arguments...]: a copy of the block as a new series
make_case() {
  local name=$1 uid; shift
  uid=$("$TP_PY" -c 'import uuid; print("2.25.%d" % uuid.uuid4().int)')
  mkdir -p "$TP_TMP/$name"
  cp "$BASE"/*.dcm "$TP_TMP/$name/" && chmod u+w "$TP_TMP/$name"/*.dcm
  dcmodify -q -nb -gin -m "(0020,000e)=$uid" "$@" "$TP_TMP/$name"/*.dcm || tp_fail "dcmodify $name"
  UID_OF[$name]=$uid
}
make_case offset -i "${S}(0040,1003)=ROUTINE" -i "${S}(0040,0002)=20261222" -i "${S}(0040,0003)=093000" \
  -i "(0008,0201)=+0530"
make_case wall -i "(0040,1003)=high" -i "(0040,0002)=20261222" -i "(0040,0003)=0330"
make_case stat -i "${S}(0040,1003)=STAT"
make_case bad -i "${S}(0040,1003)=URGENT" -i "${S}(0040,0002)=20261222" -i "${S}(0040,0003)=2561"
make_case feb30 -i "${S}(0040,0002)=20270230" -i "${S}(0040,0003)=0800"
make_case dst -i "${S}(0040,1003)=MEDIUM" -i "${S}(0040,0002)=20270328" -i "${S}(0040,0003)=0230"
make_case high
make_case lowhigh -i "${S}(0040,1003)=LOW"
make_case none

# a worker that only waits (its job stays running) until the server is gone
printf '#!/bin/sh\nwhile kill -0 $PPID 2> /dev/null; do sleep 0.5; done\n' > "$TP_TMP/worker" && chmod +x "$TP_TMP/worker"
DATA=$TP_TMP/data
T0=$(date +%s.%N)
tp_start_server "$DATA" --stable-age-s 1 --workers 1 --shutdown-grace-s 0 --auto-profile CT=ct-bone \
  --worker-path "$TP_TMP/worker" --timezone Europe/Berlin --clock-start 2026-12-22T03:00:00+01:00 \
  --clock-speed 1 --policy peak-aware
P=$TP_DICOM_PORT
B=http://127.0.0.1:$TP_HTTP_PORT
for c in offset wall stat bad feb30 dst none lowhigh high; do
  case $c in
    high | lowhigh)
      "$TP_SEND" --priority high 127.0.0.1 "$P" "$TP_TMP/$c"/*.dcm > "$TP_TMP/$c.send" ||
        tp_fail "tp_send $c: $(cat "$TP_TMP/$c.send")"
      [ "$(grep -c 'STATUS=0x0000' "$TP_TMP/$c.send")" = 2 ] || tp_fail "tp_send $c: $(cat "$TP_TMP/$c.send")" ;;
    *) storescu -aec TETRAPACS 127.0.0.1 "$P" "$TP_TMP/$c"/*.dcm || tp_fail "storescu $c" ;;
  esac
done
tp_log "ok: 9 series pushed (7 with storescu, 2 with tp_send --priority high)"
jobs_all() { [ "$(curl -fsS "$B/api/v1/jobs?limit=100" | "$TP_PY" -c 'import json,sys; print(len(json.load(sys.stdin)["jobs"]))')" = 9 ]; }
tp_check "each series has its auto job" tp_wait_for 20 jobs_all

check() {   # the API against the expected tags; $1: the cases to check
  local t1
  t1=$(date +%s.%N)
  "$TP_PY" - "$B" "$TP_ROOT" "$T0" "$t1" "$1" "$(for c in "${!UID_OF[@]}"; do echo "$c=${UID_OF[$c]}"; done)" <<'PY'
import datetime, json, sys, urllib.request
base, root, t0, t1, cases = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4]), sys.argv[5].split()
uid = dict(l.split("=", 1) for l in sys.argv[6].split())
sys.path.insert(0, root + "/tests/integration/api_helpers")
import contract
c = contract.Contract(root + "/proto/openapi.yaml")
def get(path, schema):
    o = json.load(urllib.request.urlopen(base + path))
    err = schema and c.errors({"$ref": "#/components/schemas/" + schema}, o)
    if err: sys.exit("FAIL: %s is no %s: %s" % (path, schema, err[:3]))
    return o
def ts(s): return datetime.datetime.strptime(s, "%Y-%m-%dT%H:%M:%S.%fZ").replace(tzinfo=datetime.timezone.utc).timestamp()
PEAK = "2026-12-22T07:00:00.000Z"   # 08:00 Europe/Berlin
START = ts("2026-12-22T02:00:00.000Z")   # the virtual clock's start: 03:00 local
# case: urgency, wanted_at, deadline ("now": when queued on the virtual clock; "now+1h")
want = {"offset": ("ROUTINE", "2026-12-22T04:00:00.000Z", "2026-12-22T04:00:00.000Z"),   # 09:30 at +05:30
        "wall": ("HIGH", "2026-12-22T02:30:00.000Z", "2026-12-22T02:30:00.000Z"),   # 03:30 CET, before now + 1 h
        "stat": ("STAT", None, "now"), "bad": (None, None, PEAK), "feb30": (None, None, PEAK),
        "dst": ("MEDIUM", None, PEAK), "high": ("HIGH", None, "now+1h"), "lowhigh": ("LOW", None, PEAK),
        "none": (None, None, PEAK)}
offsets, jobs = [], {}
for k in cases:
    u, w, d = want[k]
    s = get("/api/v1/series/" + uid[k], "SeriesDetail")
    if (s["urgency"], s["wanted_at"]) != (u, w): sys.exit("FAIL: series %s: %s %s, expected %s %s" % (k, s["urgency"], s["wanted_at"], u, w))
    js = get("/api/v1/jobs?series=" + uid[k], None)["jobs"]
    if len(js) != 1: sys.exit("FAIL: %s has %d jobs" % (k, len(js)))
    j = jobs[k] = get("/api/v1/jobs/%d" % js[0]["id"], "Job")
    if any(js[0][f] != j[f] for f in ("urgency", "wanted_at", "deadline")): sys.exit("FAIL: %s: the list and the job differ" % k)
    if (j["urgency"], j["wanted_at"]) != (u, w): sys.exit("FAIL: job of %s: %s %s, expected %s %s" % (k, j["urgency"], j["wanted_at"], u, w))
    if j["class"] != "auto" or j["state"] not in ("queued", "running") or not j["deadline"]: sys.exit("FAIL: job of %s: %s" % (k, j))
    if d.startswith("now"):   # the virtual clock's offset from real time, the same for every job
        offsets.append(ts(j["deadline"]) - (3600 if d == "now+1h" else 0) - ts(j["created_at"]))
    elif j["deadline"] != d: sys.exit("FAIL: job of %s: deadline %s, expected %s" % (k, j["deadline"], d))
    print("ok: %-7s urgency %-7s wanted_at %-24s deadline %s" % (k, u, w, j["deadline"]))
if offsets and not (max(offsets) - min(offsets) < 0.003 and START - t1 <= offsets[0] <= START - t0 + 0.003):
    sys.exit("FAIL: STAT / HIGH deadlines %s s from their queue times, expected one value in [%.3f, %.3f]" % (offsets, START - t1, START - t0))
v = get("/api/v1/schedule", "Schedule")
q = v["queue"]
n = sum(q[s][k] for s in ("queued", "running") for k in ("on-demand", "auto"))
if n != 9 or len(q["jobs"]) != 9: sys.exit("FAIL: the schedule's queue: %d jobs counted, %d listed" % (n, len(q["jobs"])))
byid = {j["id"]: j for j in jobs.values()}
for e in q["jobs"]:
    j = byid.get(e["id"])
    if j and any(e[f] != j[f] for f in ("urgency", "wanted_at", "deadline", "created_at", "state")):
        sys.exit("FAIL: the schedule's queue shows job %d as %s, GET /jobs as %s" % (e["id"], e, j))
queued = [ts(e["deadline"]) for e in q["jobs"] if e["state"] == "queued"]
if [e["state"] for e in q["jobs"]] != sorted((e["state"] for e in q["jobs"]), key=lambda s: s != "running") or queued != sorted(queued):
    sys.exit("FAIL: the schedule's queue is not running first, then by deadline: %s" % q["jobs"])
print("ok: the schedule's queue lists the 9 jobs, running first, then by deadline, as GET /jobs shows them")
PY
}
check "offset wall stat bad feb30 dst high lowhigh none" || tp_fail "the tags as the API shows them"

for c in bad feb30 dst; do
  [ "$(grep -c "requested time ignored (unreadable) series=${UID_OF[$c]} " "$TP_SERVER_LOG")" = 1 ] ||
    tp_fail "$c: not one 'requested time ignored' line in the log"
done
[ "$(grep -c "priority ignored (not a defined term) series=${UID_OF[bad]} priority=\"URGENT\"" "$TP_SERVER_LOG")" = 1 ] ||
  tp_fail "bad: not one 'priority ignored' line in the log"
[ "$(grep -c 'ignored' "$TP_SERVER_LOG")" = 4 ] || tp_fail "other series logged as ignored: $(grep ignored "$TP_SERVER_LOG")"
tp_log "ok: one log line per ignored value and series (3 times, 1 priority)"

# a later instance without tags leaves the series' tags as they were
cp "$BASE/009.dcm" "$TP_TMP/late.dcm" && chmod u+w "$TP_TMP/late.dcm"
dcmodify -q -nb -gin -m "(0020,000e)=${UID_OF[offset]}" "$TP_TMP/late.dcm"
tp_check "an instance without tags joins the offset series" storescu -aec TETRAPACS 127.0.0.1 "$P" "$TP_TMP/late.dcm"
check "offset" || tp_fail "the offset series' tags after an instance without them"
tp_stop_server_checked
tp_log "PASS ingest_tags"
