#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# The worker's command line as users meet it (issue 17, "The worker CLI" and "Seeds"): --version,
# COMMAND --help (that command's usage only, every option in the synopsis), --opt=value, one JSON
# object on stdout for volume, segment, aom, meshinfo, progress on stderr (off with --quiet, JSON
# lines of proto/worker-events.schema.json with --progress json), messages in the user's terms
# (a text file given as DICOM, -o x.txt, aom label pairs and unused labels, several series in one
# folder, --series UID), and the seeds: --seed-mm (LPS), --seed-ras, --seed-voxel give the same mask; a seed
# outside says whether its RAS mirror would be inside; ct-organ without a seed and a seed to a
# profile that takes none are usage errors (exit 2, the usage line).
. "$(dirname "$0")/../lib.sh"
W=$TP_BIN/tetrapacs-worker
C=$TP_SHARED/ct-abdomen/dicom
R=$TP_SHARED/ct-abdomen/reference/totalsegmentator.nii.gz
GE=$TP_SHARED/mr-ge-table/In/GE/Exam1486_Laser794mm
set +e

tp_log "--version, --help"
v=$(grep -o '"[0-9][^"]*"' "$TP_ROOT/proto/version.h" | tr -d '"')
[ "$("$W" --version)" = "tetrapacs-worker $v" ] || tp_fail "--version: '$("$W" --version)', expected 'tetrapacs-worker $v'"
for cmd in volume segment aom mesh tetra meshinfo run; do
  "$W" $cmd --help > "$TP_TMP/h" 2>&1 || tp_fail "$cmd --help: exit $?"
  [ "$(grep -c '^usage:' "$TP_TMP/h")" -eq 1 ] || tp_fail "$cmd --help prints more than its own usage"
  grep -q "^usage: tetrapacs-worker $cmd " "$TP_TMP/h" || tp_fail "$cmd --help: not $cmd's usage"
  # every option of the option lines is in the synopsis (the lines before the first non-indented one)
  syn=$(awk 'NR == 1 {print; next} /^          / {print; next} {exit}' "$TP_TMP/h")
  # (an option's first form on its help line: -o for "-o, --output", else --name)
  for o in $(sed -n '/^options/,$p' "$TP_TMP/h" | tail -n +2 | grep -o -- '^ *-[a-z-][a-z0-9-]*' | sort -u); do
    grep -q -- "$o\b" <<< "$syn" || tp_fail "$cmd --help: $o missing from the synopsis"
  done
done
tp_log "ok: --version and each command's own --help"

tp_log "usage errors"
"$W" segment "$C" -o "$TP_TMP/x.nii.gz" --profile ct-organ 2> "$TP_TMP/err"; rc=$?
[ "$rc" -eq 2 ] || tp_fail "ct-organ without a seed: exit $rc, expected 2 (a usage error)"
grep -q "^usage: tetrapacs-worker segment" "$TP_TMP/err" || tp_fail "ct-organ without a seed: no usage line"
grep -q "needs a seed" "$TP_TMP/err" || tp_fail "ct-organ without a seed: $(head -n1 "$TP_TMP/err")"
"$W" segment "$C" -o "$TP_TMP/x.nii.gz" --profile ct-bone --seed-mm 1,2,3 2> "$TP_TMP/err"; rc=$?
[ "$rc" -eq 2 ] || tp_fail "a seed given to ct-bone: exit $rc, expected 2"
grep -q "takes no seed" "$TP_TMP/err" || tp_fail "seed to ct-bone: $(head -n1 "$TP_TMP/err")"
"$W" segment "$C" -o "$TP_TMP/x.txt" --profile ct-bone 2> "$TP_TMP/err"; rc=$?
[ "$rc" -eq 2 ] && grep -q "named .nii or .nii.gz" "$TP_TMP/err" || tp_fail "segment -o x.txt: exit $rc, $(head -n1 "$TP_TMP/err")"
"$W" volume "$C" -o "$TP_TMP/x.txt" 2> "$TP_TMP/err"; rc=$?
[ "$rc" -eq 2 ] && grep -q "named .nii or .nii.gz" "$TP_TMP/err" || tp_fail "volume -o x.txt: exit $rc, $(head -n1 "$TP_TMP/err")"
[ ! -e "$TP_TMP/x.txt" ] || tp_fail "-o x.txt written"
"$W" mesh --bogus x.nii 2> "$TP_TMP/err"; rc=$?
[ "$rc" -eq 2 ] && grep -q "unknown option '--bogus'" "$TP_TMP/err" || tp_fail "unknown option: exit $rc, $(head -n1 "$TP_TMP/err")"
"$W" mesh x.nii --label 2> "$TP_TMP/err"; rc=$?
[ "$rc" -eq 2 ] && grep -q "needs a value" "$TP_TMP/err" || tp_fail "missing value: exit $rc, $(head -n1 "$TP_TMP/err")"
tp_log "ok: usage errors exit 2 with the usage line"

tp_log "not DICOM, several series"
printf 'patient notes, not an image\n' > "$TP_TMP/notes.txt"
"$W" volume "$TP_TMP/notes.txt" -o "$TP_TMP/n.nii" 2> "$TP_TMP/err"; rc=$?
[ "$rc" -eq 46 ] || tp_fail "text file as DICOM: exit $rc, expected 46 (TP_ENOTDICOM)"
grep -q "not a DICOM file (no DICM prefix, no parsable dataset)" "$TP_TMP/err" || tp_fail "text file: $(cat "$TP_TMP/err")"
grep -q -i "suspension\|premature" "$TP_TMP/err" && tp_fail "text file: DCMTK's stream error shown"
mkdir -p "$TP_TMP/two"
for d in 02_Ax_fMRI_FF_I11.1_S15.9 06_Ax_fMRI_HF_I11.1_S15.9; do
  mkdir "$TP_TMP/two/$d"
  find -L "$GE/$d" -type f -exec ln -s {} "$TP_TMP/two/$d/" \;
done
"$W" volume "$TP_TMP/two" -o "$TP_TMP/two.nii" 2> "$TP_TMP/err"; rc=$?
[ "$rc" -eq 47 ] || tp_fail "two series: exit $rc, expected 47 (TP_ESERIES)"
grep -q "holds 2 series" "$TP_TMP/err" || tp_fail "two series not listed: $(cat "$TP_TMP/err")"
for d in 02_Ax_fMRI_FF_I11.1_S15.9 06_Ax_fMRI_HF_I11.1_S15.9; do
  uid=$(tp_dcm_tag "$(find -L "$GE/$d" -type f | head -n1)" 0020,000e)
  n=$(find -L "$GE/$d" -type f | wc -l)
  num=$(tp_dcm_tag "$(find -L "$GE/$d" -type f | head -n1)" 0020,0011)
  desc=$(tp_dcm_tag "$(find -L "$GE/$d" -type f | head -n1)" 0008,103e)
  # each series by its UID, number and description (what a user recognises), modality, type, files
  grep -q "$uid (series $num, \"$desc\", [A-Z]*, [^,]*, $n files)" "$TP_TMP/err" ||
    tp_fail "series $uid (series $num \"$desc\", $n files) not listed: $(cat "$TP_TMP/err")"
done
"$W" volume "$TP_TMP/two" --series="$uid" -o "$TP_TMP/two.nii" -q > "$TP_TMP/two.json" || tp_fail "--series $uid: exit $?"
"$W" volume "$GE/06_Ax_fMRI_HF_I11.1_S15.9" -o "$TP_TMP/one.nii" -q > /dev/null || tp_fail "volume of one series"
cmp "$TP_TMP/two.nii" "$TP_TMP/one.nii" || tp_fail "--series: not the series' own volume"
grep -q "\"series_uid\":\"$uid\"" "$TP_TMP/two.json" || tp_fail "--series: the result names another series"
"$W" volume "$TP_TMP/two" --series 1.2.3 -o "$TP_TMP/no.nii" 2> "$TP_TMP/err"; rc=$?
[ "$rc" -eq 47 ] && grep -q "no file of that series" "$TP_TMP/err" || tp_fail "--series of no file: exit $rc, $(cat "$TP_TMP/err")"
tp_log "ok: not-DICOM message, several series listed, --series picks one"

tp_log "volume: JSON on stdout, --quiet, --progress json"
"$W" volume "$C" -o "$TP_TMP/ct.nii.gz" > "$TP_TMP/v.json" 2> "$TP_TMP/v.err" || tp_fail "volume: exit $?"
"$TP_PY" -c 'import json, sys; j = json.load(open(sys.argv[1])); sys.exit(0 if j["command"] == "volume" and j["ok"] and j["geometry"]["dim"][2] == 20 else 1)' "$TP_TMP/v.json" ||
  tp_fail "volume's JSON: $(cat "$TP_TMP/v.json")"
grep -q "volume done in" "$TP_TMP/v.err" || tp_fail "volume: no progress on stderr"
"$W" volume "$C" -o "$TP_TMP/ct2.nii.gz" --quiet > /dev/null 2> "$TP_TMP/q.err" || tp_fail "volume --quiet"
[ ! -s "$TP_TMP/q.err" ] || tp_fail "--quiet: stderr not empty: $(cat "$TP_TMP/q.err")"
cmp "$TP_TMP/ct.nii.gz" "$TP_TMP/ct2.nii.gz" || tp_fail "--quiet changed the volume"
"$W" volume "$C" -o "$TP_TMP/ct3.nii.gz" --progress=json > /dev/null 2> "$TP_TMP/p.err" || tp_fail "volume --progress=json"
"$TP_PY" - "$TP_ROOT/proto/worker-events.schema.json" "$TP_TMP/p.err" <<'PY' || tp_fail "--progress json: lines not of the schema"
import json, sys
import jsonschema
schema = json.load(open(sys.argv[1]))
lines = [json.loads(l) for l in open(sys.argv[2])]
for l in lines:
    jsonschema.validate(l, schema)
kinds = [l["event"] for l in lines]
print(kinds)
assert kinds[0] == "start" and "stage" in kinds and "stage_done" in kinds, kinds
assert [l for l in lines if l["event"] == "progress"][-1]["fraction"] == 1
PY
# segment and mesh (the GE MR, generic): the LBF and remeshing stages in between, every line valid
"$W" segment "$GE/06_Ax_fMRI_HF_I11.1_S15.9" -o "$TP_TMP/g.nii.gz" --profile generic --progress json > /dev/null 2> "$TP_TMP/gs.err" ||
  tp_fail "segment --progress json: exit $?"
"$W" mesh "$TP_TMP/g.nii.gz" -o "$TP_TMP/g.vtu" --progress=json > /dev/null 2> "$TP_TMP/gm.err" || tp_fail "mesh --progress=json: exit $?"
"$TP_PY" - "$TP_ROOT/proto/worker-events.schema.json" "$TP_TMP/gs.err" "$TP_TMP/gm.err" <<'PY' || tp_fail "segment/mesh --progress json"
import json, sys
import jsonschema
schema = json.load(open(sys.argv[1]))
for path, stages in ((sys.argv[2], ["volume", "segment", "write"]), (sys.argv[3], ["surface", "remesh", "tetrahedra", "check", "write"])):
    lines = [json.loads(l) for l in open(path)]
    for l in lines:
        jsonschema.validate(l, schema)
    assert [l["stage"] for l in lines if l["event"] == "stage_done"] == stages, (path, lines)
    f = [l["fraction"] for l in lines if l["event"] == "progress"]
    assert f == sorted(f) and f[-1] == 1 and len(f) > len(stages), (path, f)
    print(path, len(lines), "lines, fractions", f[:4], "...")
PY
tp_log "ok: volume prints JSON; --quiet silent; --progress json lines valid"

tp_log "mesh takes the profile segment wrote into the mask's header"
"$TP_PY" - "$TP_TMP/g.nii.gz" "$TP_TMP" <<'PY' || tp_fail "the mask's header description"
import sys
import nibabel as nb
img = nb.load(sys.argv[1])
d = img.header["descrip"].tobytes().rstrip(b"\0").decode()
assert d == "tetrapacs profile=generic method=default", d
for name, text in (("hb", "tetrapacs profile=mr-brain method=lbf"), ("hx", "dcm2niix"), ("hy", "tetrapacs profile=bogus")):
    h = img.header.copy()
    h["descrip"] = text
    nb.save(nb.Nifti1Image(img.get_fdata().astype("uint8"), img.affine, h), "%s/%s.nii.gz" % (sys.argv[2], name))
PY
# name:mask:option:profile:from; the cleaning a header names must be the one its --profile gives
for spec in "hb:hb::mr-brain:mask header" "hx:hx::generic:default" "hy:hy::generic:default" \
            "hc:hb:--profile=ct-bone:ct-bone:option" "gb:g:--profile=mr-brain:mr-brain:option" "gg:g::generic:mask header"; do
  IFS=: read -r out f opt prof from <<< "$spec"
  "$W" mesh "$TP_TMP/$f.nii.gz" -o "$TP_TMP/$out.vtu" -q $opt > "$TP_TMP/$out.json" || tp_fail "mesh $f $opt: exit $?"
  "$TP_PY" -c 'import json, sys
j = json.load(open(sys.argv[1]))
print(sys.argv[1], j["profile"], j["profile_from"], "close_mm", j["clean"]["close_mm"])
sys.exit(0 if (j["profile"], j["profile_from"]) == (sys.argv[2], sys.argv[3]) else 1)' "$TP_TMP/$out.json" "$prof" "$from" ||
    tp_fail "mesh $f $opt: profile not $prof from $from"
done
"$TP_PY" - "$TP_TMP" <<'PY' || tp_fail "the cleaning of a profile from the header differs from --profile's"
import json, sys
def clean(n):
    c = json.load(open("%s/%s.json" % (sys.argv[1], n)))["clean"]
    return {k: v for k, v in c.items() if k != "seconds"}
assert clean("hb") == clean("gb"), (clean("hb"), clean("gb"))
assert clean("hx") == clean("gg") == clean("hy"), (clean("hx"), clean("gg"))
assert clean("hb") != clean("gg"), "mr-brain's cleaning is generic's"
PY
tp_log "ok: mesh's profile from the mask's header, --profile over it, generic otherwise"

tp_log "seeds: --seed-mm, --seed-ras, --seed-voxel (liver), --opt=value"
read -r lps < <("$TP_PY" "$TP_ROOT/tests/bench/seg_seed.py" "$R" 5)
read -r ras vox mir < <("$TP_PY" - "$TP_TMP/ct.nii.gz" "$lps" <<'PY'
import sys
import nibabel as nib, numpy as np
im = nib.load(sys.argv[1])
p = np.array([float(x) for x in sys.argv[2].split(",")])
ras = np.array([-p[0], -p[1], p[2]])
# the voxel nearest the seed (the worker's NIfTI: RAS sform of the same grid)
v = np.rint(np.linalg.inv(im.affine) @ np.append(ras, 1))[:3].astype(int)
c = im.affine @ np.append(v, 1)
# RAS coordinates of a voxel that, typed into --seed-mm (LPS), fall outside the grid: the user's
# mistake the mirror hint is for (searched along the slice's border, mid-volume)
inv = np.linalg.inv(im.affine)
nx, ny, nz = im.shape[:3]
mir = None
for i, j in [(a, b) for a in range(0, nx, 8) for b in (0, ny - 1)] + [(a, b) for a in (0, nx - 1) for b in range(0, ny, 8)]:
    r = im.affine @ np.array([i, j, nz // 2, 1.0])
    q = np.rint(inv @ np.array([-r[0], -r[1], r[2], 1.0]))[:3]
    if np.any(q < 0) or np.any(q >= np.array([nx, ny, nz])):
        mir = r[:3]
        break
assert mir is not None
print("%.4f,%.4f,%.4f" % tuple(ras), "%d,%d,%d" % tuple(v), "%.4f,%.4f,%.4f" % tuple(mir))
PY
)
tp_log "LPS $lps, RAS $ras, voxel $vox"
"$W" segment "$C" -o "$TP_TMP/lps.nii.gz" --profile=ct-organ --seed-mm="$lps" -q > "$TP_TMP/lps.json" || tp_fail "--seed-mm=: exit $?"
"$W" segment "$C" -o "$TP_TMP/ras.nii.gz" --profile ct-organ --seed-ras "$ras" -q > /dev/null || tp_fail "--seed-ras: exit $?"
cmp "$TP_TMP/lps.nii.gz" "$TP_TMP/ras.nii.gz" || tp_fail "--seed-ras gives another mask than --seed-mm"
"$W" segment "$C" -o "$TP_TMP/vox.nii.gz" --profile ct-organ --seed-voxel "$vox" -q > /dev/null || tp_fail "--seed-voxel: exit $?"
d=$("$TP_PY" "$TP_ROOT/tests/bench/seg_seed.py" --dice "$R" 5 "$TP_TMP/vox.nii.gz")
tp_log "--seed-voxel liver Dice $d"
awk -v a="$d" 'BEGIN {exit !(a >= 0.90)}' || tp_fail "--seed-voxel: liver Dice $d < 0.90"
# the RAS coordinates of a corner typed into --seed-mm: outside, and the mirror would be inside
"$W" segment "$C" -o "$TP_TMP/x.nii.gz" --profile ct-organ --seed-mm "$mir" -q > "$TP_TMP/m.json" 2> "$TP_TMP/err"; rc=$?
[ "$rc" -eq 81 ] || tp_fail "seed outside: exit $rc, expected 81 (TP_ESEED): $(cat "$TP_TMP/err")"
grep -q "outside the volume" "$TP_TMP/err" && grep -q "RAS mirror .* would be inside" "$TP_TMP/err" && grep -q -- "--seed-ras" "$TP_TMP/err" ||
  tp_fail "seed outside: no mirror hint: $(cat "$TP_TMP/err")"
grep -q '"ok":false' "$TP_TMP/m.json" || tp_fail "seed outside: no JSON result with ok false"
# and LPS coordinates typed into --seed-ras: the hint points to --seed-mm
neg=$(echo "$mir" | awk -F, '{printf "%.4f,%.4f,%.4f", -$1, -$2, $3}')
"$W" segment "$C" -o "$TP_TMP/x.nii.gz" --profile ct-organ --seed-ras "$neg" -q > /dev/null 2> "$TP_TMP/err"; rc=$?
[ "$rc" -eq 81 ] && grep -q "read as LPS.* would be inside" "$TP_TMP/err" && grep -q -- "give them with --seed-mm" "$TP_TMP/err" ||
  tp_fail "--seed-ras outside: exit $rc, $(cat "$TP_TMP/err")"
"$W" segment "$C" -o "$TP_TMP/x.nii.gz" --profile ct-organ --seed-mm 0,0,5000 -q 2> "$TP_TMP/err"; rc=$?
[ "$rc" -eq 81 ] && grep -q "mirror (x, y negated) is outside too" "$TP_TMP/err" || tp_fail "far seed: exit $rc, $(cat "$TP_TMP/err")"
"$W" segment "$C" -o "$TP_TMP/x.nii.gz" --profile ct-organ --seed-voxel 0,0,99 -q 2> "$TP_TMP/err"; rc=$?
[ "$rc" -eq 81 ] && grep -q "outside the 512x512x20 grid" "$TP_TMP/err" || tp_fail "voxel outside: exit $rc, $(cat "$TP_TMP/err")"
tp_log "ok: three seed forms, one mask; outside seeds explained"

tp_log "aom: label pairs, JSON, unused labels refused"
"$W" aom "$R" "$TP_TMP/lps.nii.gz" --labels 5:1 > "$TP_TMP/a.json" || tp_fail "aom --labels 5:1: exit $?"
"$TP_PY" - "$TP_TMP/a.json" "$d" <<'PY' || tp_fail "aom 5:1: $(cat "$TP_TMP/a.json")"
import json, sys
j = json.load(open(sys.argv[1]))
(l,) = j["labels"]
print(l)
assert l["label_a"] == 5 and l["label_b"] == 1 and l["aom"] >= 0.90, l
assert l["voxels_both"] <= min(l["voxels_a"], l["voxels_b"]) and l["voxels_both"] > 0
PY
"$W" aom "$R" "$TP_TMP/lps.nii.gz" --labels=5 > /dev/null 2> "$TP_TMP/err"; rc=$?
[ "$rc" -eq 2 ] && grep -q "label 5 is not used in $TP_TMP/lps.nii.gz (its labels: 1)" "$TP_TMP/err" ||
  tp_fail "aom with a label B does not use: exit $rc, $(cat "$TP_TMP/err")"
tp_log "ok: aom"

tp_log "meshinfo: JSON by default, --text"
"$W" tetra "$TP_SHARED/surfaces/heart_s2.off.gz" -o "$TP_TMP/h.vtu" -q > "$TP_TMP/t.json" || tp_fail "tetra: exit $?"
"$W" meshinfo "$TP_TMP/h.vtu" > "$TP_TMP/i.json" || tp_fail "meshinfo: exit $?"
"$TP_PY" -c 'import json, sys
j = json.load(open(sys.argv[1])); t = json.load(open(sys.argv[2]))
sys.exit(0 if j["valid"] and j["tetrahedra"] == t["tets"] and all(c["ok"] for c in j["checks"]) else 1)' "$TP_TMP/i.json" "$TP_TMP/t.json" ||
  tp_fail "meshinfo JSON: $(head -c 600 "$TP_TMP/i.json")"
"$W" meshinfo --text "$TP_TMP/h.vtu" | grep -q "^result: valid" || tp_fail "meshinfo --text"
tp_log "ok: meshinfo"
echo "worker_cli: passed"
