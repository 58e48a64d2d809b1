#!/usr/bin/python3
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
"""worker/io/nii.c against nibabel on every NIfTI of the shared data (issue 3).

Each file is read by nii_read_volume and written back as float32 by nii_write_volume
(tests/tools/worker_niicopy); nibabel then reads both: the data must be equal value for value
(nibabel's scaled float data of the original), the shape equal, and the affine equal within
1e-4 mm (sform) with the written qform agreeing with the written sform. A big-endian copy made
here with nibabel checks the byte-swapping path."""
import glob
import os
import shutil
import subprocess
import sys
import tempfile

import nibabel as nb
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from tplib import BUILD, SHARED, check, failures  # noqa: E402
TOOL = os.path.join(BUILD, "tools", "worker_niicopy")
TMP = tempfile.mkdtemp(prefix="tp-volume-nii.")



try:
    files = sorted(glob.glob(os.path.join(SHARED, "**", "*.nii*"), recursive=True))
    check(len(files) >= 15, f"{len(files)} shared NIfTI files found")
    src = nb.load(os.path.join(SHARED, "dicom-ts", "Ref", "1.nii"))
    be = nb.Nifti1Image(np.asarray(src.dataobj).astype(">i2"), src.affine, header=nb.Nifti1Header(endianness=">"))
    bep = os.path.join(TMP, "bigendian.nii")
    nb.save(be, bep)
    check(nb.load(bep).header.endianness == ">", "big-endian copy written by nibabel")
    files.append(bep)
    for n, f in enumerate(files):
        name = os.path.relpath(f, SHARED)
        out = os.path.join(TMP, f"{n}.nii.gz")
        r = subprocess.run([TOOL, f, out], capture_output=True, text=True)
        if not check(r.returncode == 0, f"{name}: read and written ({r.stderr.strip()})"):
            continue
        a, b = nb.load(f), nb.load(out)
        A = np.asarray(a.get_fdata(dtype=np.float64), dtype=np.float32)
        B = np.asarray(b.dataobj)
        check(A.shape == B.shape and np.array_equal(A, B), f"{name}: data equal to nibabel's ({A.shape})")
        check(np.abs(a.affine - b.affine).max() < 1e-4, f"{name}: affine equal to nibabel's ({np.abs(a.affine - b.affine).max():.2g})")
        check(np.abs(b.get_qform() - b.get_sform()).max() < 1e-3, f"{name}: written qform agrees with sform")
finally:
    shutil.rmtree(TMP, ignore_errors=True)
print(f"{len(failures)} failure(s)")
sys.exit(1 if failures else 0)
