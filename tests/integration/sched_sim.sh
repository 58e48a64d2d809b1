#!/usr/bin/env bash
# The prefetch scheduler in the simulation (tests/load/replay --simulate, which runs the server's own
# sched.c/peak.c/clock.c in tests/tools/server_schedsim) on the day profile of docs/scheduler.md,
# 4 slots, seed 7. A light load (1200 studies a day) where every policy has every prefetched
# study's result ready at its first request in the peak, and >= 95 % of all (the priors, never
# prefetched, are the misses); a moderate one (2000) where the priors' misses make peak-aware
# reserve a slot in the peak and its on-demand p95 stays within 1.5 x the service time; an
# overload (3600, where FIFO's peak hit rate is < 0.80) where the orders differ as they must: the
# on-demand-first policies (priority, peak-aware) start a missed request's job at once, so their
# median peak miss latency is a fraction of FIFO's; peak-aware (the newest first among equal
# slack, a study's urgency and requested time its deadline) keeps more results ready than FIFO and
# priority, and more than itself without the tags (--no-tags), with a lower p95 than priority's,
# and the arriving prefetch holds the reservation at its floor of one slot; without the tags
# (a site whose modalities set none) the misses show its prefetch behind and its jobs, due only at
# the next peak's guess, take the slot kept idle (with the tags the jobs keep to it), its daytime
# slots are busy as FIFO's and its peak hit rate is FIFO's (within 0.02), well above the same
# policy keeping the slot (--hit-target 0); every study has its
# result within 13 h (aging at 12 h); no job lost or left unfinished by any policy; the same seed
# gives the same figures; the replay's PNG plot is a real PNG of the model against the calls.
set -eu
. "$(dirname "$0")/../lib.sh"
trap tp_cleanup EXIT
R="$TP_ROOT/tests/load/replay"
sim() { "$R" --simulate --json --seed "$1" --policy "$2" --studies "$3" --slots 4 --service ct-bone=63,mr-brain=70 "${@:4}"; }

for p in fifo priority peak-aware; do
  sim 7 $p 1200 > "$TP_TMP/light.$p.json"
  sim 7 $p 3600 > "$TP_TMP/heavy.$p.json"
done
sim 7 peak-aware 2000 > "$TP_TMP/moderate.json"
sim 7 peak-aware 3600 > "$TP_TMP/heavy.again.json"
sim 7 peak-aware 3600 --no-tags > "$TP_TMP/heavy.notags.json"
sim 7 peak-aware 3600 --no-tags --hit-target 0 > "$TP_TMP/heavy.notags.kept.json"
tp_check "the same seed gives the same figures" cmp -s "$TP_TMP/heavy.peak-aware.json" "$TP_TMP/heavy.again.json"
"$R" --simulate --seed 7 --policy peak-aware --studies 1200 --plot "$TP_TMP/plot.png" > "$TP_TMP/summary.txt"
tp_check "the summary names the hit rates" grep -q "hit rate" "$TP_TMP/summary.txt"

/usr/bin/python3 - "$TP_TMP" <<'PY'
import json, struct, sys, zlib
d = sys.argv[1]
L = {p: json.load(open("%s/light.%s.json" % (d, p))) for p in ("fifo", "priority", "peak-aware")}
H = {p: json.load(open("%s/heavy.%s.json" % (d, p))) for p in ("fifo", "priority", "peak-aware")}
fails = []
def check(ok, what):
    print(("ok:   " if ok else "FAIL: ") + what)
    if not ok: fails.append(what)
for p in L:
    for k in ("policy", "hit_rate", "peak_hit_rate", "p95_peak_s", "service_s", "lost", "deadline_misses"):
        check(k in H[p], "%s prints %s" % (p, k))
    check(L[p]["peak_hit_rate"] >= 0.95 and L[p]["peak_hit_rate_prefetched"] == 1,
          "light load: %s peak hit rate %.3f >= 0.95, prefetched studies %.3f" % (p, L[p]["peak_hit_rate"], L[p]["peak_hit_rate_prefetched"]))
    check(L[p]["prior_requests"] > 0, "light load: %s: priors asked for (%d)" % (p, L[p]["prior_requests"]))
    for r in (L[p], H[p]):
        check(r["lost"] == 0 and r["unfinished"] == 0, "%s: no job lost or unfinished (%d, %d)" % (p, r["lost"], r["unfinished"]))
        check(r["requests"] > 0 and r["peak_requests"] > 0 and len(r["utilisation"]) == 96, "%s: requests and 96 bins" % p)
check(H["fifo"]["peak_hit_rate"] < 0.80, "overload: FIFO's peak hit rate %.3f < 0.80" % H["fifo"]["peak_hit_rate"])
for p in ("priority", "peak-aware"):
    check(H[p]["p50_peak_s"] < 0.25 * H["fifo"]["p50_peak_s"],
          "overload: %s median peak miss latency %.0f s < 1/4 of FIFO's %.0f s" % (p, H[p]["p50_peak_s"], H["fifo"]["p50_peak_s"]))
    check(H[p]["p50_peak_s"] < 2 * H[p]["service_s"], "overload: %s median miss latency %.0f s < 2 service times" % (p, H[p]["p50_peak_s"]))
M = json.load(open("%s/moderate.json" % d))
check(M["peak_hit_rate"] >= 0.95 and M["reserved_peak"] >= 0.5 and M["p95_peak_s"] <= 1.5 * M["service_s"],
      "moderate load: peak-aware's peak hit rate %.3f >= 0.95; the priors' misses (od_share %.3f) reserve %.2f slots; p95 %.0f s <= 1.5 x %.0f s"
      % (M["peak_hit_rate"], M["od_share_peak"], M["reserved_peak"], M["p95_peak_s"], M["service_s"]))
check(H["peak-aware"]["peak_hit_rate"] > H["fifo"]["peak_hit_rate"] and H["peak-aware"]["peak_hit_rate"] > H["priority"]["peak_hit_rate"],
      "overload: peak-aware's peak hit rate %.3f > FIFO's %.3f and priority's %.3f"
      % (H["peak-aware"]["peak_hit_rate"], H["fifo"]["peak_hit_rate"], H["priority"]["peak_hit_rate"]))
check(0.9 <= H["peak-aware"]["reserved_peak"] <= 1.5,
      "overload: the arriving prefetch holds the reservation at about its floor of one slot (%.2f slots)" % H["peak-aware"]["reserved_peak"])
N = json.load(open("%s/heavy.notags.json" % d))
check(H["peak-aware"]["peak_hit_rate"] > N["peak_hit_rate"] and H["peak-aware"]["peak_by_class"]["emergency"]["hit_rate"] > 0.9,
      "overload: the studies' urgency and requested time raise peak-aware's peak hit rate (%.3f, without them %.3f; emergency %.3f)"
      % (H["peak-aware"]["peak_hit_rate"], N["peak_hit_rate"], H["peak-aware"]["peak_by_class"]["emergency"]["hit_rate"]))
K = json.load(open("%s/heavy.notags.kept.json" % d))
day = lambda r: sum(r["utilisation"][32:68]) / 36
check(N["peak_hit_rate"] >= H["fifo"]["peak_hit_rate"] - 0.02 and N["peak_hit_rate"] > K["peak_hit_rate"] + 0.03,
      "overload without the tags: peak-aware's peak hit rate %.3f is FIFO's %.3f (within 0.02), above %.3f with the slot kept idle"
      % (N["peak_hit_rate"], H["fifo"]["peak_hit_rate"], K["peak_hit_rate"]))
check(day(N) >= 0.95 and day(K) < 0.90,
      "overload without the tags: utilisation 8-17 h %.2f (FIFO %.2f), %.2f with the slot kept idle" % (day(N), day(H["fifo"]), day(K)))
check(N["behind_peak"] > 0.5,
      "overload: prefetch behind in %.2f of the peak steps without the tags (the untagged jobs take the idle slot; %.2f with the tags, whose jobs keep to it)"
      % (N["behind_peak"], H["peak-aware"]["behind_peak"]))
check(H["peak-aware"]["p95_peak_s"] < H["priority"]["p95_peak_s"],
      "overload: peak-aware's p95 peak miss latency %.0f s < priority's %.0f s" % (H["peak-aware"]["p95_peak_s"], H["priority"]["p95_peak_s"]))
check(H["peak-aware"]["hit_rate"] > H["priority"]["hit_rate"],
      "overload: peak-aware's hit rate %.3f > priority's %.3f" % (H["peak-aware"]["hit_rate"], H["priority"]["hit_rate"]))
for p in H:
    check(H[p]["max_result_s"] <= 13 * 3600, "no starvation: %s's longest time to a result %.0f s <= 13 h" % (p, H[p]["max_result_s"]))
png = open("%s/plot.png" % d, "rb").read()
ok = png[:8] == b"\x89PNG\r\n\x1a\n"
if ok:
    w, h = struct.unpack(">II", png[16:24])
    ok = w > 96 * 4 and h > 100
check(ok, "the replay wrote a PNG plot of the model and the calls")
sys.exit(1 if fails else 0)
PY
