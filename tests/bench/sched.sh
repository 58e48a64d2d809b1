#!/usr/bin/env bash
# bench-sched: the prefetch scheduler's policies side by side in the discrete-event simulation
# (tests/load/replay --simulate: the server's own sched.c/peak.c/clock.c linked into
# tests/tools/server_schedsim) on the day profile of docs/scheduler.md. First the load: studies
# per day rise in steps of SCHED_STEP from SCHED_FROM until FIFO's mean peak-bin hit rate over the
# seeds falls below 0.80 (the issue's condition); at that load every policy runs SCHED_SEEDS seeds
# and the table shows the means (lost and unfinished: sums), then the bars: peak-aware >= 0.95
# peak hit rate, p95 latency of peak misses <= 1.5 x the mean service time, peak-aware without the
# tags at least FIFO's peak hit rate, 0 lost, and whether
# the machine carries that load (every study's result within a day, none unfinished). A fourth
# column runs peak-aware on the same days without the studies' urgency and requested time
# (--no-tags). Service times: ct-bone 63 s and mr-brain
# 70 s, the job run times bench-service measured (docs/benchmarks.md), or SCHED_SERVICE.
# Exit 0 when it ran (the bars' verdicts are printed, met or not); docs/scheduler.md keeps the table.
set -eu
cd "$(dirname "$0")/../.."
export TP_BUILD=${TP_BUILD:-build}
seeds=${SCHED_SEEDS:-20}
slots=${SCHED_SLOTS:-4}
from=${SCHED_FROM:-2500}
step=${SCHED_STEP:-100}
service=${SCHED_SERVICE:-ct-bone=63,mr-brain=70}
[ -x "$TP_BUILD/tools/server_schedsim" ] || { echo "build first: make BUILD=$TP_BUILD all" >&2; exit 2; }
exec /usr/bin/python3 - "$seeds" "$slots" "$from" "$step" "$service" <<'PY'
import json, subprocess, sys
seeds, slots, load, step, service = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4]), sys.argv[5]
# the columns: each policy on the studies' tags (urgency, requested time), and peak-aware without
# them (what the tags bring; fifo and priority do not read them)
columns = {"fifo": ("fifo", []), "priority": ("priority", []), "peak-aware": ("peak-aware", []),
           "peak-aware, no tags": ("peak-aware", ["--no-tags"])}
policies = list(columns)

def run(column, seed, studies):
    policy, extra = columns[column]
    out = subprocess.run(["tests/load/replay", "--simulate", "--json", "--policy", policy, "--seed", str(seed),
                          "--slots", str(slots), "--studies", str(studies), "--service", service] + extra,
                         check=True, stdout=subprocess.PIPE, text=True).stdout
    return json.loads(out)

def mean(rs, k):
    if k == "max_result_h":
        return sum(r["max_result_s"] for r in rs) / len(rs) / 3600
    return sum(r[k] for r in rs) / len(rs)

while True:
    f = [run("fifo", s, load) for s in range(1, seeds + 1)]
    print("load %5.0f studies/day: fifo peak hit rate %.3f" % (load, mean(f, "peak_hit_rate")), flush=True)
    if mean(f, "peak_hit_rate") < 0.80 or load > 20000:
        break
    load += step

res = {p: [run(p, s, load) for s in range(1, seeds + 1)] for p in policies}
rows = [("peak first requests", "peak_requests", "%.0f"), ("peak hit rate", "peak_hit_rate", "%.3f"),
        ("peak hit rate, prefetched studies", "peak_hit_rate_prefetched", "%.3f"), ("hit rate", "hit_rate", "%.3f"),
        ("p50 peak miss latency s", "p50_peak_s", "%.0f"), ("p95 peak miss latency s", "p95_peak_s", "%.0f"),
        ("p99 peak miss latency s", "p99_peak_s", "%.0f"), ("p95 peak latency, all s", "p95_peak_all_s", "%.0f"),
        ("service s", "service_s", "%.1f"), ("deadline misses", "deadline_misses", "%.1f"),
        ("prefetched never requested", "prefetched_never_requested", "%.1f"),
        ("max prefetch wait s", "max_prefetch_wait_s", "%.0f"), ("longest time to a result h", "max_result_h", "%.1f"),
        ("od_share in peak", "od_share_peak", "%.3f"),
        ("slots reserved in peak", "reserved_peak", "%.2f"), ("peak steps with prefetch behind", "behind_peak", "%.2f")]
print()
print("%d slots, %.0f studies/day (weekday), %d seeds, service %s; means over the seeds" % (slots, load, seeds, service))
print("| figure | " + " | ".join(policies) + " |")
print("|---|" + "---:|" * len(policies))
for name, k, fmt in rows:
    print("| %s | " % name + " | ".join(fmt % mean(res[p], k) for p in policies) + " |")
cls = ("emergency", "inpatient", "outpatient")
for c in cls:
    print("| peak hit rate, %s | " % c + " | ".join("%.3f" % (sum(r["peak_by_class"][c]["hit_rate"] for r in res[p]) / seeds) for p in policies) + " |")
for k in ("prior_requests",):
    print("| priors asked for (sum) | " + " | ".join("%d" % sum(r[k] for r in res[p]) for p in policies) + " |")
for k in ("lost", "unfinished"):
    print("| %s (sum) | " % k + " | ".join("%d" % sum(r[k] for r in res[p]) for p in policies) + " |")
util = {p: [sum(r["utilisation"][b] for r in res[p]) / seeds for b in range(96)] for p in policies}
print("| utilisation 8-17 h | " + " | ".join("%.2f" % (sum(util[p][32:68]) / 36) for p in policies) + " |")
print("| utilisation 17-8 h | " + " | ".join("%.2f" % ((sum(util[p][:32]) + sum(util[p][68:])) / 60) for p in policies) + " |")
pa = res["peak-aware"]
bars = [("peak-aware peak hit rate >= 0.95", mean(pa, "peak_hit_rate") >= 0.95, "%.3f" % mean(pa, "peak_hit_rate")),
        ("peak-aware p95 peak latency <= 1.5 x service", mean(pa, "p95_peak_s") <= 1.5 * mean(pa, "service_s"),
         "%.0f s vs %.0f s" % (mean(pa, "p95_peak_s"), 1.5 * mean(pa, "service_s"))),
        ("peak-aware no tags >= fifo peak hit rate", mean(res["peak-aware, no tags"], "peak_hit_rate") >= mean(res["fifo"], "peak_hit_rate"),
         "%.3f vs %.3f" % (mean(res["peak-aware, no tags"], "peak_hit_rate"), mean(res["fifo"], "peak_hit_rate"))),
        ("0 jobs lost (every policy)", all(sum(r["lost"] for r in res[p]) == 0 for p in policies), ""),
        ("the machine carries the load (results within a day)", all(r["unfinished"] == 0 and r["max_result_s"] <= 86400
                                                                     for p in policies for r in res[p]),
         "longest %.1f h" % (max(r["max_result_s"] for p in policies for r in res[p]) / 3600))]
print()
for name, ok, val in bars:
    print("bar %-46s %s %s" % (name, "met" if ok else "NOT MET", val))
PY
