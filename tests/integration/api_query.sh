#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# api_query: finding studies, series and instances over HTTP (issue 15), against a real tetrapacsd
# and worker on loopback with curl. Pushed with storescu: the shared CT (20 slices, JPEG 2000,
# storescu -xv), the MR brain (142 slices of 178 x 142, oblique), and two small studies made
# of CT slices with dcmodify (new UIDs): B (3 slices: PatientID "PAT_B%1", Smith^Anna, 20230115,
# accession "ACC[2]", Modality MR) and C (2 slices: PAT_C, smith^bob, 20240229, ACC-3).
# Checked: the study list (newest first, the DICOM attributes, modalities and counts), every
# filter with * and ? (PatientName case-insensitive, the others exact; "%", "_" and "[" in a
# value match only themselves; an SQL quote is a value like any other), StudyDate exact and the
# three range forms, paging (limit, offset, total, more), 400 naming the parameter for bad
# dates, limits, offsets and unknown parameters; one study and its series; 400 invalid_uid and
# 404 on every path parameter; the series' geometry against the worker's volume report and the
# NIfTI nibabel reads (dims, spacing, orientation) for the CT and the oblique MR; geometry null
# with its reason for rows without pixel spacing (as an index of schema version < 5 has them);
# the instances in InstanceNumber order with their positions, paged; the stored file
# byte-identical to DATA's and the same dataset as the pushed file, ETag the index's hash,
# 304, Range 206, HEAD; a symbolic link or a path outside dicom/ in a row refused (500), a file
# of another size 503 file_replaced; the per-profile result states none -> queued/running ->
# ready -> stale and failed with its reason; the report (the worker's report.json) 200, 304,
# 400 and 404. The job of the result states runs on study D, a 128 x 128 x 3 block of the shared CT
# (api_helpers/small_ct.sh: the real worker on a small real series, about 3 s of CPU where the
# whole CT's ct-bone mesh takes 50), pushed after the study list's checks.
set -euo pipefail
. "$(dirname "$0")/../lib.sh"
. "$(dirname "$0")/api_helpers/small_ct.sh"

CT=$TP_SHARED/ct-abdomen/dicom
MR=$TP_SHARED/mr-brain/dicom
UID_CT=$(tp_dcm_tag "$CT/001.dcm" 0020,000e)
ST_CT=$(tp_dcm_tag "$CT/001.dcm" 0020,000d)
UID_MR=$(tp_dcm_tag "$MR/0001.dcm" 0020,000e)
ST_MR=$(tp_dcm_tag "$MR/0001.dcm" 0020,000d)

# the two small studies: fresh study and series UIDs (2.25.<random 128 bits>) set alike in
# their files, a new SOP Instance UID per file (dcmodify -gin)
newuid() { "$TP_PY" -c 'import uuid; print("2.25.%d" % uuid.uuid4().int)'; }
mkdir -p "$TP_TMP/b" "$TP_TMP/c"
cp "$CT/003.dcm" "$CT/004.dcm" "$CT/005.dcm" "$TP_TMP/b/" && cp "$CT/010.dcm" "$CT/011.dcm" "$TP_TMP/c/"
chmod u+w "$TP_TMP"/b/*.dcm "$TP_TMP"/c/*.dcm
dcmodify -q -nb -m "(0020,000d)=$(newuid)" -m "(0020,000e)=$(newuid)" -m "(0010,0020)=PAT_B%1" \
  -m "(0010,0010)=Smith^Anna" -m "(0008,0020)=20230115" -m "(0008,0050)=ACC[2]" -m "(0008,0060)=MR" -gin "$TP_TMP"/b/*.dcm
dcmodify -q -nb -m "(0020,000d)=$(newuid)" -m "(0020,000e)=$(newuid)" -m "(0010,0020)=PAT_C" \
  -m "(0010,0010)=smith^bob" -m "(0008,0020)=20240229" -m "(0008,0050)=ACC-3" -gin "$TP_TMP"/c/*.dcm
ST_B=$(tp_dcm_tag "$TP_TMP/b/003.dcm" 0020,000d)
ST_C=$(tp_dcm_tag "$TP_TMP/c/010.dcm" 0020,000d)
UID_C=$(tp_dcm_tag "$TP_TMP/c/010.dcm" 0020,000e)
[ "$ST_B" != "$ST_CT" ] && [ "$(tp_dcm_tag "$TP_TMP/b/004.dcm" 0020,000d)" = "$ST_B" ] || tp_fail "dcmodify did not make study B"

DATA=$TP_TMP/data
tp_start_server "$DATA" --stable-age-s 2 --workers 1 --auto-profile none
B=http://127.0.0.1:$TP_HTTP_PORT
A=$B/api/v1
tp_check "storescu -xv pushes the CT" storescu -xv -aec TETRAPACS 127.0.0.1 "$TP_DICOM_PORT" "$CT"/*.dcm > /dev/null 2>&1
tp_check "storescu pushes the MR brain" storescu -aec TETRAPACS 127.0.0.1 "$TP_DICOM_PORT" "$MR"/*.dcm > /dev/null 2>&1
tp_check "storescu -xv pushes studies B and C" \
  storescu -xv -aec TETRAPACS 127.0.0.1 "$TP_DICOM_PORT" "$TP_TMP"/b/*.dcm "$TP_TMP"/c/*.dcm > /dev/null 2>&1

# get URL [curl args...]: CODE, $TP_TMP/body, $TP_TMP/headers
get() {
  local u=$1; shift
  rm -f "$TP_TMP/body"
  CODE=$(curl -sS -g -o "$TP_TMP/body" -D "$TP_TMP/headers" -w '%{http_code}' "$@" "$u")
}
header() { tr -d '\r' < "$TP_TMP/headers" | sed -n "s/^$1: //Ip" | tail -n1; }
json() { "$TP_PY" -c 'import json,sys; o=json.load(open(sys.argv[1])); print(eval(sys.argv[2]))' "$TP_TMP/body" "$1"; }
# expect URL CODE: the status, and a JSON error body when it is not 200
expect() {
  get "$1"
  [ "$CODE" = "$2" ] || tp_fail "GET $1: $CODE (expected $2): $(head -c 300 "$TP_TMP/body")"
}
# studies QUERY EXPECTED: the StudyInstanceUIDs of /studies?QUERY, in order, comma-separated
studies() {
  expect "$A/studies?$1" 200
  local got
  got=$(json '",".join(s["StudyInstanceUID"] for s in o["studies"])')
  [ "$got" = "$2" ] || tp_fail "/studies?$1: $got (expected $2)"
}
# bad QUERY PARAM: /studies?QUERY is 400 and its message names PARAM
bad() {
  expect "$A/studies?$1" 400
  json 'o["error"]["message"]' | grep -q "^$2" || tp_fail "/studies?$1: the error does not name $2: $(cat "$TP_TMP/body")"
  json 'o["error"]["code"]' | grep -Eq '^(invalid_query|unknown_parameter)$' || tp_fail "/studies?$1: code $(cat "$TP_TMP/body")"
}

# ---- the study list ----
ALL="$ST_MR,$ST_C,$ST_B,$ST_CT"
studies "" "$ALL"
[ "$(json 'o["total"], o["limit"], o["offset"], o["more"]')" = "(4, 100, 0, False)" ] || tp_fail "paging fields: $(cat "$TP_TMP/body")"
"$TP_PY" -c 'import json,sys; o=json.load(open(sys.argv[1])); s={s["StudyInstanceUID"]: s for s in o["studies"]}
ct = s[sys.argv[4]]
assert (ct["PatientID"], ct["PatientName"], ct["StudyDate"], ct["AccessionNumber"], ct["ModalitiesInStudy"],
        ct["NumberOfStudyRelatedSeries"], ct["NumberOfStudyRelatedInstances"]) == ("TS-CT-001", "Anon^CT", "20221208", "", ["CT"], 1, 20), ct
assert s[sys.argv[2]]["NumberOfStudyRelatedInstances"] == 142 and s[sys.argv[2]]["ModalitiesInStudy"] == ["MR"], s[sys.argv[2]]
assert (s[sys.argv[3]]["PatientID"], s[sys.argv[3]]["AccessionNumber"], s[sys.argv[3]]["NumberOfStudyRelatedInstances"]) == ("PAT_B%1", "ACC[2]", 3), s[sys.argv[3]]
assert s[sys.argv[3]]["url"] == "/api/v1/studies/" + sys.argv[3]' "$TP_TMP/body" "$ST_MR" "$ST_B" "$ST_CT" || tp_fail "study rows: $(cat "$TP_TMP/body")"
tp_log "ok: 4 studies, newest first, with their attributes and counts"

# ---- matching ----
studies "PatientID=PAT_*" "$ST_C,$ST_B"
studies "PatientID=PAT_B%251" "$ST_B"          # "%" and "_" literal
studies "PatientID=PAT%25" ""                  # "%" is no wildcard
studies "PatientID=PAT_?" "$ST_C"
studies "PatientID=pat_c" ""                   # IDs are case-sensitive
studies "PatientID=*" "$ALL"                   # universal
studies "PatientID=" "$ALL"
studies "PatientName=SMITH*" "$ST_C,$ST_B"     # names are not
studies "PatientName=smith%5E%3Fnna" "$ST_B"   # smith^?nna
studies "PatientName=*%5EANNA" "$ST_B"         # *^ANNA
studies "AccessionNumber=ACC%5B2%5D" "$ST_B"   # ACC[2]: "[" literal
studies "AccessionNumber=ACC*" "$ST_C,$ST_B"
studies "Modality=MR" "$ST_MR,$ST_B"
studies "Modality=C?" "$ST_C,$ST_CT"
studies "StudyDate=20221208" "$ST_CT"
studies "StudyDate=20230101-20241231" "$ST_C,$ST_B"
studies "StudyDate=-20230115" "$ST_B,$ST_CT"
studies "StudyDate=20230116-" "$ST_MR,$ST_C"
studies "StudyDate=20230101-&Modality=MR&PatientName=smith*" "$ST_B"
studies "PatientID=%27%20OR%201%3D1%20--" ""   # ' OR 1=1 --
studies "PatientName=x%27)%3B%20DROP%20TABLE%20studies%3B--" ""
studies "" "$ALL"                              # still there
tp_log "ok: wildcards, escaping, case, dates, combined filters"

# ---- paging ----
studies "limit=1" "$ST_MR"
[ "$(json 'o["total"], o["more"]')" = "(4, True)" ] || tp_fail "limit=1: $(cat "$TP_TMP/body")"
studies "limit=2&offset=2" "$ST_B,$ST_CT"
[ "$(json 'o["more"]')" = False ] || tp_fail "the last page says more"
studies "offset=9" ""
[ "$(json 'o["total"]')" = 4 ] || tp_fail "offset past the end: total $(json 'o["total"]')"
studies "limit=1000" "$ALL"
tp_log "ok: limit, offset, total, more"

# ---- 400s naming the parameter ----
bad "StudyDate=2022-12-08" StudyDate
bad "StudyDate=20221301" StudyDate
bad "StudyDate=20230230" StudyDate
bad "StudyDate=20240101-20230101" StudyDate
bad "StudyDate=-" StudyDate
bad "limit=0" limit
bad "limit=1001" limit
bad "limit=ten" limit
bad "offset=-1" offset
bad "offset=1.5" offset
bad "Foo=bar" Foo
bad "patientid=PAT_C" patientid
bad "PatientID=a%01b" PatientID
tp_log "ok: 400 for bad values and unknown parameters, each named"

# ---- one study, its series ----
expect "$A/studies/$ST_CT" 200
[ "$(json 'o["StudyInstanceUID"], o["PatientID"], o["NumberOfStudyRelatedSeries"]')" = "('$ST_CT', 'TS-CT-001', 1)" ] || tp_fail "study: $(cat "$TP_TMP/body")"
expect "$A/studies/$ST_CT/series" 200
[ "$(json '[(s["SeriesInstanceUID"], s["Modality"], s["NumberOfSeriesRelatedInstances"]) for s in o["series"]]')" = "[('$UID_CT', 'CT', 20)]" ] ||
  tp_fail "series of the CT study: $(cat "$TP_TMP/body")"
for p in "studies/1.2.x" "studies/1..2" "studies/$(printf '1.%.0s' $(seq 40))1" "studies/1.2.x/series" "series/1.2.x" \
         "series/1.2.x/instances" "instances/1.2.x/file" "series/.1.2/report?profile=ct-bone"; do
  expect "$A/$p" 400
  [ "$(json 'o["error"]["code"]')" = invalid_uid ] || tp_fail "$p: $(cat "$TP_TMP/body")"
done
for p in studies/1.2.3.4.5:unknown_study studies/1.2.3.4.5/series:unknown_study series/1.2.3.4.5:unknown_series \
         series/1.2.3.4.5/instances:unknown_series instances/1.2.3.4.5/file:unknown_instance \
         "series/1.2.3.4.5/report?profile=ct-bone:unknown_series"; do
  expect "$A/${p%:*}" 404
  [ "$(json 'o["error"]["code"]')" = "${p##*:}" ] || tp_fail "${p%:*}: $(cat "$TP_TMP/body")"
done
expect "$A/studies/$ST_CT?x=1" 400
tp_log "ok: a study, its series; 400 invalid_uid and 404 on every path parameter"

# ---- geometry against the worker's volume and nibabel ----
stable() { [ "$(tp_sql "$DATA" "SELECT count(*) FROM series WHERE state = 'stable'")" = 4 ]; }
tp_check "every series turns stable" tp_wait_for 30 stable
for s in "$UID_CT" "$UID_MR"; do
  "$TP_BIN/tetrapacs-worker" volume "$DATA"/dicom/*/"$s" -o "$TP_TMP/$s.nii.gz" --report "$TP_TMP/$s.json" > /dev/null ||
    tp_fail "the worker's volume of $s"
  expect "$A/series/$s" 200
  "$TP_PY" - "$TP_TMP/body" "$TP_TMP/$s.json" "$TP_TMP/$s.nii.gz" <<'EOF' || tp_fail "the geometry of $s: $(cat "$TP_TMP/body")"
import json, sys
import nibabel as nib, numpy as np
o, v = json.load(open(sys.argv[1])), json.load(open(sys.argv[2]))
img = nib.load(sys.argv[3])
g = o["geometry"]
assert o["geometry_unknown"] is None and o["state"] == "stable", o
assert g["dims"] == v["geometry"]["dim"][:3] == list(img.shape[:3]), (g["dims"], v["geometry"]["dim"], img.shape)
assert g["rows"] == g["dims"][1] and g["columns"] == g["dims"][0]
assert np.allclose(g["spacing_mm"], v["geometry"]["spacing_mm"], atol=1e-4), (g["spacing_mm"], v["geometry"]["spacing_mm"])
assert np.allclose(g["spacing_mm"], img.header.get_zooms()[:3], atol=1e-4), (g["spacing_mm"], img.header.get_zooms())
assert abs(g["slice_spacing"] - v["geometry"]["slice_step_mm"]) < 1e-4 and g["uniform"]
# the orientation: the volume's i and j axes (LPS) are the row and column directions
m = np.array(v["geometry"]["ijk_to_lps"])
assert np.allclose(m[:3, 0] / np.linalg.norm(m[:3, 0]), g["orientation"][:3], atol=1e-4)
assert np.allclose(m[:3, 1] / np.linalg.norm(m[:3, 1]), g["orientation"][3:], atol=1e-4)
assert abs(abs(np.dot(m[:3, 2] / np.linalg.norm(m[:3, 2]), g["normal"])) - 1) < 1e-6
# nibabel's affine is RAS: its columns are the LPS ones with x and y negated
lps = img.affine[:3, :3] * np.array([[-1], [-1], [1]])
assert np.allclose(lps, m[:3, :3], atol=1e-4), (lps, m)
print("dims %s spacing %s" % (g["dims"], g["spacing_mm"]))
EOF
done
[ "$(json 'o["Modality"], o["NumberOfSeriesRelatedInstances"], o["SeriesInstanceUID"]')" = "('MR', 142, '$UID_MR')" ] || tp_fail "the MR series: $(cat "$TP_TMP/body")"
tp_log "ok: geometry of the CT and the oblique MR as the worker's volume and nibabel have it"

# rows without pixel spacing and orientation (as schema version 4 left them): unknown, with why
sqlite3 -cmd ".timeout 10000" "$DATA/index.sqlite" "UPDATE instances SET pixel_spacing = NULL, image_orientation = NULL
  WHERE series_pk = (SELECT pk FROM series WHERE series_uid = '$UID_C')"
expect "$A/series/$UID_C" 200
[ "$(json 'o["geometry"] is None and "schema version 5" in o["geometry_unknown"]')" = True ] || tp_fail "old rows: $(cat "$TP_TMP/body")"
tp_log "ok: geometry null with its reason for rows without spacing"

# ---- instances and their files ----
expect "$A/series/$UID_CT/instances" 200
"$TP_PY" - "$TP_TMP/body" "$CT" <<'EOF' || tp_fail "instances of the CT: $(head -c 400 "$TP_TMP/body")"
import json, subprocess, sys, glob
o = json.load(open(sys.argv[1]))
assert o["total"] == 20 and len(o["instances"]) == 20 and o["more"] is False, o["total"]
nums = [i["InstanceNumber"] for i in o["instances"]]
assert nums == sorted(nums), nums
src = {}
for f in glob.glob(sys.argv[2] + "/*.dcm"):
    out = subprocess.run(["dcmdump", "-q", "-Un", "+P", "0008,0018", "+P", "0020,0032", f], capture_output=True, text=True).stdout
    sop = out.split("[")[1].split("]")[0]
    pos = [float(x) for x in out.split("[")[2].split("]")[0].split("\\")]
    src[sop] = pos
for i in o["instances"]:
    assert i["ImagePositionPatient"] == src[i["SOPInstanceUID"]], i
    assert i["url"] == "/api/v1/instances/%s/file" % i["SOPInstanceUID"]
EOF
expect "$A/series/$UID_CT/instances?limit=5&offset=5" 200
[ "$(json 'len(o["instances"]), o["total"], o["more"]')" = "(5, 20, True)" ] || tp_fail "a page of instances: $(cat "$TP_TMP/body")"
SIXTH=$(json 'o["instances"][0]["SOPInstanceUID"]')
expect "$A/series/$UID_CT/instances" 200
[ "$(json 'o["instances"][5]["SOPInstanceUID"]')" = "$SIXTH" ] || tp_fail "the page does not start at the 6th instance"
expect "$A/series/$UID_CT/instances?limit=0" 400
expect "$A/series/$UID_CT/instances?sort=x" 400
tp_log "ok: 20 instances by InstanceNumber with their positions, paged"
SOP1=$(tp_dcm_tag "$MR/0001.dcm" 0008,0018)
expect "$A/instances/$SOP1" 200
"$TP_PY" - "$TP_TMP/body" "$MR/0001.dcm" "$UID_MR" <<'EOF' || tp_fail "one MR instance: $(cat "$TP_TMP/body")"
import json, subprocess, sys
o = json.load(open(sys.argv[1]))
out = subprocess.run(["dcmdump", "-q", "+P", "0028,0030", "+P", "0020,0037", "+P", "0020,0032", "+P", "0020,0013", sys.argv[2]],
                     capture_output=True, text=True).stdout.splitlines()
val = lambda tag: [l.split("[")[1].split("]")[0] for l in out if l.startswith("(" + tag)][0]
nums = lambda tag: [float(x) for x in val(tag).split("\\")]
assert o["SeriesInstanceUID"] == sys.argv[3] and (o["Rows"], o["Columns"]) == (178, 142), o
assert o["PixelSpacing"] == nums("0028,0030") and o["ImageOrientationPatient"] == nums("0020,0037"), o
assert o["ImagePositionPatient"] == nums("0020,0032") and o["InstanceNumber"] == int(val("0020,0013")), o
EOF
expect "$A/instances/1.2.3.4.5" 404
tp_log "ok: one instance with the attributes its file has"

SRC=$CT/007.dcm
SOP=$(tp_dcm_tag "$SRC" 0008,0018)
ROW=$(tp_sql "$DATA" "SELECT path || '|' || size || '|' || hash FROM instances WHERE sop_uid = '$SOP'")
IFS='|' read -r RPATH RSIZE RHASH <<< "$ROW"
F=$A/instances/$SOP/file
get "$F"
[ "$CODE" = 200 ] || tp_fail "GET the file: $CODE $(head -c 200 "$TP_TMP/body")"
cmp -s "$TP_TMP/body" "$DATA/$RPATH" || tp_fail "the file served is not DATA/$RPATH"
tp_dcm_same "$TP_TMP/body" "$SRC" || tp_fail "the file served is not the dataset pushed"
[ "$(header Content-Type)" = application/dicom ] || tp_fail "Content-Type $(header Content-Type)"
[ "$(header ETag)" = "\"$RHASH\"" ] || tp_fail "ETag $(header ETag), the row's hash $RHASH"
[ "$(header Content-Length)" = "$RSIZE" ] || tp_fail "Content-Length $(header Content-Length), size $RSIZE"
"$TP_PY" -c 'import sys, xxhash; assert xxhash.xxh3_128_hexdigest(open(sys.argv[1], "rb").read()) == sys.argv[2]' "$TP_TMP/body" "$RHASH" ||
  tp_fail "the body's XXH3-128 is not the ETag"
ETAG=$(header ETag)
get "$F" -H "If-None-Match: $ETAG"
[ "$CODE" = 304 ] && [ ! -s "$TP_TMP/body" ] || tp_fail "If-None-Match: $CODE"
get "$F" -H "Range: bytes=128-131"
[ "$CODE" = 206 ] && [ "$(cat "$TP_TMP/body")" = DICM ] && [ "$(header Content-Range)" = "bytes 128-131/$RSIZE" ] ||
  tp_fail "Range 128-131: $CODE $(header Content-Range)"
CODE=$(curl -sS -I -o /dev/null -w '%{http_code}' "$F")
[ "$CODE" = 200 ] || tp_fail "HEAD: $CODE"
tp_log "ok: the stored file byte-identical, ETag = its hash, 304, 206, HEAD"

# refusals: a row whose path leaves dicom/, a symbolic link, a file of another size
SOP2=$(tp_dcm_tag "$CT/008.dcm" 0008,0018)
P2=$(tp_sql "$DATA" "SELECT path FROM instances WHERE sop_uid = '$SOP2'")
sqlite3 -cmd ".timeout 10000" "$DATA/index.sqlite" "UPDATE instances SET path = 'dicom/../index.sqlite' WHERE sop_uid = '$SOP2'"
expect "$A/instances/$SOP2/file" 500
[ "$(json 'o["error"]["code"]')" = unsafe_path ] || tp_fail "a path with ..: $(cat "$TP_TMP/body")"
sqlite3 -cmd ".timeout 10000" "$DATA/index.sqlite" "UPDATE instances SET path = 'results/x.dcm' WHERE sop_uid = '$SOP2'"
expect "$A/instances/$SOP2/file" 500
sqlite3 -cmd ".timeout 10000" "$DATA/index.sqlite" "UPDATE instances SET path = '$P2' WHERE sop_uid = '$SOP2'"
expect "$A/instances/$SOP2/file" 200
mv "$DATA/$P2" "$TP_TMP/moved.dcm" && ln -s "$TP_TMP/moved.dcm" "$DATA/$P2"
expect "$A/instances/$SOP2/file" 500
rm "$DATA/$P2" && mv "$TP_TMP/moved.dcm" "$DATA/$P2"
chmod u+w "$DATA/$P2" && printf x >> "$DATA/$P2"
expect "$A/instances/$SOP2/file" 503
[ "$(json 'o["error"]["code"]')" = file_replaced ] && [ "$(header Retry-After)" = 1 ] || tp_fail "another size: $(cat "$TP_TMP/body")"
truncate -s -1 "$DATA/$P2"
expect "$A/instances/$SOP2/file" 200
tp_log "ok: .. or outside dicom/ in a row and a symbolic link 500, another size 503"

# ---- result states and the report ----
# on study D (slices 009-011 of the shared CT cut to 128 x 128 about the spine by
# api_helpers/small_ct.sh): the real worker's whole ct-bone job on a small real series, pushed
# now so that the study list above has the four studies it checks
UID_D=$(tp_small_ct "$TP_TMP/d" 192 280 128 128 009 011 -m "(0020,000d)=$(newuid)" -m "(0010,0020)=PAT_D")
ST_D=$(tp_dcm_tag "$TP_TMP/d/009.dcm" 0020,000d)
tp_check "storescu -xv pushes study D" storescu -xv -aec TETRAPACS 127.0.0.1 "$TP_DICOM_PORT" "$TP_TMP"/d/*.dcm > /dev/null 2>&1
stable_d() { [ "$(tp_sql "$DATA" "SELECT state FROM series WHERE series_uid = '$UID_D'")" = stable ]; }
tp_check "study D turns stable" tp_wait_for 30 stable_d
expect "$A/series/$UID_D" 200
[ "$(json 'sorted(set(p["state"] for p in o["results"].values()))')" = "['none']" ] || tp_fail "results before any job: $(cat "$TP_TMP/body")"
expect "$A/series/$UID_D/report?profile=ct-bone" 404
[ "$(json 'o["error"]["code"]')" = no_result ] || tp_fail "report without a result: $(cat "$TP_TMP/body")"
expect "$A/series/$UID_D/report?profile=nope" 400
[ "$(json 'o["error"]["code"]')" = unknown_profile ] || tp_fail "unknown profile: $(cat "$TP_TMP/body")"
expect "$A/series/$UID_D/report" 400
# the job: GET mask queues it (202); the series shows queued or running, then ready
get "$A/series/$UID_D/mask?profile=ct-bone"
[ "$CODE" = 202 ] || tp_fail "GET mask: $CODE"
JOB=$(json 'o["id"]')
expect "$A/series/$UID_D" 200
[ "$(json 'o["results"]["ct-bone"]["state"] in ("queued", "running") and o["results"]["ct-bone"]["job_id"] == '"$JOB"'')" = True ] ||
  tp_fail "results after the request: $(cat "$TP_TMP/body")"
seen=""
for _ in $(seq 1000); do
  expect "$A/series/$UID_D" 200
  st=$(json 'o["results"]["ct-bone"]["state"]')
  case "$st" in ready) break ;; queued|running) seen="$seen $st" ;; *) tp_fail "ct-bone state $st: $(cat "$TP_TMP/body")" ;; esac
  sleep 0.2
done
[ "$st" = ready ] || tp_fail "the job is not ready after 200 s"
tp_log "ok: ct-bone states:$(echo "$seen" | tr ' ' '\n' | uniq | tr '\n' ' ')-> ready"
RP=$(json 'o["results"]["ct-bone"]["report"]')
expect "$B$RP" 200
[ "$(header Content-Type)" = application/json ] || tp_fail "report Content-Type $(header Content-Type)"
RF=$DATA/results/$UID_D/ct-bone/report.json
cmp -s "$TP_TMP/body" "$RF" || tp_fail "the report served is not $RF"
[ "$(json 'o["job_id"] == '"$JOB"' and o["profile"] == "ct-bone" and o["geometry"]["dim"][:3] == [128, 128, 3]')" = True ] ||
  tp_fail "report: $(head -c 300 "$TP_TMP/body")"
DG=$(json 'o["degraded"]') # a mesh that leaves the quality bar is stored, served, and said so
RH=$(tp_sql "$DATA" "SELECT hash FROM result_files WHERE series_uid = '$UID_D' AND profile = 'ct-bone' AND kind = 'report'")
[ "$(header ETag)" = "\"$RH\"" ] || tp_fail "report ETag $(header ETag), row $RH"
get "$B$RP" -H "If-None-Match: \"$RH\""
[ "$CODE" = 304 ] || tp_fail "report If-None-Match: $CODE"
expect "$A/series/$UID_D/report?profile=ct-organ" 404
tp_log "ok: report 200 (the worker's report.json, ETag its hash), 304, 400, 404"
expect "$A/series/$UID_D" 200
[ "$(json 'o["results"]["ct-bone"]["degraded"]')" = "$DG" ] || tp_fail "series results: degraded not the report's ($DG)"
tp_log "ok: the series' ct-bone result says degraded $DG, as its report"

# failed: study C's series with one stored file cut short; its job fails with a reason
FC=$DATA/$(tp_sql "$DATA" "SELECT path FROM instances i JOIN series s ON s.pk = i.series_pk WHERE s.series_uid = '$UID_C' LIMIT 1")
chmod u+w "$FC" && truncate -s $(( $(stat -c %s "$FC") / 2 )) "$FC"
curl -sS -o /dev/null -X POST -d '{"profile": "ct-bone"}' "$A/series/$UID_C/jobs"
failed() { expect "$A/series/$UID_C" 200; [ "$(json 'o["results"]["ct-bone"]["state"]')" = failed ]; }
tp_check "study C's job turns failed" tp_wait_for 60 failed
[ -n "$(json 'o["results"]["ct-bone"]["reason"]')" ] || tp_fail "failed without a reason: $(cat "$TP_TMP/body")"
tp_log "ok: failed with reason: $(json 'o["results"]["ct-bone"]["reason"]' | head -c 100)"

# stale: a late instance of study D (the study list, asked first, is cached: the push must show)
studies "PatientID=PAT_D" "$ST_D"
[ "$(json 'o["studies"][0]["NumberOfStudyRelatedInstances"]')" = 3 ] || tp_fail "study D before the late instance"
studies "PatientID=PAT_D" "$ST_D"
late=$TP_TMP/late.dcm
cp "$TP_TMP/d/009.dcm" "$late" && chmod u+w "$late" && dcmodify -q -nb -gin "$late"
tp_check "the late instance is stored" storescu -xv -aec TETRAPACS 127.0.0.1 "$TP_DICOM_PORT" "$late" > /dev/null 2>&1
stale() { expect "$A/series/$UID_D" 200; [ "$(json 'o["results"]["ct-bone"]["state"]')" = stale ]; }
tp_check "study D's result turns stale" tp_wait_for 20 stale
[ "$(json 'o["NumberOfSeriesRelatedInstances"]')" = 4 ] || tp_fail "4 instances after the late one"
studies "PatientID=PAT_D" "$ST_D"
[ "$(json 'o["studies"][0]["NumberOfStudyRelatedInstances"]')" = 4 ] || tp_fail "the study list still counts 3 after a push"
tp_log "ok: stale after a late instance; the study list follows the push"

tp_stop_server_checked
tp_log "PASS api_query"
