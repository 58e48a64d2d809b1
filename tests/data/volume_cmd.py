#!/usr/bin/python3
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
"""The `tetrapacs-worker volume` command line on the real CT (JPEG 2000): each preprocessing option
end to end, checked against numpy computations of the same equations on the plain HU output, the
report's contents, and argument errors (exit status of TP_EINVAL from proto/errors.def)."""
import json
import os
import shutil
import subprocess
import sys
import tempfile

import nibabel as nb
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from tplib import EXIT, SHARED, WORKER, check, failures  # noqa: E402
CT = os.path.join(SHARED, "ct-abdomen", "dicom")
TMP = tempfile.mkdtemp(prefix="tp-volume-cmd.")



def run(*args):
    r = subprocess.run([WORKER, "volume", *args], capture_output=True, text=True)
    return r.returncode, r.stderr


def data(p):
    return np.asarray(nb.load(p).dataobj).astype(np.float64)


def eq2(x, L, W):
    lo, hi = L - W / 2, L + W / 2
    return np.where(x <= lo, 0, np.where(x > hi, 255, 255 * (x - lo) / W))


try:
    hu_p = os.path.join(TMP, "hu.nii.gz")
    rc, err = run(CT, "-o", hu_p)
    check(rc == 0 and nb.load(hu_p).get_data_dtype() == np.int16, f"plain HU output is int16 ({err.strip()})")
    hu = data(hu_p)

    w_p = os.path.join(TMP, "w.nii.gz")
    rc, err = run(CT, "-o", w_p, "--window", "40,400")
    if check(rc == 0, "--window 40,400 runs"):
        w = data(w_p)
        check(np.allclose(w, eq2(hu, 40, 400), atol=1e-4), "--window: eq. 2 exactly (0 at/below L-W/2, 255 above L+W/2, linear between)")
        check(nb.load(w_p).get_data_dtype() == np.float32, "--window: non-integral grey values written as float32")
    rc, err = run(CT, "-o", w_p, "--window", "dicom", "--report", w_p + ".json")
    r = json.load(open(w_p + ".json")) if rc == 0 else {}
    check(rc == 0 and r["preprocessing"]["window_level"] == 40 and r["preprocessing"]["window_width"] == 300
          and np.allclose(data(w_p), eq2(hu, 40, 300), atol=1e-4), "--window dicom: the file's WindowCenter/Width (40, 300)")

    s_p = os.path.join(TMP, "s.nii.gz")
    rc, err = run(CT, "-o", s_p, "--spacing", "2")
    if check(rc == 0, "--spacing 2 runs"):
        s = nb.load(s_p)
        n = int(np.floor(511 * 0.9765625 / 2 + 1e-9)) + 1  # samples covering the extent from voxel 0
        check(s.shape == (n, n, 20) and np.allclose(s.header.get_zooms(), (2, 2, 2)), f"--spacing 2: {n}x{n}x20 at 2 mm ({s.shape})")
        # the CT slices are 2 mm apart: slice positions kept, in-plane samples at even/odd-ish positions
        x = np.asarray(s.dataobj).astype(np.float64)
        # sample i' sits at old index 2.048 i'; compare a column by linear interpolation along i
        j, k = 100, 7
        jo = j * 2 / 0.9765625
        i_old = np.arange(n) * 2 / 0.9765625
        lo = np.floor(i_old).astype(int)
        lo = np.minimum(lo, 510)
        wi = i_old - lo
        jl = int(np.floor(jo))
        wj = jo - jl
        row = lambda jj: hu[lo, jj, k] * (1 - wi) + hu[lo + 1, jj, k] * wi
        want = row(jl) * (1 - wj) + row(jl + 1) * wj
        check(np.allclose(x[:, j, k], want, atol=1e-2), "--spacing: trilinear samples (eq. 15) match numpy")
        check(np.abs(s.affine[:3, 3] - nb.load(hu_p).affine[:3, 3]).max() < 1e-4, "--spacing: voxel 0 keeps its position")
    import glob
    ge = glob.glob(os.path.join(SHARED, "mr-ge-table", "In", "GE", "*", "02_*"))[0]
    rc, err = run(ge, "-o", s_p, "--spacing", "iso")
    # 3.75 mm in-plane, 3 mm slices: iso = 3.75 mm, 10 slices over 27 mm -> floor(27 / 3.75) + 1 = 8
    check(rc == 0 and nb.load(s_p).shape == (64, 64, 8) and np.allclose(nb.load(s_p).header.get_zooms(), 3.75),
          f"--spacing iso: the in-plane spacing along z too ({nb.load(s_p).shape if rc == 0 else err})")

    m_p = os.path.join(TMP, "m.nii.gz")
    rc, err = run(CT, "-o", m_p, "--zmedian", "5")
    if check(rc == 0, "--zmedian 5 runs"):
        m = data(m_p)
        i, j = 256, 300
        col = hu[i, j, :]
        want = [np.median(col[max(0, k - 2):k + 3]) for k in range(20)]
        check(np.allclose(m[i, j, :], want), "--zmedian 5: the median of 5 along z (cut at the ends)")

    a_p = os.path.join(TMP, "a.nii.gz")
    rc, err = run(CT, "-o", a_p, "--mean", "3")
    if check(rc == 0, "--mean 3 runs"):
        a = data(a_p)
        w3 = np.outer([1, 2, 1], [1, 2, 1]) / 16.0
        i, j, k = 200, 210, 4
        want = (hu[i - 1:i + 2, j - 1:j + 2, k] * w3.T).sum()
        check(abs(a[i, j, k] - want) < 1e-2, "--mean 3: eq. 16 binomial weights, normalised")

    e_p = os.path.join(TMP, "e.nii.gz")
    rc, err = run(CT, "-o", e_p, "--window", "40,400", "--spacing", "2", "--zmedian", "5", "--mean", "5", "--equalize",
                  "--report", e_p + ".json")
    if check(rc == 0, f"all options together run ({err.strip()})"):
        e = data(e_p)
        r = json.load(open(e_p + ".json"))
        check(e.min() == 0 and abs(e.max() - 255) < 1e-3, "--equalize: output spans 0..255")
        pp = r["preprocessing"]
        check(pp["zmedian"] == 5 and pp["mean"] == 5 and pp["equalize"] and pp["spacing_mm"] == 2,
              "report: the stages applied")
        check(pp["snr_after_db"] > pp["snr_before_db"], f"report: SNR (eq. 25) before {pp['snr_before_db']:.3f} dB, after filtering {pp['snr_after_db']:.3f} dB")
        g = r["geometry"]
        check(g["dim"][:3] == list(nb.load(e_p).shape) and r["series"]["transfer_syntax"] == "1.2.840.10008.1.2.4.90"
              and r["series"]["rescale_intercept"] == -1024, "report: geometry and series fields")

    for bad in (["--window", "40"], ["--window", "40,0"], ["--mean", "4"], ["--zmedian", "4"], ["--spacing", "-1"], ["--bogus"]):
        rc, err = run(CT, "-o", os.path.join(TMP, "x.nii"), *bad)
        check(rc == EXIT["INVAL"], f"bad option {' '.join(bad)}: exit {rc} (TP_EINVAL {EXIT['INVAL']})")
    rc, err = run(CT)
    check(rc == EXIT["INVAL"] and "-o" in err, "missing -o refused")
    rc, err = run(CT, "-o", "/nonexistent-dir/x.nii")
    check(rc == EXIT["IO"], f"unwritable output: TP_EIO ({err.strip()[:80]})")
finally:
    shutil.rmtree(TMP, ignore_errors=True)
print(f"{len(failures)} failure(s)")
sys.exit(1 if failures else 0)
