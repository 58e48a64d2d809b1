#!/usr/bin/python3
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
"""tetrapacs-worker volume against its peers on the shared data (issue 3).

- dicom-ts: each of the 9 transfer syntaxes (a Siemens mosaic of 35 slices of 64x64) -> values
  identical to dcm2niix's Ref/N.nii, matched through both geometries, positions within 1e-3 mm.
- mr-ge-table: both series (feet-first, head-first): the first stack equals the reference's first
  volume; --all-stacks equals the 4-D reference; positions within 1e-3 mm.
- ct-abdomen (JPEG 2000): identical to an independent decode (gdcmconv --raw, then our
  uncompressed path) and to dcm2niix run here.
- mr-brain and a phantom group: identical to dcm2niix run here.
- Philips scaling: slices of the MR brain made Philips files (Manufacturer, RescaleSlope 2.5 and
  Intercept 10, the private ScaleSlope (2005,100E) = 0.04 under "Philips MR Imaging DD 001"), in
  explicit and implicit VR: dcm2niix's default values (v RS + RI) / (RS SS) within float precision,
  "scaling": "philips-precise" in the report; --philips-scaling display gives the Rescale only; the
  same private tag in a file of another manufacturer is not applied.
Matching "through both geometries": our voxel grid is mapped through our affine and the inverse
of the reference's; the mapping must be a permutation/flip of the axes landing on integer voxels,
and the values at corresponding voxels must be equal. The qform must agree with the sform.
"""
import glob
import os
import shutil
import subprocess
import sys
import tempfile

import nibabel as nb
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from tplib import SHARED, WORKER, check, failures  # noqa: E402
TMP = tempfile.mkdtemp(prefix="tp-volume-ref.")



def worker(*args):
    r = subprocess.run([WORKER, "volume", *args], capture_output=True, text=True)
    if r.returncode != 0:
        print(r.stderr)
    return r.returncode


def match(ours, ref, ref_vol=None, label="", rtol=0.0):
    """Returns (values identical (within rtol of the largest value when given), max position
    difference in mm)."""
    a, b = nb.load(ours), nb.load(ref)
    A, B = np.asarray(a.dataobj), np.asarray(b.dataobj)
    if ref_vol is not None:
        B = B[..., ref_vol]
    if A.ndim != B.ndim or A.shape[3:] != B.shape[3:]:
        check(False, f"{label}: shapes {A.shape} vs {B.shape}")
        return False, np.inf
    M = np.linalg.inv(b.affine) @ a.affine  # our ijk -> reference ijk
    R = M[:3, :3]
    P = np.round(R)
    perm = np.abs(R - P).max() < 1e-3 and (np.abs(P).sum(0) == 1).all() and (np.abs(P).sum(1) == 1).all()
    if not check(perm, f"{label}: voxel correspondence is a permutation/flip of the axes"):
        return False, np.inf
    idx = np.indices(A.shape[:3]).reshape(3, -1)
    q = P @ idx + M[:3, 3:4]
    qi = np.round(q).astype(int)
    inside = (qi >= 0).all() and (qi < np.array(B.shape[:3])[:, None]).all()
    if not check(inside and np.abs(q - qi).max() < 1e-2, f"{label}: every voxel lands on a reference voxel"):
        return False, np.inf
    va, vb = A[idx[0], idx[1], idx[2]].astype(np.float64), B[qi[0], qi[1], qi[2]].astype(np.float64)
    same = np.array_equal(va, vb) if rtol == 0 else np.abs(va - vb).max() <= rtol * np.abs(vb).max()
    h = lambda x: np.vstack([x, np.ones(x.shape[1])])
    mm = np.abs(a.affine @ h(idx) - b.affine @ h(qi))[:3].max()
    qs = np.abs(a.get_qform() - a.get_sform()).max()
    check(qs < 1e-3, f"{label}: qform agrees with sform ({qs:.2g})")
    return same, mm


def dcm2niix(src, name):
    out = os.path.join(TMP, "d2n")
    os.makedirs(out, exist_ok=True)
    subprocess.run(["dcm2niix", "-b", "n", "-z", "n", "-o", out, "-f", name, src], capture_output=True, check=True)
    return os.path.join(out, name + ".nii")


try:
    # dicom-ts: 9 transfer syntaxes of one mosaic
    for n in range(1, 10):
        out = os.path.join(TMP, f"ts{n}.nii")
        if not check(worker(os.path.join(SHARED, "dicom-ts", "In", f"{n}.dcm"), "-o", out) == 0, f"dicom-ts {n}.dcm converts"):
            continue
        same, mm = match(out, os.path.join(SHARED, "dicom-ts", "Ref", f"{n}.nii"), label=f"dicom-ts {n}")
        check(nb.load(out).shape == (64, 64, 35), f"dicom-ts {n}: mosaic split into 64x64x35")
        check(same, f"dicom-ts {n}: values identical to dcm2niix Ref/{n}.nii")
        check(mm < 1e-3, f"dicom-ts {n}: positions within 1e-3 mm of the reference ({mm:.2g} mm)")

    # GE table series: first stack and --all-stacks
    for d, ref in (("02_Ax_fMRI_FF", "GE_1486_2_Ax_fMRI.nii"), ("06_Ax_fMRI_HF", "GE_1486_6_Ax_fMRI.nii")):
        src = glob.glob(os.path.join(SHARED, "mr-ge-table", "In", "GE", "*", d + "*"))[0]
        refp = os.path.join(SHARED, "mr-ge-table", "Ref", ref)
        o1, o4 = os.path.join(TMP, d + ".nii.gz"), os.path.join(TMP, d + "_4d.nii.gz")
        rep = os.path.join(TMP, d + ".json")
        if check(worker(src, "-o", o1, "--report", rep) == 0, f"{d}: converts"):
            same, mm = match(o1, refp, ref_vol=0, label=d)
            check(same, f"{d}: first stack equals the reference's first volume")
            check(mm < 1e-3, f"{d}: positions within 1e-3 mm ({mm:.2g} mm)")
            import json
            r = json.load(open(rep))
            check(r["stack_count"] == 5 and all(s["slices"] == 10 for s in r["stacks"]),
                  f"{d}: report lists 5 stacks of 10 slices")
        if check(worker(src, "-o", o4, "--all-stacks") == 0, f"{d}: --all-stacks converts"):
            same, mm = match(o4, refp, label=d + " 4-D")
            check(nb.load(o4).shape == (64, 64, 10, 5), f"{d}: --all-stacks is 64x64x10x5")
            check(same, f"{d}: --all-stacks equals the 4-D reference")
            check(mm < 1e-3, f"{d}: 4-D positions within 1e-3 mm ({mm:.2g} mm)")

    # CT (JPEG 2000): against gdcmconv --raw then our uncompressed path, and dcm2niix
    ct = os.path.join(SHARED, "ct-abdomen", "dicom")
    raw = os.path.join(TMP, "ct-raw")
    os.makedirs(raw)
    for f in sorted(glob.glob(os.path.join(ct, "*.dcm"))):
        subprocess.run(["gdcmconv", "--raw", f, os.path.join(raw, os.path.basename(f))], check=True)
    ts = subprocess.run(["dcmdump", "-q", "+P", "0002,0010", os.path.join(raw, "001.dcm")], capture_output=True, text=True).stdout
    check("LittleEndianExplicit" in ts, "gdcmconv --raw wrote uncompressed files")
    oj, orw = os.path.join(TMP, "ct.nii"), os.path.join(TMP, "ct_raw.nii")
    if check(worker(ct, "-o", oj) == 0 and worker(raw, "-o", orw) == 0, "CT converts (JPEG 2000 and raw)"):
        a, b = nb.load(oj), nb.load(orw)
        check(np.array_equal(np.asarray(a.dataobj), np.asarray(b.dataobj)) and np.allclose(a.affine, b.affine, atol=1e-6),
              "CT: JPEG 2000 decode identical to gdcmconv --raw + uncompressed path")
        same, mm = match(oj, dcm2niix(ct, "ct"), label="CT vs dcm2niix")
        check(same and mm < 1e-3, f"CT: identical to dcm2niix (HU), positions {mm:.2g} mm")
        hu = np.asarray(a.dataobj)
        check(hu.min() >= -1100 and hu.max() > 500 and np.median(hu) < 0, "CT values are HU (air ~ -1000, bone > 500)")

    for name, src in (("mr-brain", os.path.join(SHARED, "mr-brain", "dicom")),
                      ("phantom-g1", os.path.join(SHARED, "phantom", "group1_n3_rf0", "dicom"))):
        o = os.path.join(TMP, name + ".nii.gz")
        if check(worker(src, "-o", o) == 0, f"{name}: converts"):
            same, mm = match(o, dcm2niix(src, name), label=name)
            # dcm2niix derives its slice vector differently from IPPs rounded to 1e-4 mm; our k
            # column is the mean step over the whole stack, so each slice sits on its own IPP.
            check(same and mm < 1e-2, f"{name}: identical to dcm2niix, positions within 0.01 mm ({mm:.2g} mm)")
            files = sorted(glob.glob(os.path.join(src, "*.dcm")))
            txt = subprocess.run(["dcmdump", "-q", "+P", "0020,0032", *files], capture_output=True, text=True).stdout
            ipp = np.array([[float(x) for x in l.split("[")[1].split("]")[0].split("\\")] for l in txt.splitlines() if "(0020,0032)" in l])
            img = nb.load(o)
            n = img.shape[2]
            # our voxel (0, 0, k) in LPS = RAS * (-1, -1, 1)
            ours = (img.affine @ np.vstack([np.zeros((2, n)), np.arange(n), np.ones(n)]))[:3].T * [-1, -1, 1]
            d = np.abs(ours[:, None, :] - ipp[None, :, :]).max(2).min(0).max()
            check(len(ipp) == n and d < 1e-3, f"{name}: every file's ImagePositionPatient is a slice corner of ours within 1e-3 mm ({d:.2g} mm)")

    # Philips: the private ScaleSlope, as dcm2niix applies it by default
    import json
    dic = os.path.join(TMP, "philips.dic")  # the tag's VR for dcmodify (in no Debian dictionary)
    with open(dic, "w") as f:
        f.write('(2005,"Philips MR Imaging DD 001",0e)\tFL\tScaleSlope\t1\tPrivateTag\n')
    env = dict(os.environ, DCMDICTPATH="/usr/share/libdcmtk17/dicom.dic:" + dic)
    brain = sorted(glob.glob(os.path.join(SHARED, "mr-brain", "dicom", "*.dcm")))[68:72]
    for kind, manufacturer in (("explicit", "Philips Medical Systems"), ("implicit", "Philips"), ("other", "SIEMENS")):
        d = os.path.join(TMP, "philips-" + kind)
        os.makedirs(d)
        for f in brain:
            shutil.copy(f, d)
        files = sorted(glob.glob(os.path.join(d, "*.dcm")))
        subprocess.run(["dcmodify", "-nb", "-i", f"(0008,0070)={manufacturer}", "-i", "(0028,1053)=2.5",
                        "-i", "(0028,1052)=10", "-i", "(2005,0010)=Philips MR Imaging DD 001",
                        "-i", "(2005,100e)=0.04", *files], env=env, check=True, capture_output=True)
        if kind == "implicit":
            for f in files:
                subprocess.run(["dcmconv", "+ti", f, f], env=env, check=True, capture_output=True)
        o, od, rep = os.path.join(TMP, f"ph-{kind}.nii"), os.path.join(TMP, f"ph-{kind}-d.nii"), os.path.join(TMP, f"ph-{kind}.json")
        if not check(worker(d, "-o", o, "--report", rep) == 0 and worker(d, "-o", od, "--philips-scaling", "display") == 0,
                     f"Philips {kind}: converts (both scalings)"):
            continue
        s = json.load(open(rep))["series"]
        disp = np.asarray(nb.load(od).dataobj, dtype=np.float64)
        prec = np.asarray(nb.load(o).dataobj, dtype=np.float64)
        if kind == "other":
            check(s["scaling"] == "rescale" and "philips_scale_slope" not in s,
                  f"Philips tag in a {manufacturer} file: not applied (scaling {s['scaling']})")
            check(np.array_equal(prec, disp), "  and the two scalings give the same values")
            continue
        check(s["scaling"] == "philips-precise" and abs(s["philips_scale_slope"] - 0.04) < 1e-6,
              f"Philips {kind}: report says philips-precise with ScaleSlope 0.04 ({s['scaling']}, {s.get('philips_scale_slope')})")
        check(np.allclose(prec, disp / (2.5 * 0.04), rtol=1e-5, atol=1e-3),
              f"Philips {kind}: precise = display / (RS SS) voxel by voxel")
        same, mm = match(o, dcm2niix(d, "ph-" + kind), label=f"Philips {kind}", rtol=1e-5)
        check(same and mm < 1e-2, f"Philips {kind}: equal to dcm2niix's default (precise) values within 1e-5")
finally:
    shutil.rmtree(TMP, ignore_errors=True)

print(f"{len(failures)} failure(s)")
sys.exit(1 if failures else 0)
