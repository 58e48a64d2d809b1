#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# sched_live: the scheduler wired into a real tetrapacsd on loopback. The server runs on a virtual
# clock (Monday 2026-12-21 07:50 Europe/Berlin, 120x: the model, and with it the view's bin, is
# updated every 15 virtual minutes, 7.5 s real) with the default prior: GET /api/v1/schedule
# answers the view proto/openapi.yaml's Schedule schema describes (jsonschema), with today's date
# and day type, 96 bins, peak bins 8-17 h local, the current bin 07:45, nothing reserved off-peak
# and 08:00 local as the next peak; a quarter of an hour later on the virtual clock (7.5 s real)
# it is in the peak, with nothing reserved while no fetch has missed. Then the shared CT is pushed,
# its mask fetched twice (202: not ready) by one requester: the next model update has read both
# rows, counted one call (the 10-minute dedupe) in the current bin, od_share rose from 0 with the
# misses, and a slot is now reserved for on-demand work in the peak.
set -euo pipefail
. "$(dirname "$0")/../lib.sh"

CT=$TP_SHARED/ct-abdomen/dicom
UID_CT=$(tp_dcm_tag "$CT/001.dcm" 0020,000e)
DATA=$TP_TMP/data
tp_start_server "$DATA" --stable-age-s 2 --workers 1 --shutdown-grace-s 0 --timezone Europe/Berlin \
  --clock-start 2026-12-21T07:50:00+01:00 --clock-speed 120 --policy peak-aware
B=http://127.0.0.1:$TP_HTTP_PORT

view() { curl -sS -o "$TP_TMP/view.json" -w '%{http_code}' "$B/api/v1/schedule"; }
field() { "$TP_PY" -c 'import json,sys; o=json.load(open(sys.argv[1])); print(eval(sys.argv[2]))' "$TP_TMP/view.json" "$1"; }
wait_view() {   # wait_view PYTHON-EXPR: until the view satisfies it (at most 60 s)
  local i
  for i in $(seq 1 300); do
    if [ "$(view)" = 200 ] && [ "$(field "$1")" = True ]; then return 0; fi
    sleep 0.2
  done
  cat "$TP_TMP/view.json" >&2
  tp_fail "the schedule view never had $1"
}

wait_view 'o["bin_now"] == 31'
"$TP_PY" - "$TP_ROOT/proto/openapi.yaml" "$TP_TMP/view.json" <<'PY'
import json, sys, yaml, jsonschema
spec = yaml.safe_load(open(sys.argv[1]))
schemas = spec["components"]["schemas"]
def conv(s):   # OpenAPI 3.0 -> JSON Schema: inline the $refs, nullable as or-null
    if isinstance(s, list):
        return [conv(x) for x in s]
    if not isinstance(s, dict):
        return s
    if "$ref" in s:
        return conv(schemas[s["$ref"].rsplit("/", 1)[1]])
    return {k: conv(v) for k, v in s.items()}
def nullable(s):
    if isinstance(s, dict):
        out = {k: nullable(v) for k, v in s.items()}
        if out.pop("nullable", False):
            out = {"anyOf": [out, {"type": "null"}]}
        return out
    if isinstance(s, list):
        return [nullable(x) for x in s]
    return s
schema = conv(nullable(schemas["Schedule"]))
v = json.load(open(sys.argv[2]))
jsonschema.Draft4Validator(schema).validate(v)
print("ok: GET /api/v1/schedule is a Schedule of proto/openapi.yaml")
PY
tp_check "the virtual clock at 120x" [ "$(field 'o["clock"]["virtual"] and o["clock"]["speed"] == 120')" = True ]
tp_check "today is Monday 2026-12-21, a weekday" [ "$(field 'o["date"] + " " + o["day_type"]')" = "2026-12-21 weekday" ]
tp_check "peak bins 8-17 h local, none before or after" \
  [ "$(field 'all(o["peak"][32:68]) and not any(o["peak"][:32]) and not any(o["peak"][68:])')" = True ]
tp_check "96 bins of mean <= upper" [ "$(field 'len(o["mean"]) == 96 and all(m <= u for m, u in zip(o["mean"], o["upper"]))')" = True ]
tp_check "off-peak nothing is reserved" [ "$(field 'o["reservation"]["reserved"]')" = 0 ]
tp_check "the next peak is 08:00 local" [ "$(field 'o["reservation"]["next_peak"]')" = "2026-12-21T07:00:00.000Z" ]
tp_check "the policy" [ "$(field 'o["policy"]')" = peak-aware ]

wait_view 'o["bin_now"] >= 32'
tp_check "in the peak, no miss seen yet: nothing reserved" [ "$(field 'o["reservation"]["reserved"]')" = 0 ]
tp_check "the next peak is tomorrow's" [ "$(field 'o["reservation"]["next_peak"]')" = "2026-12-22T07:00:00.000Z" ]

storescu -xv -aec TETRAPACS 127.0.0.1 "$TP_DICOM_PORT" "$CT"/* > "$TP_TMP/storescu.log" 2>&1
stable() { [ "$(tp_sql "$DATA" "SELECT state FROM series WHERE series_uid='$UID_CT'")" = stable ]; }
tp_wait_for 60 stable || tp_fail "the CT did not become stable"
for i in 1 2; do
  code=$(curl -sS -o /dev/null -w '%{http_code}' "$B/api/v1/series/$UID_CT/mask?profile=ct-bone")
  tp_check "fetch $i of the mask: 202, not ready" [ "$code" = 202 ]
done
wait_view 'o["calls"]["read"] >= 2'
tp_check "two rows read, one call counted (same requester within 10 minutes)" \
  [ "$(field 'str(o["calls"]["read"]) + " " + str(o["calls"]["counted"])')" = "2 1" ]
tp_check "the call is in today's counts" [ "$(field 'sum(o["today"]) == 1')" = True ]
tp_check "od_share rose with the misses" [ "$(field 'o["reservation"]["od_share"] > 0.03')" = True ]
tp_check "in the peak, after misses, a slot is reserved for on-demand work" [ "$(field 'o["reservation"]["reserved"]')" = 1 ]
tp_check "the on-demand job is in the queue by class" \
  [ "$(field 'o["queue"]["queued"]["on-demand"] + o["queue"]["running"]["on-demand"] >= 1')" = True ]
tp_stop_server
