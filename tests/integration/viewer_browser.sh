#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# viewer_browser: the web viewer in a real browser. A real tetrapacsd (--http-auth token) serves
# the bundle of $TP_BUILD/viewer; the shared CT is pushed with storescu -xv and a seeded ct-organ
# job (the spleen, mesh edge_mm 0: the fastest mask and mesh) runs. Debian's chromium, driven by
# playwright-core (viewer/node_modules), signs in with an admin token, searches the study list,
# opens the CT's series, scrolls slices, checks the overlay on screenshots (not blank, overlay
# pixels present at opacity 0.5 and gone at 0), drags window/level, opens the mesh (canvas not
# blank, a clip plane that cuts tetrahedra, colour by dihedral, the histogram), checks landmarks
# (mesh boundary points through the slice view's transform fall on the mask, through the mesh
# view's camera on drawn pixels), requests a ct-bone job (the API shows it queued), cancels it
# from the jobs page and draws the schedule. Any console error fails. Also: GET / and an asset's
# caching headers, ETag 304, no traversal, no symbolic link, the page open without a token while
# /api/v1 needs one. Screenshots are kept in /tmp/tp-viewer-shots.* (paths printed).
set -euo pipefail
. "$(dirname "$0")/../lib.sh"

[ -x /usr/bin/chromium ] || tp_fail "no /usr/bin/chromium (deploy/install-deps.sh installs it)"
PW=$TP_ROOT/viewer/node_modules/playwright-core
[ -d "$PW" ] || tp_fail "no $PW (deploy/install-deps.sh runs npm ci in viewer/)"
[ -f "$TP_BUILD/viewer/index.html" ] || tp_fail "no $TP_BUILD/viewer/index.html (make builds the viewer when viewer/node_modules exists)"

CT=$TP_SHARED/ct-abdomen/dicom
UID_CT=$(tp_dcm_tag "$CT/001.dcm" 0020,000e)
DATA=$TP_TMP/data
mkdir -p "$DATA"
tp_start_server "$DATA" --http-auth token --stable-age-s 2 --workers 1
TOKEN=$("$TP_BIN/tetrapacsd" token create --role admin --name viewer-test --data-dir "$DATA")
B=http://127.0.0.1:$TP_HTTP_PORT
H="Authorization: Bearer $TOKEN"
token_ok() { [ "$(curl -sS -o /dev/null -w '%{http_code}' -H "$H" "$B/api/v1/jobs")" = 200 ]; }
tp_check "the new token is accepted" tp_wait_for 10 token_ok

# ---- the files: open, cached, confined ----
hdr() { tr -d '\r' < "$TP_TMP/h" | sed -n "s/^$1: //Ip" | tail -n1; }
code=$(curl -sS -o "$TP_TMP/index.html" -D "$TP_TMP/h" -w '%{http_code}' "$B/")
[ "$code" = 200 ] || tp_fail "GET / without a token: $code"
cmp -s "$TP_TMP/index.html" "$TP_BUILD/viewer/index.html" || tp_fail "GET / is not the bundle's index.html"
[ "$(hdr Cache-Control)" = no-cache ] || tp_fail "index.html Cache-Control: $(hdr Cache-Control)"
case "$(hdr Content-Type)" in text/html*) ;; *) tp_fail "index.html Content-Type $(hdr Content-Type)";; esac
ETAG=$(hdr ETag)
[ -n "$ETAG" ] || tp_fail "index.html without an ETag"
code=$(curl -sS -o /dev/null -w '%{http_code}' -H "If-None-Match: $ETAG" "$B/")
[ "$code" = 304 ] || tp_fail "If-None-Match on /: $code"
JS=$(sed -n 's|.*src="/assets/\([^"]*\.js\)".*|\1|p' "$TP_TMP/index.html")
[ -n "$JS" ] || tp_fail "index.html names no script"
code=$(curl -sS -o "$TP_TMP/main.js" -D "$TP_TMP/h" -w '%{http_code}' "$B/assets/$JS")
[ "$code" = 200 ] && cmp -s "$TP_TMP/main.js" "$TP_BUILD/viewer/assets/$JS" || tp_fail "GET /assets/$JS: $code"
[ "$(hdr Cache-Control)" = "public, max-age=31536000, immutable" ] || tp_fail "hashed asset Cache-Control: $(hdr Cache-Control)"
case "$(hdr Content-Type)" in text/javascript*) ;; *) tp_fail "script Content-Type $(hdr Content-Type)";; esac
for p in /assets/..%2Findex.html /assets/../bin/tetrapacsd /assets/.hidden "/assets/%2e%2e" /index.html/x; do
  code=$(curl -sS --path-as-is -o /dev/null -w '%{http_code}' -H "$H" "$B$p")
  case "$code" in 404|400) ;; *) tp_fail "GET $p: $code (expected 404)";; esac
done
# a symbolic link planted in assets/ is not followed
VDIR=$TP_TMP/viewer
cp -r "$TP_BUILD/viewer" "$VDIR"
ln -s /etc/passwd "$VDIR/assets/link-ABCDEFGH.js"
tp_stop_server
tp_start_server "$DATA" --http-auth token --stable-age-s 2 --workers 1 --viewer-dir "$VDIR"
B=http://127.0.0.1:$TP_HTTP_PORT
tp_wait_for 10 token_ok
code=$(curl -sS -o /dev/null -w '%{http_code}' "$B/assets/link-ABCDEFGH.js")
[ "$code" = 404 ] || tp_fail "a symbolic link in assets/ was served: $code"
code=$(curl -sS -o /dev/null -w '%{http_code}' "$B/api/v1/studies")
[ "$code" = 401 ] || tp_fail "/api/v1/studies without a token: $code"
tp_log "ok: / and /assets open and cached (no-cache, immutable, ETag 304); traversal, hidden names, links 404; the API needs the token"

# ---- a result to look at ----
tp_check "storescu -xv pushes the CT" storescu -xv -aec TETRAPACS 127.0.0.1 "$TP_DICOM_PORT" "$CT"/*.dcm > /dev/null 2>&1
stable() { [ "$(tp_sql "$DATA" "SELECT state FROM series WHERE series_uid = '$UID_CT'")" = stable ]; }
tp_check "the series turns stable" tp_wait_for 20 stable
seed=$("$TP_PY" "$TP_ROOT/tests/bench/seg_seed.py" "$TP_SHARED/ct-abdomen/reference/totalsegmentator.nii.gz" 1)
curl -sS -o "$TP_TMP/post.json" -H "$H" -H 'Content-Type: application/json' -X POST \
  -d "{\"profile\": \"ct-organ\", \"params\": {\"seed_mm\": [${seed}], \"mesh\": {\"edge_mm\": 0}}}" "$B/api/v1/series/$UID_CT/jobs"
JOB=$("$TP_PY" -c 'import json,sys; print(json.load(open(sys.argv[1]))["id"])' "$TP_TMP/post.json")
jstate() { curl -sS -H "$H" "$B/api/v1/jobs/$JOB" | "$TP_PY" -c 'import json,sys; print(json.load(sys.stdin)["state"])'; }
for _ in $(seq 400); do s=$(jstate); [ "$s" = done ] && break; [ "$s" = failed ] && tp_fail "the ct-organ job failed"; sleep 0.5; done
[ "$(jstate)" = done ] || tp_fail "the ct-organ job is not done after 200 s"
# the volume served beside the mask, on the mask's grid
code=$(curl -sS -o "$TP_TMP/volume.nii.gz" -D "$TP_TMP/h" -w '%{http_code}' -H "$H" "$B/api/v1/series/$UID_CT/volume?profile=ct-organ")
[ "$code" = 200 ] || tp_fail "GET volume: $code"
curl -sS -o "$TP_TMP/mask.nii.gz" -H "$H" "$B/api/v1/series/$UID_CT/mask?profile=ct-organ"
"$TP_PY" - "$TP_TMP/volume.nii.gz" "$TP_TMP/mask.nii.gz" <<'PY' || tp_fail "the volume is not the mask's grid in HU"
import sys, nibabel as nib, numpy as np
v, m = nib.load(sys.argv[1]), nib.load(sys.argv[2])
assert v.shape == m.shape, (v.shape, m.shape)
assert np.allclose(v.affine, m.affine, atol=1e-3), (v.affine, m.affine)
d = np.asarray(v.dataobj)
assert d.min() <= -900 and d.max() >= 300, (d.min(), d.max())   # air and bone in HU
import os
print("volume", v.shape, v.get_data_dtype(), d.min(), d.max(), os.path.getsize(sys.argv[1]), "bytes; mask",
      os.path.getsize(sys.argv[2]), "bytes")
PY
tp_log "ok: ct-organ job $JOB done; GET .../volume is a NIfTI on the mask's grid"

# ---- the browser ----
# kept after the test (the temp dir is removed): /tmp/tp-viewer-shots.*
OUT=$(mktemp -d /tmp/tp-viewer-shots.XXXXXX)
TP_URL=$B TP_TOKEN=$TOKEN TP_SERIES=$UID_CT TP_OUT=$OUT TP_PLAYWRIGHT=$PW \
  timeout 150 node "$TP_ROOT/tests/integration/viewer_browser.mjs" || tp_fail "the browser run failed"
# the clicked seed, checked against nibabel's affine of the served volume (RAS -> LPS)
"$TP_PY" - "$TP_TMP/volume.nii.gz" "$OUT/seed.json" <<'PY' || tp_fail "the clicked seed is not the voxel's LPS point"
import json, sys, nibabel as nib, numpy as np
a, s = nib.load(sys.argv[1]).affine, json.load(open(sys.argv[2]))
lps = (a @ np.array(s["ijk"] + [1.0]))[:3] * np.array([-1, -1, 1])
assert np.allclose(lps, s["seed_mm"], atol=0.01), (lps, s["seed_mm"])
print("seed voxel", s["ijk"], "= LPS", np.round(lps, 2).tolist(), "mm, as the job's seed_mm", s["seed_mm"])
PY
tp_log "ok: viewer in chromium; screenshots in $OUT"
tp_stop_server
