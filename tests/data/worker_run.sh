#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# `tetrapacs-worker run JOB.json` on real series. A mask+mesh job (generic profile) on the GE MR
# phantom series: every stdout line a valid event (python json), start first, one result last,
# fractions rising to 1, a stage_done per stage; the result's sizes and XXH3-128 hashes those of
# the files; no temporary left; the mask equal (nibabel: voxels and affine, and bytes) to the
# offline `segment` of the same files, the mesh byte-identical to the offline `mesh` of that
# mask; report.json with its fields. A degraded mesh (the quality stage stopped by a Steiner cap)
# is said on a warning line, the result line, report.json, and by the offline mesh (exit 106
# without --allow-degraded) and tetra; so is a mesh whose dihedral angles leave [18, 160].
# LBF params reach the segmentation as the CLI options do; mesh.clean's thresholds the mask's
# cleaning as mesh's options do (params_used, the report's clean, the same VTU). The CT (JPEG 2000) with ct-organ: the
# spleen from a seed, mask and mesh equal to the offline segment and mesh, Dice >= 0.90.
# Refusals: invalid specs exit 110 naming the field; memory_mb too small exits 3 (TP_ENOMEM); an
# output_dir that cannot be written, a report that cannot be created and a failing fsync fail
# cleanly with no temporary left; a wrong series UID is refused (42); another parent than
# parent_pid is refused (11); a worker whose parent is killed dies with it.
. "$(dirname "$0")/../lib.sh"
W=$TP_BIN/tetrapacs-worker
SH=$(realpath "$TP_SHARED") # a spec's directories are canonical (no ".." component)
GE=$SH/mr-ge-table/In/GE/Exam1486_Laser794mm/06_Ax_fMRI_HF_I11.1_S15.9
CT=$SH/ct-abdomen/dicom
PY=$TP_PY

uid_of() { dcmdump +P 0020,000e "$(ls -d "$1"/* | head -1)" | sed 's/.*\[\(.*\)\].*/\1/'; }
GE_UID=$(uid_of "$GE")
CT_UID=$(uid_of "$CT")
[ -n "$GE_UID" ] && [ -n "$CT_UID" ] || tp_fail "no SeriesInstanceUID read with dcmdump"

# spec JOB DIR SERIES_UID PROFILE OUT STAGES PARAMS [EXTRA]: a spec naming every file of DIR
spec() {
  "$PY" - "$@" <<'PY'
import json, os, sys
job, d, uid, prof, out, stages, params = sys.argv[1:8]
extra = json.loads(sys.argv[8]) if len(sys.argv) > 8 else {}
s = {"version": 1, "job_id": int(job), "series_uid": uid, "series_dir": d,
     "files": sorted(os.listdir(d)), "profile": prof, "params": json.loads(params),
     "output_dir": out, "stages": stages.split(","), "threads": 2,
     "limits": {"memory_mb": 0, "nice": 0, "timeout_s": 600}}
s.update(extra)
print(json.dumps(s))
PY
}

# check_events OUT.jsonl OUTDIR: the event stream of a successful job and its files
check_events() {
  "$PY" - "$1" "$2" <<'PY'
import json, os, sys, xxhash
lines = open(sys.argv[1]).read().splitlines()
ev = [json.loads(l) for l in lines]          # every stdout line is JSON
assert ev[0]["event"] == "start", ev[0]
assert ev[-1]["event"] == "result", ev[-1]
assert sum(e["event"] in ("result", "error") for e in ev) == 1
assert all(e["job"] == ev[0]["job"] for e in ev)
fr = [e["fraction"] for e in ev if e["event"] == "progress"]
assert fr == sorted(fr) and 0 <= fr[0] and fr[-1] == 1, fr
done = [e["stage"] for e in ev if e["event"] == "stage_done"]
started = [e["stage"] for e in ev if e["event"] == "stage"]
assert done == started, (started, done)
assert all(e["seconds"] >= 0 for e in ev if e["event"] == "stage_done")
res = ev[-1]
names = sorted(os.listdir(sys.argv[2]))
assert names == sorted(f["name"] for f in res["files"]), (names, res["files"])
for f in res["files"]:
    b = open(os.path.join(sys.argv[2], f["name"]), "rb").read()
    assert f["size"] == len(b), f
    assert f["hash"] == xxhash.xxh3_128_hexdigest(b), f
print("events ok:", len(ev), "lines, stages", done, "files", [(f["name"], f["size"]) for f in res["files"]])
PY
}

# same_mask A B: voxels and affine equal through nibabel
same_mask() {
  "$PY" - "$1" "$2" <<'PY'
import sys, numpy as np, nibabel as nib
a, b = nib.load(sys.argv[1]), nib.load(sys.argv[2])
da, db = np.asarray(a.dataobj), np.asarray(b.dataobj)
assert da.shape == db.shape and np.array_equal(da, db), "voxels differ"
assert np.array_equal(a.affine, b.affine), (a.affine, b.affine)
assert da.max() > 0, "empty mask"
print("mask equal:", da.shape, "labels", np.unique(da).tolist(), "voxels set", int((da > 0).sum()))
PY
}

# expect_fail RC SUBSTRING SPEC OUTDIR: exit status RC, one error line whose message has SUBSTRING,
# no result line, and nothing in OUTDIR but what was there (no .tmp-*, no outputs)
expect_fail() {
  local want=$1 sub=$2 sp=$3 od=$4 rc=0
  "$W" run "$sp" > "$TP_TMP/f.out" 2> "$TP_TMP/f.err" || rc=$?
  [ "$rc" -eq "$want" ] || { cat "$TP_TMP/f.out" "$TP_TMP/f.err"; tp_fail "$(basename "$sp"): exit $rc, expected $want"; }
  "$PY" - "$TP_TMP/f.out" "$sub" "$want" <<'PY' || { cat "$TP_TMP/f.out"; tp_fail "$(basename "$sp"): error line"; }
import json, sys
ev = [json.loads(l) for l in open(sys.argv[1]).read().splitlines()]
err = [e for e in ev if e["event"] == "error"]
assert len(err) == 1 and ev[-1] is err[0] and not any(e["event"] == "result" for e in ev), ev
assert sys.argv[2] in err[0]["message"], err[0]
assert err[0]["exit"] == int(sys.argv[3]), err[0]
print("refused:", err[0]["code"], err[0]["exit"], err[0]["message"])
PY
  if [ -d "$od" ]; then
    ! ls -A "$od" | grep -E '^\.tmp-[0-9]+-(mask\.nii\.gz|mesh\.vtu)$|^mask\.nii\.gz$|^mesh\.vtu$|^report\.json$' ||
      tp_fail "$(basename "$sp"): files left in $od: $(ls -A "$od")"
  fi
}

tp_log "mask+mesh job, generic, GE MR phantom"
OUT=$TP_TMP/results/ge/generic # parents missing: run creates them
spec 41 "$GE" "$GE_UID" generic "$OUT" mask,mesh '{}' > "$TP_TMP/ge.json"
t0=$(date +%s%N)
rc=0
"$W" run "$TP_TMP/ge.json" > "$TP_TMP/ge.out" 2> "$TP_TMP/ge.err" || rc=$?
[ "$rc" -eq 0 ] || { cat "$TP_TMP/ge.err"; tp_fail "run exited $rc"; }
t1=$(date +%s%N)
tp_log "run took $(( (t1 - t0) / 1000000 )) ms"
check_events "$TP_TMP/ge.out" "$OUT" || tp_fail "event lines or files"
[ "$(stat -c %a "$OUT")" = 755 ] || tp_fail "output_dir mode $(stat -c %a "$OUT"), expected 755"
"$W" segment "$GE" -o "$TP_TMP/ge_off.nii.gz" --profile generic > /dev/null || tp_fail "offline segment"
same_mask "$OUT/mask.nii.gz" "$TP_TMP/ge_off.nii.gz" || tp_fail "run's mask differs from segment's"
cmp "$OUT/mask.nii.gz" "$TP_TMP/ge_off.nii.gz" || tp_fail "mask bytes differ"
"$W" mesh "$TP_TMP/ge_off.nii.gz" -o "$TP_TMP/ge_off.vtu" > "$TP_TMP/ge_mesh.json" || tp_fail "offline mesh"
cmp "$OUT/mesh.vtu" "$TP_TMP/ge_off.vtu" || tp_fail "run's mesh differs from mesh's"
"$PY" - "$OUT/report.json" "$GE_UID" "$OUT" <<'PY' || tp_fail "report.json"
import json, os, sys, xxhash
r = json.load(open(sys.argv[1]))
for k in ("job_id", "series_uid", "profile", "version", "params", "params_used", "threads", "degraded",
          "input", "geometry", "segment", "mesh", "files", "timings"):
    assert k in r, k
assert r["job_id"] == 41 and r["series_uid"] == sys.argv[2] and r["profile"] == "generic"
assert r["degraded"] is False and "degraded_reason" not in r
g = r["geometry"]
assert len(g["dim"]) == 3 and len(g["ijk_to_lps"]) == 4 and g["frame"] == "LPS"
m = r["mesh"]
assert m["tets"] > 0 and m["degraded"] is False
q = m["quality"]
assert sum(q["dihedral_hist"]["counts"]) == 6 * m["tets"], q
assert sum(q["radius_edge_hist"]["counts"]) == m["tets"]
assert len(m["cdt"]["hist_after"]) == 18
for st in ("volume", "segment", "surface", "remesh", "tetrahedra", "check", "total"):
    assert st in r["timings"], st
for f in r["files"]:
    assert f["hash"] == xxhash.xxh3_128_hexdigest(open(os.path.join(sys.argv[3], f["name"]), "rb").read())
assert r["params_used"]["lbf"]["sigma"] == 3 and r["params_used"]["mesh"]["label"] == 0
print("report ok: tets", m["tets"], "min dihedral", round(q["min_dihedral"], 2), "timings", r["timings"])
PY

tp_log "a degraded mesh is never silent (the quality stage stopped by mesh.max_steiner); mesh.clean's thresholds reach the cleaning"
# 100: this mask's boundary recovery needs more than 80 Steiner points and its quality stage more than
# 110, so the cap stops the quality stage only (a cap below recovery's need is TP_ERECOVER, no mesh)
OUTD=$TP_TMP/results/ge/degraded
spec 44 "$GE" "$GE_UID" generic "$OUTD" mask,mesh \
  '{"mesh":{"max_steiner":100,"clean":{"min_component_mm3":50,"fill_cavities":false}}}' > "$TP_TMP/gd.json"
"$W" run "$TP_TMP/gd.json" > "$TP_TMP/gd.out" 2> "$TP_TMP/gd.err" || { cat "$TP_TMP/gd.err"; tp_fail "degraded run failed"; }
check_events "$TP_TMP/gd.out" "$OUTD" || tp_fail "degraded run: events"
"$PY" - "$TP_TMP/gd.out" "$OUTD/report.json" <<'PY' || tp_fail "degraded: not said"
import json, sys
ev = [json.loads(l) for l in open(sys.argv[1])]
w = [e for e in ev if e["event"] == "warning"]
# the fallback said after "tetrahedra"; a mesh also outside the quality bar said after "check"
assert w and w[0]["stage"] == "tetrahedra" and "quality stage failed" in w[0]["message"], w
assert all(x["stage"] == "check" and "quality bar" in x["message"] for x in w[1:]) and len(w) <= 2, w
assert ev[-1]["event"] == "result" and ev[-1]["degraded"] is True, ev[-1]
r = json.load(open(sys.argv[2]))
assert r["degraded"] is True and "Steiner point cap 100" in r["degraded_reason"], r.get("degraded_reason")
assert r["mesh"]["degraded"] is True and r["params_used"]["mesh"]["max_steiner"] == 100
# the given thresholds over generic's (min 10 mm^3, cavities filled, no closing or opening), as run
assert r["params_used"]["mesh"]["clean"] == {"enabled": True, "min_component_mm3": 50, "fill_cavities": False,
                                             "close_mm": 0, "open_mm": 0, "max_piece_mm3": 0}, r["params_used"]["mesh"]
c = r["mesh"]["clean"]
assert c["ran"] is True and c["min_component_mm3"] == 50 and c["fill_cavities"] is False, c
assert all(k in c for k in ("components_before", "components_after", "genus_before", "genus_after")), c
print("degraded said:", w[0]["message"], "; clean: components", c["components_before"], "->", c["components_after"],
      "genus", c["genus_before"], "->", c["genus_after"])
PY
grep -q "degraded" "$TP_TMP/gd.err" || tp_fail "degraded: no line on stderr"
rc=0
"$W" mesh "$OUTD/mask.nii.gz" -o "$TP_TMP/gd_off.vtu" --max-steiner 100 --min-component-mm3 50 --no-fill \
  > "$TP_TMP/gd_mesh.json" 2> "$TP_TMP/gd_mesh.err" || rc=$?
[ "$rc" -eq 106 ] || tp_fail "offline degraded mesh: exit $rc, expected 106 (TP_EDEGRADED) without --allow-degraded"
"$W" mesh "$OUTD/mask.nii.gz" -o "$TP_TMP/gd_off.vtu" --max-steiner 100 --min-component-mm3 50 --no-fill --allow-degraded \
  > "$TP_TMP/gd_mesh.json" \
  2> "$TP_TMP/gd_mesh.err" || tp_fail "offline degraded mesh with --allow-degraded"
cmp "$OUTD/mesh.vtu" "$TP_TMP/gd_off.vtu" || tp_fail "degraded: run's mesh differs from mesh's"
"$PY" -c 'import json,sys; r=json.load(open(sys.argv[1])); sys.exit(0 if r["degraded"] is True and r["degraded_reason"] else 1)' \
  "$TP_TMP/gd_mesh.json" || tp_fail "mesh does not print degraded"
grep -q "degraded" "$TP_TMP/gd_mesh.err" || tp_fail "mesh: no degraded line on stderr"
"$W" tetra "$SH/surfaces/heart_s2.off.gz" -o "$TP_TMP/h.vtu" --max-steiner 4000 > "$TP_TMP/h.json" 2> /dev/null || tp_fail "tetra"
"$PY" -c 'import json,sys; r=json.load(open(sys.argv[1])); sys.exit(0 if r["degraded"] is True and r["quality_fallback"] is True else 1)' \
  "$TP_TMP/h.json" || tp_fail "tetra does not print degraded"

tp_log "LBF params reach the segmentation as segment's options"
OUT2=$TP_TMP/results/ge/params
spec 42 "$GE" "$GE_UID" generic "$OUT2" mask '{"lbf":{"sigma":2,"max_iter":40,"lambda":0.004,"coarse":false}}' > "$TP_TMP/gp.json"
"$W" run "$TP_TMP/gp.json" > "$TP_TMP/gp.out" 2> "$TP_TMP/gp.err" || { cat "$TP_TMP/gp.err"; tp_fail "params run failed"; }
check_events "$TP_TMP/gp.out" "$OUT2" || tp_fail "params run: events"
"$W" segment "$GE" -o "$TP_TMP/gp_off.nii.gz" --profile generic --sigma 2 --max-iter 40 --lambda 0.004 --no-coarse > /dev/null ||
  tp_fail "offline segment with params"
same_mask "$OUT2/mask.nii.gz" "$TP_TMP/gp_off.nii.gz" || tp_fail "params: masks differ"
cmp -s "$OUT2/mask.nii.gz" "$OUT/mask.nii.gz" && tp_fail "params had no effect (mask equal to the defaults')"

tp_log "mask+mesh job, ct-organ, the CT (JPEG 2000): the spleen from a seed, the surface meshed as it is"
SEED=$("$PY" "$TP_ROOT/tests/bench/seg_seed.py" "$SH/ct-abdomen/reference/totalsegmentator.nii.gz" 1)
OUT3=$TP_TMP/results/ct/ct-organ
spec 43 "$CT" "$CT_UID" ct-organ "$OUT3" mask,mesh "{\"seed_mm\":[$SEED],\"mesh\":{\"label\":1,\"edge_mm\":0}}" > "$TP_TMP/ct.json"
t0=$(date +%s%N)
"$W" run "$TP_TMP/ct.json" > "$TP_TMP/ct.out" 2> "$TP_TMP/ct.err" || { cat "$TP_TMP/ct.err"; tp_fail "CT run failed"; }
t1=$(date +%s%N)
tp_log "CT run took $(( (t1 - t0) / 1000000 )) ms"
check_events "$TP_TMP/ct.out" "$OUT3" || tp_fail "CT run: events"
"$W" segment "$CT" -o "$TP_TMP/ct_off.nii.gz" --profile ct-organ --seed-mm "$SEED" > /dev/null || tp_fail "offline CT segment"
same_mask "$OUT3/mask.nii.gz" "$TP_TMP/ct_off.nii.gz" || tp_fail "CT: masks differ"
# the job cleans the mask with its profile's thresholds, as `mesh --profile` does; a mesh outside
# the quality bar is a degraded result, stored and said, not a failed job
"$W" mesh "$TP_TMP/ct_off.nii.gz" -o "$TP_TMP/ct_off.vtu" --label 1 --edge-mm 0 --profile ct-organ --allow-degraded \
  > "$TP_TMP/ct_mesh.json" || tp_fail "offline CT mesh"
cmp "$OUT3/mesh.vtu" "$TP_TMP/ct_off.vtu" || tp_fail "CT: run's mesh differs from mesh's"
"$PY" - "$OUT3/report.json" "$TP_TMP/ct.out" "$TP_TMP/ct_mesh.json" <<'PY' || tp_fail "CT: degraded"
import json, sys
r = json.load(open(sys.argv[1])); m = r["mesh"]
ev = [json.loads(l) for l in open(sys.argv[2])]
off = json.load(open(sys.argv[3]))
outside = m["min_dihedral"] < 18 or m["max_dihedral"] > 160
assert r["degraded"] == m["degraded"] == off["degraded"] == (outside or m["cdt"]["quality_fallback"]), (r["degraded"], m)
assert ev[-1]["event"] == "result" and ev[-1]["degraded"] == r["degraded"]
if outside:
    assert "quality bar [18, 160]" in r["degraded_reason"], r["degraded_reason"]
    assert any(e["event"] == "warning" and e["stage"] == "check" for e in ev)
assert m["clean"]["ran"] is True and m["clean"]["components_after"] == 1 and m["regions"] == 1, m["clean"]
o = r["segment"]["organ"]  # the adaptive growing is kept only from a region with no leak cut
assert isinstance(o["adapted"], bool) and (not o["adapted"] or o["leak_drop"] == 0), o
print("CT mesh: dihedral %.2f..%.2f degraded %s; genus %d -> %d" % (m["min_dihedral"], m["max_dihedral"], r["degraded"],
      m["clean"]["genus_before"], m["clean"]["genus_after"]))
PY
d=$("$PY" "$TP_ROOT/tests/bench/seg_seed.py" --dice "$SH/ct-abdomen/reference/totalsegmentator.nii.gz" 1 "$OUT3/mask.nii.gz")
tp_log "spleen Dice vs TotalSegmentator: $d"
awk -v a="$d" 'BEGIN {exit !(a >= 0.90)}' || tp_fail "spleen Dice $d < 0.90"

tp_log "invalid specs: exit 110 with the field named"
F=$TP_TMP/results/bad
spec 50 "$GE" "$GE_UID" generic "$F" mask '{}' '{"files":["../06_Ax_fMRI_HF_I11.1_S15.9/x"]}' > "$TP_TMP/b1.json"
expect_fail 110 "files[0]" "$TP_TMP/b1.json" "$F"
[ ! -e "$F" ] || tp_fail "an invalid spec created its output_dir"
spec 51 "$GE" "$GE_UID" generic "$F" mask '{"lbf":{"sigma":100}}' > "$TP_TMP/b2.json"
expect_fail 110 "params.lbf.sigma" "$TP_TMP/b2.json" "$F"
spec 52 "$GE" "$GE_UID" ct-organ "$F" mask '{}' > "$TP_TMP/b3.json"
expect_fail 110 "params.seed_mm" "$TP_TMP/b3.json" "$F"
spec 53 "$GE" "$GE_UID" generic "$F" mesh '{}' > "$TP_TMP/b4.json"
expect_fail 110 "stages" "$TP_TMP/b4.json" "$F"
echo '{"version":1,' > "$TP_TMP/b5.json"
expect_fail 110 "not JSON" "$TP_TMP/b5.json" "$F"
grep -q '"job":0' "$TP_TMP/f.out" || tp_fail "a spec without a job id: error line not for job 0"
"$W" run "$TP_TMP/nonexistent.json" > "$TP_TMP/f.out" 2>&1 && tp_fail "a missing spec file accepted"

if [ -n "${TP_SANITIZE:-}" ]; then
  tp_log "memory_mb: skipped under the sanitizers (ASan reserves terabytes of address space)"
else
  tp_log "memory_mb too small: TP_ENOMEM (3)"
  F=$TP_TMP/results/mem
  spec 60 "$GE" "$GE_UID" generic "$F" mask,mesh '{}' '{"limits":{"memory_mb":32,"nice":0,"timeout_s":60}}' > "$TP_TMP/m.json"
  expect_fail 3 "" "$TP_TMP/m.json" "$F"
  grep -q '"code":"TP_ENOMEM"' "$TP_TMP/f.out" || tp_fail "memory: not TP_ENOMEM"
fi

tp_log "output_dir that cannot be written"
: > "$TP_TMP/plainfile"
spec 61 "$GE" "$GE_UID" generic "$TP_TMP/plainfile/out" mask '{}' > "$TP_TMP/o1.json"
expect_fail 4 "output_dir" "$TP_TMP/o1.json" "$TP_TMP/plainfile"
# the report's temporary name taken by a directory: the mask was written, then the report fails;
# the mask's temporary must be gone and nothing look complete
F=$TP_TMP/results/noreport
mkdir -p "$F/.tmp-62-report.json/x"
spec 62 "$GE" "$GE_UID" generic "$F" mask '{}' > "$TP_TMP/o2.json"
expect_fail 4 "report.json" "$TP_TMP/o2.json" "$F"
[ "$(ls -A "$F")" = ".tmp-62-report.json" ] || tp_fail "left in $F: $(ls -A "$F")"
# fsync of the outputs fails (the fault injector): TP_EIO, no temporary left
F=$TP_TMP/results/fsync
echo "file .tmp-63-" > "$TP_TMP/fault.ctl"
# under ASan the injector comes before ASan's runtime in the library list (as in ingest_fsyncfail)
[ -z "${TP_SANITIZE:-}" ] || export ASAN_OPTIONS="${ASAN_OPTIONS:-}${ASAN_OPTIONS:+:}verify_asan_link_order=0"
spec 63 "$GE" "$GE_UID" generic "$F" mask '{}' > "$TP_TMP/o3.json"
LD_PRELOAD=$TP_TOOLS/fsyncfail.so TP_FAULT_CTL=$TP_TMP/fault.ctl expect_fail 4 "fsync" "$TP_TMP/o3.json" "$F"
[ -s "$TP_TMP/fault.ctl.hits" ] || tp_fail "the fsync failure was not injected"
[ -z "$(ls -A "$F")" ] || tp_fail "left after a failed fsync: $(ls -A "$F")"

tp_log "wrong series, wrong parent, parent killed"
F=$TP_TMP/results/wrong
spec 64 "$GE" "1.2.3.4" generic "$F" mask '{}' > "$TP_TMP/w1.json"
expect_fail 42 "series_uid" "$TP_TMP/w1.json" "$F"
spec 65 "$GE" "$GE_UID" generic "$F" mask '{}' '{"parent_pid":1}' > "$TP_TMP/w2.json"
expect_fail 11 "parent_pid" "$TP_TMP/w2.json" "$F"
spec 66 "$CT" "$CT_UID" ct-bone "$TP_TMP/results/orphan" mask '{}' > "$TP_TMP/w3.json"
bash -c '"$1" run "$2" > /dev/null 2>&1 & echo $! > "$3"; wait' _ "$W" "$TP_TMP/w3.json" "$TP_TMP/w3.pid" &
PARENT=$!
disown "$PARENT" # its death by SIGKILL is the test, not news
for i in $(seq 1 50); do [ -s "$TP_TMP/w3.pid" ] && break; sleep 0.1; done
CHILD=$(cat "$TP_TMP/w3.pid")
sleep 0.5
kill -0 "$CHILD" 2> /dev/null || tp_fail "the orphan test's worker was not running"
kill -9 "$PARENT"
for i in $(seq 1 30); do kill -0 "$CHILD" 2> /dev/null || break; sleep 0.1; done
if kill -0 "$CHILD" 2> /dev/null; then kill -9 "$CHILD"; tp_fail "the worker outlived its parent by 3 s"; fi
tp_log "worker run ok"
