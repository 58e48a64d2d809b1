#!/usr/bin/python3
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
"""Streaming `tetrapacs-worker volume` (no preprocessing option: planes decoded a few at a time and
written straight into the NIfTI stream, never the whole volume) against the whole-volume path
(`--no-stream`, the path every preprocessing option takes): the files must be byte-identical, on
the JPEG 2000 CT and the MR brain (.nii and .nii.gz), the GE fMRI series as 4-D (--all-stacks), a
series whose Rescale makes the values fractional (float32: the int16 speculation must give way on
the first plane) and a mosaic (not streamable: loaded whole, then handed over plane by plane)."""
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
TMP = tempfile.mkdtemp(prefix="tp-volume-stream.")



def run(*args):
    r = subprocess.run([WORKER, "volume", *args], capture_output=True, text=True)
    if r.returncode:
        print(r.stderr, end="")
    return r.returncode


def same(name, src, ext, *extra, dtype=None):
    a, b = os.path.join(TMP, name + ".s" + ext), os.path.join(TMP, name + ".w" + ext)
    ok = run(*src, "-o", a, *extra) == 0 and run(*src, "-o", b, "--no-stream", *extra) == 0
    if not check(ok, f"{name}{ext}: both paths succeed"):
        return
    check(open(a, "rb").read() == open(b, "rb").read(), f"{name}{ext}: streamed file byte-identical to the whole-volume file")
    img = nb.load(a)
    check(img.get_data_dtype() == np.dtype(dtype), f"{name}{ext}: datatype {img.get_data_dtype()} (expected {dtype})")
    return img


try:
    ct = [os.path.join(SHARED, "ct-abdomen", "dicom")]
    mr = [os.path.join(SHARED, "mr-brain", "dicom")]
    for ext in (".nii", ".nii.gz"):
        same("ct", ct, ext, dtype="<i2")
        same("mr", mr, ext, dtype="<i2")
    ge = sorted(glob.glob(os.path.join(SHARED, "mr-ge-table", "In", "GE", "*", "02_*")))[0]
    img = same("ge", [ge], ".nii", "--all-stacks", dtype="<i2")
    check(img is not None and img.shape == (64, 64, 10, 5), "ge: 4-D 64x64x10x5")
    # fractional Rescale: three MR files with RescaleSlope 0.5 (odd stored values -> x.5)
    frac = os.path.join(TMP, "frac")
    os.mkdir(frac)
    for f in sorted(glob.glob(os.path.join(mr[0], "*.dcm")))[60:63]:
        shutil.copy(f, frac)
    subprocess.run(["dcmodify", "-nb", "-i", "(0028,1053)=0.5", "-i", "(0028,1052)=0"] + glob.glob(os.path.join(frac, "*.dcm")),
                   check=True, capture_output=True)
    img = same("frac", [frac], ".nii", dtype="<f4")
    if img is not None:
        d = np.asarray(img.dataobj)
        check(np.any(d != np.round(d)), "frac: fractional values kept")
    mosaic = sorted(glob.glob(os.path.join(SHARED, "dicom-ts", "In", "*.dcm")))
    if check(len(mosaic) > 0, "dicom-ts mosaic present"):
        img = same("mosaic", [mosaic[0]], ".nii", dtype="<i2")
        check(img is not None and img.shape == (64, 64, 35), "mosaic: 64x64x35")
finally:
    shutil.rmtree(TMP, ignore_errors=True)
print(f"{len(failures)} failure(s)")
sys.exit(1 if failures else 0)
