#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# sched_replay: one short compressed live replay end to end (tests/load/replay --live), with kill -9
# of the server and of a worker in its middle: 2 hours of the day profile's morning (6-8 h, 40
# studies a day, seed 7: 2 CT studies of the night's backlog, 2 first requests) at 120x against a
# real tetrapacsd the replay starts, with real storescu pushes under fresh UIDs and real HTTP
# fetches, open loop. At 6:30 (15 s in) tetrapacsd is killed with SIGKILL while both jobs run and
# started again on the same data directory with its clock where it was; at 7:00 the oldest
# running job's worker is killed with SIGKILL. The replay runs until the queue is empty (--drain),
# so that the check of 0 lost covers every job across the kills. Then: every study pushed has its
# job done (none left unfinished) and none failed, both requests got their mask, at least one job
# was retried, 0 lost; each study's job carries the urgency and requested time its push wrote
# (dcmodify); the sends left on time; the measured run time is real; the simulation of the same
# scenario saw the same requests.
# The hit rates of 2 requests are not compared: docs/scheduler.md has the longer run that does.
set -euo pipefail
. "$(dirname "$0")/../lib.sh"
trap tp_cleanup EXIT
out=$TP_TMP/live.json
"$TP_ROOT/tests/load/replay" --live --speed 120 --window 6-8 --studies 40 --seed 7 \
  --kill-server-at 6.5 --kill-worker-at 7 --drain --json > "$out"
"$TP_PY" - "$out" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
fails = []
def check(ok, what):
    print(("ok:   " if ok else "FAIL: ") + what)
    if not ok: fails.append(what)
for k in ("policy", "hit_rate", "peak_hit_rate", "p95_peak_s", "service_s", "lost", "deadline_misses", "sim_peak_hit_rate"):
    check(k in d, "the replay prints %s" % k)
check(d["mode"] == "live" and d["policy"] == "peak-aware" and d["drain"], "a live peak-aware run, drained")
check(d["studies"] == 2 and d["requests"] == 2, "2 studies pushed, 2 first requests (%d, %d)" % (d["studies"], d["requests"]))
check(d["kills_server"] == 1 and d["kills_worker"] == 1, "the server and a worker killed with SIGKILL (%d, %d)"
      % (d["kills_server"], d["kills_worker"]))
check(d["retried"] >= 1, "the killed runs were run again (%d jobs with more than one attempt)" % d["retried"])
check(d["lost"] == 0 and d["unfinished"] == 0 and d["failed"] == 0,
      "every study has its job done, none failed (lost %d, unfinished %d, failed %d)" % (d["lost"], d["unfinished"], d["failed"]))
check(d["real_s"] <= d["wall_s"] and d["drain_s"] >= 0, "the times add up (real %.0f s, drain %.0f s, wall %.0f s)"
      % (d["real_s"], d["drain_s"], d["wall_s"]))
check(d["tagged_jobs"] == d["studies"], "each study's job carries the urgency and requested time pushed in its DICOM "
      "(%d of %d)" % (d["tagged_jobs"], d["studies"]))
check(d["served"] == d["requests"], "every request got its mask (%d of %d)" % (d["served"], d["requests"]))
check(d["send_lag_p95_s"] < 1.0, "open loop: the requests left within 1 s of their times (p95 %.3f s)" % d["send_lag_p95_s"])
check(d["service_real_s"] > 5 and abs(d["service_s"] - 120 * d["service_real_s"]) < 1e-6 * d["service_s"] + 1e-6,
      "the measured run %.1f s real = %.0f scheduler s at 120x" % (d["service_real_s"], d["service_s"]))
check(d["sim_requests"] == d["requests"] and d["sim_peak_requests"] == d["peak_requests"],
      "the simulation of the scenario has the same requests (%d, %d in peak)" % (d["sim_requests"], d["sim_peak_requests"]))
check(0 <= d["hit_rate"] <= 1 and 0 <= d["sim_peak_hit_rate"] <= 1, "rates in [0, 1]")
sys.exit(1 if fails else 0)
PY
