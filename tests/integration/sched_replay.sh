#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# sched_replay: one short compressed live replay end to end (tests/load/replay --live): 2 hours of
# a scenario's morning (7-9 h, 60 studies a day, seed 5: 4 CT studies, 2 first requests) at 120x
# against a real tetrapacsd the replay starts, with real storescu pushes under fresh UIDs and real
# HTTP fetches, open loop. Every study pushed has its job, none failed, both requests got their
# mask, the sends left on time, the measured run time is real, and the simulation of the same
# scenario saw the same requests (the figures are only comparable if it did). The hit rates of
# 2 requests are not compared: docs/scheduler.md says why.
set -euo pipefail
. "$(dirname "$0")/../lib.sh"
trap tp_cleanup EXIT
out=$TP_TMP/live.json
"$TP_ROOT/tests/load/replay" --live --speed 120 --window 7-9 --studies 60 --seed 5 --delay-mean 1800 --json > "$out"
"$TP_PY" - "$out" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
fails = []
def check(ok, what):
    print(("ok:   " if ok else "FAIL: ") + what)
    if not ok: fails.append(what)
for k in ("policy", "hit_rate", "peak_hit_rate", "p95_peak_s", "service_s", "lost", "deadline_misses", "sim_peak_hit_rate"):
    check(k in d, "the replay prints %s" % k)
check(d["mode"] == "live" and d["policy"] == "peak-aware", "a live peak-aware run")
check(d["studies"] == 4 and d["requests"] == 2, "4 studies pushed, 2 first requests (%d, %d)" % (d["studies"], d["requests"]))
check(d["lost"] == 0 and d["failed"] == 0, "every study has its job, none failed (lost %d, failed %d)" % (d["lost"], d["failed"]))
check(d["served"] == d["requests"], "every request got its mask (%d of %d)" % (d["served"], d["requests"]))
check(d["send_lag_p95_s"] < 1.0, "open loop: the sends left within 1 s of their times (p95 %.3f s)" % d["send_lag_p95_s"])
check(d["service_real_s"] > 5 and abs(d["service_s"] - 120 * d["service_real_s"]) < 1e-6 * d["service_s"] + 1e-6,
      "ct-bone's measured run %.1f s real = %.0f scheduler s at 120x" % (d["service_real_s"], d["service_s"]))
check(d["sim_requests"] == d["requests"] and d["sim_peak_requests"] == d["peak_requests"],
      "the simulation of the scenario has the same requests (%d, %d in peak)" % (d["sim_requests"], d["sim_peak_requests"]))
check(0 <= d["hit_rate"] <= 1 and 0 <= d["sim_peak_hit_rate"] <= 1, "rates in [0, 1]")
sys.exit(1 if fails else 0)
PY
