#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# api_metrics: GET /api/v1/metrics on a real tetrapacsd on loopback, driven by real clients
# (storescu, echoscu, curl), each scrape checked by two parsers: a strict one here (the text
# exposition format 0.0.4: metric and label names, label escapes, # HELP then # TYPE once per
# family before its samples, no duplicate series, histogram buckets in order of le, cumulative,
# ending at +Inf equal to _count, with _sum) and prometheus_client's own text parser, which must
# read the same samples. Then the counters must have moved by exactly what was done between two
# scrapes: 20 instances stored and their 20 store latencies, the same 20 again as duplicates, two
# associations and none left open, one rejected for its called AE title, 5 health GETs and one 404
# by route and status, a ct-organ job done (its duration in the profile's histogram, the jobs
# gauge), its mask served (ready) and a ct-bone mesh asked for (202: queued).
set -euo pipefail
. "$(dirname "$0")/../lib.sh"

CT=$TP_SHARED/ct-abdomen/dicom
UID_CT=$(tp_dcm_tag "$CT/001.dcm" 0020,000e)
DATA=$TP_TMP/data
tp_start_server "$DATA" --stable-age-s 2 --workers 1
B=http://127.0.0.1:$TP_HTTP_PORT
S=/api/v1/series/$UID_CT

cat > "$TP_TMP/prom.py" <<'EOF'
"""check FILE: the strict format rules and prometheus_client's parser; writes FILE.json, the samples
as {"name{a=\"x\",b=\"y\"}": value} with labels sorted by name.
get JSON KEY: one sample's value (0 if absent and the key is in a family that exists).
delta A B KEY WANT: the sample moved by WANT from scrape A to scrape B."""
import json, math, re, sys

NAME = r"[a-zA-Z_:][a-zA-Z0-9_:]*"
LNAME = r"[a-zA-Z_][a-zA-Z0-9_]*"
LVAL = r'"((?:[^"\\\n]|\\[\\"n])*)"'
SAMPLE = re.compile(r"^(%s)(?:\{((?:%s=%s)(?:,%s=%s)*)?\})? (\S+)$" % (NAME, LNAME, LVAL, LNAME, LVAL))
PAIR = re.compile(r"(%s)=%s" % (LNAME, LVAL))
SUFFIX = {"counter": [""], "gauge": [""], "histogram": ["_bucket", "_sum", "_count"]}

def fail(msg):
    print("FAIL: /metrics: " + msg, file=sys.stderr)
    sys.exit(1)

def unescape(v):
    return re.sub(r'\\(.)', lambda m: {"n": "\n", "\\": "\\", '"': '"'}[m.group(1)], v)

def key(name, labels):
    return "%s{%s}" % (name, ",".join('%s="%s"' % (k, labels[k]) for k in sorted(labels))) if labels else name

def strict(text):
    if not text.endswith("\n"):
        fail("does not end with a newline")
    fams, order, samples = {}, [], {}
    cur = None
    for n, line in enumerate(text.split("\n")[:-1], 1):
        if line.startswith("# HELP "):
            m = re.match(r"^# HELP (%s) (.+)$" % NAME, line)
            if not m: fail("line %d: bad HELP: %r" % (n, line))
            if m.group(1) in fams: fail("line %d: family %s announced twice" % (n, m.group(1)))
            cur = m.group(1)
            fams[cur] = None
            order.append(cur)
        elif line.startswith("# TYPE "):
            m = re.match(r"^# TYPE (%s) (counter|gauge|histogram|summary|untyped)$" % NAME, line)
            if not m or m.group(1) != cur or fams[cur] is not None:
                fail("line %d: TYPE not right after its HELP: %r" % (n, line))
            fams[cur] = m.group(2)
        elif line.startswith("#") or not line:
            fail("line %d: neither a HELP, a TYPE nor a sample: %r" % (n, line))
        else:
            m = SAMPLE.match(line)
            if not m: fail("line %d: not a sample: %r" % (n, line))
            name, lab, val = m.group(1), m.group(2), m.group(m.lastindex)
            if cur is None or fams[cur] is None: fail("line %d: sample before its family's TYPE" % n)
            if name not in [cur + s for s in SUFFIX[fams[cur]]]:
                fail("line %d: sample %s outside its family %s (%s)" % (n, name, cur, fams[cur]))
            labels = {}
            for k, v in PAIR.findall(lab or ""):
                if k in labels: fail("line %d: label %s twice" % (n, k))
                labels[k] = unescape(v)
            try:
                v = float(val)
            except ValueError:
                fail("line %d: value %r" % (n, val))
            if math.isnan(v): fail("line %d: NaN" % n)
            if fams[cur] == "counter" and v < 0: fail("line %d: negative counter" % n)
            k = key(name, labels)
            if k in samples: fail("line %d: series %s twice" % (n, k))
            samples[k] = v
            fams.setdefault("_lines", None)
            samples.setdefault("\0order", []).append((cur, name, labels, v))
    # histograms: per label set, le ascending, cumulative, +Inf = _count, _sum present
    series = {}
    for fam, name, labels, v in samples.pop("\0order"):
        if fams[fam] != "histogram": continue
        base = {k: x for k, x in labels.items() if k != "le"}
        s = series.setdefault((fam, key(fam, base)), {"le": [], "sum": None, "count": None})
        if name == fam + "_bucket":
            if "le" not in labels: fail("%s without le" % name)
            s["le"].append((float(labels["le"]), v))
        elif name == fam + "_sum": s["sum"] = v
        else: s["count"] = v
    for (fam, k), s in series.items():
        les = [le for le, _ in s["le"]]
        if les != sorted(les) or not les or les[-1] != math.inf: fail("%s: buckets not in order ending at +Inf: %s" % (k, les))
        counts = [c for _, c in s["le"]]
        if any(b < a for a, b in zip(counts, counts[1:])): fail("%s: buckets not cumulative: %s" % (k, counts))
        if s["count"] is None or s["sum"] is None: fail("%s: _count or _sum missing" % k)
        if s["count"] != counts[-1]: fail("%s: _count %s, +Inf bucket %s" % (k, s["count"], counts[-1]))
    del fams["_lines"]
    return fams, samples

def check(path):
    raw = open(path, "rb").read()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        fail("not UTF-8: %s" % e)
    fams, samples = strict(text)
    from prometheus_client.parser import text_string_to_metric_families
    theirs = {}
    types = {}
    for f in text_string_to_metric_families(text):
        types[f.name] = f.type
        for s in f.samples:
            theirs[key(s.name, s.labels)] = s.value
    if theirs != samples:
        diff = sorted(set(theirs.items()) ^ set(samples.items()))[:5]
        fail("prometheus_client reads other samples than the strict parser: %s" % diff)
    for name, t in fams.items():
        # prometheus_client names a counter family without its _total
        if types.get(name, types.get(name[:-6] if name.endswith("_total") else name)) != t:
            fail("family %s: type %s, prometheus_client says %s" % (name, t, types.get(name)))
    json.dump({"families": fams, "samples": samples}, open(path + ".json", "w"))
    print("%d families, %d samples" % (len(fams), len(samples)))

def value(path, k):
    d = json.load(open(path + ".json"))
    if k in d["samples"]: return d["samples"][k]
    fam = re.match(NAME, k).group(0)
    fam = re.sub(r"_(bucket|sum|count)$", "", fam)
    if fam not in d["families"]: fail("no family for %s" % k)
    return 0.0

if sys.argv[1] == "check":
    check(sys.argv[2])
elif sys.argv[1] == "get":
    print(value(sys.argv[2], sys.argv[3]))
elif sys.argv[1] == "delta":
    a, b = value(sys.argv[2], sys.argv[4]), value(sys.argv[3], sys.argv[4])
    if b - a != float(sys.argv[5]):
        fail("%s moved by %g (%g -> %g), expected %s" % (sys.argv[4], b - a, a, b, sys.argv[5]))
EOF
PROM=("$TP_PY" "$TP_TMP/prom.py")

# scrape NAME: GET /metrics into $TP_TMP/NAME, checked by both parsers
scrape() {
  local code
  code=$(curl -sS -o "$TP_TMP/$1" -D "$TP_TMP/$1.h" -w '%{http_code}' "$B/api/v1/metrics")
  [ "$code" = 200 ] || tp_fail "GET /api/v1/metrics: $code"
  local ct
  ct=$(tr -d '\r' < "$TP_TMP/$1.h" | sed -n 's/^Content-Type: //Ip')
  [ "$ct" = "text/plain; version=0.0.4; charset=utf-8" ] || tp_fail "Content-Type: $ct"
  tp_log "scrape $1: $("${PROM[@]}" check "$TP_TMP/$1")"
}
delta() { "${PROM[@]}" delta "$TP_TMP/$1" "$TP_TMP/$2" "$3" "$4"; }
val() { "${PROM[@]}" get "$TP_TMP/$1" "$2"; }
I='tetrapacs_instances_stored_total{outcome="%s"}'

scrape m0
[ "$(val m0 tetrapacs_associations_active)" = 0.0 ] || tp_fail "associations open at start"

# ---- DICOM: 20 stored, then the same 20 as duplicates, one association rejected ----
tp_check "storescu -xv pushes the CT" storescu -xv -aec TETRAPACS 127.0.0.1 "$TP_DICOM_PORT" "$CT"/*.dcm > /dev/null 2>&1
idle() { "${PROM[@]}" check "$TP_TMP/idle" > /dev/null && [ "$(val idle tetrapacs_associations_active)" = 0.0 ]; }
fetch_idle() { curl -sS -o "$TP_TMP/idle" "$B/api/v1/metrics" && idle; }
tp_check "no association open after storescu ends" tp_wait_for 10 fetch_idle
scrape m1
delta m0 m1 "$(printf "$I" stored)" 20
delta m0 m1 "$(printf "$I" duplicate)" 0
delta m0 m1 "$(printf "$I" refused)" 0
delta m0 m1 tetrapacs_store_seconds_count 20
delta m0 m1 tetrapacs_associations_total 1
SUM=$(val m1 tetrapacs_store_seconds_sum)
"$TP_PY" -c "import sys; s=float(sys.argv[1]); sys.exit(0 if 0 < s < 20 * 5 else 1)" "$SUM" ||
  tp_fail "store latency sum $SUM s for 20 instances"
tp_log "ok: 20 instances stored, 20 store latencies (sum $SUM s), 1 association"

tp_check "storescu pushes the CT again" storescu -xv -aec TETRAPACS 127.0.0.1 "$TP_DICOM_PORT" "$CT"/*.dcm > /dev/null 2>&1
rc=0; echoscu -aec WRONGAE 127.0.0.1 "$TP_DICOM_PORT" > /dev/null 2>&1 || rc=$?
[ "$rc" != 0 ] || tp_fail "echoscu -aec WRONGAE was accepted"
tp_check "no association open after the second push" tp_wait_for 10 fetch_idle
scrape m2
delta m1 m2 "$(printf "$I" stored)" 0
delta m1 m2 "$(printf "$I" duplicate)" 20
delta m1 m2 tetrapacs_store_seconds_count 0
delta m1 m2 tetrapacs_associations_total 1
delta m1 m2 'tetrapacs_associations_rejected_total{reason="called_ae"}' 1
tp_log "ok: 20 duplicates, 1 more association, 1 rejected (called_ae)"

# ---- HTTP by route and status ----
for _ in 1 2 3 4 5; do curl -fsS -o /dev/null "$B/api/v1/health"; done
code=$(curl -sS -o /dev/null -w '%{http_code}' "$B/api/v1/no-such-route")
[ "$code" = 404 ] || tp_fail "unknown route: $code"
scrape m3
H='{method="GET",route="/api/v1/health"'
delta m2 m3 "tetrapacs_http_requests_total$H,status=\"200\"}" 5
delta m2 m3 "tetrapacs_http_request_seconds_count$H}" 5
delta m2 m3 'tetrapacs_http_requests_total{method="other",route="other",status="404"}' 1
# the scrapes count too: m2's own request completed before m3 was rendered
delta m2 m3 'tetrapacs_http_requests_total{method="GET",route="/api/v1/metrics",status="200"}' 1
tp_log "ok: 5 health GETs, 1 404, 1 scrape counted by route and status"

# ---- a job done and its mask served; a mesh asked for ----
stable() { [ "$(tp_sql "$DATA" "SELECT state FROM series WHERE series_uid = '$UID_CT'")" = stable ]; }
tp_check "the series turns stable" tp_wait_for 20 stable
BODY='{"profile": "ct-organ", "params": {"seed_mm": [57.13, -104.50, -784.50], "mesh": {"edge_mm": 0}}}'
JOB=$(curl -fsS -X POST -d "$BODY" "$B$S/jobs" | "$TP_PY" -c 'import json,sys; print(json.load(sys.stdin)["id"])')
state() { curl -fsS "$B/api/v1/jobs/$JOB" | "$TP_PY" -c 'import json,sys; print(json.load(sys.stdin)["state"])'; }
for _ in $(seq 400); do st=$(state); [ "$st" = done ] || [ "$st" = failed ] && break; sleep 0.5; done
[ "$st" = done ] || tp_fail "the ct-organ job ended $st"
code=$(curl -sS -o "$TP_TMP/mask" -w '%{http_code}' "$B$S/mask?profile=ct-organ")
[ "$code" = 200 ] || tp_fail "GET mask: $code"
code=$(curl -sS -o /dev/null -w '%{http_code}' "$B$S/mesh?profile=ct-bone")
[ "$code" = 202 ] || tp_fail "GET mesh ct-bone: $code"
scrape m4
delta m3 m4 'tetrapacs_results_served_total{kind="mask",outcome="ready"}' 1
delta m3 m4 'tetrapacs_results_served_total{kind="mesh",outcome="queued"}' 1
delta m3 m4 'tetrapacs_results_served_total{kind="mesh",outcome="ready"}' 0
delta m3 m4 'tetrapacs_job_seconds_count{outcome="done",profile="ct-organ"}' 1
JS=$(val m4 'tetrapacs_job_seconds_sum{outcome="done",profile="ct-organ"}')
WALL=$(curl -fsS "$B/api/v1/jobs/$JOB" | "$TP_PY" -c '
import json, sys, datetime
j = json.load(sys.stdin)
t = lambda s: datetime.datetime.fromisoformat(s.replace("Z", "+00:00")).timestamp()
print(t(j["finished_at"]) - t(j["started_at"]))')
"$TP_PY" -c "import sys; a, b = map(float, sys.argv[1:]); sys.exit(0 if abs(a - b) < 2 else 1)" "$JS" "$WALL" ||
  tp_fail "job seconds $JS, the job's own started_at..finished_at $WALL"
[ "$(val m4 'tetrapacs_jobs{state="done"}')" = 1.0 ] || tp_fail "jobs done: $(val m4 'tetrapacs_jobs{state="done"}')"
ACTIVE=$("$TP_PY" -c "print(int(float('$(val m4 'tetrapacs_jobs{state="queued"}')') + float('$(val m4 'tetrapacs_jobs{state="running"}')')))")
[ "$ACTIVE" = 1 ] || tp_fail "jobs queued + running: $ACTIVE (the ct-bone job)"
delta m3 m4 "tetrapacs_http_requests_total{method=\"POST\",route=\"/api/v1/series/{uid}/jobs\",status=\"202\"}" 1
tp_log "ok: job done in $JS s (the job says $WALL s), mask served ready, mesh queued, jobs gauge done 1 and active 1"
tp_log "api_metrics: all checks passed"
