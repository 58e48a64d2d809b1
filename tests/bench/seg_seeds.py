"""Helper of tests/bench/seg_seeds.sh (make bench-seg-seeds).
  draw N MIN_MM RNG REF LABEL   N seed points drawn uniformly at random (numpy default_rng(RNG))
                                among the voxels of REF == LABEL whose Euclidean distance (mm,
                                through the voxel spacing) to the nearest voxel outside the label
                                is >= MIN_MM; voxels beyond the grid count as outside, so a seed is
                                MIN_MM from the organ's surface and from the field of view's end.
                                One "x,y,z depth_mm" a line, x,y,z in LPS mm.
  skip2 IN OUT                  the NIfTI IN with every second slice (k = 0, 2, 4, ...), the
                                affine's slice column doubled: the same anatomy at twice the
                                slice spacing.
  dice REF LABEL MASK...        the Dice of REF == LABEL against each MASK > 0 (MASK mapped onto
                                REF through both affines, nearest voxel), one a line; a missing
                                MASK gives 0."""
import os
import sys

import nibabel as nib
import numpy as np
from scipy import ndimage as ndi


def draw(n, min_mm, rng, ref, label):
    img = nib.load(ref)
    m = np.asarray(img.dataobj) == label
    sp = np.array(img.header.get_zooms()[:3], float)
    d = ndi.distance_transform_edt(np.pad(m, 1), sampling=sp)[1:-1, 1:-1, 1:-1]
    idx = np.argwhere(d >= min_mm)
    pick = np.random.default_rng(rng).choice(len(idx), size=min(n, len(idx)), replace=False)
    out = []
    for c in idx[pick]:
        ras = img.affine @ np.r_[c, 1]
        out.append((-ras[0], -ras[1], ras[2], d[tuple(c)]))  # RAS -> LPS
    return out


def skip2(src, dst):
    img = nib.load(src)
    a = img.affine.copy()
    a[:3, 2] *= 2
    out = nib.Nifti1Image(np.asarray(img.dataobj)[:, :, ::2], a, img.header)
    out.set_sform(a, 1)
    out.set_qform(a, 1)
    nib.save(out, dst)


def dice(R, ref_affine, mask):
    if not os.path.exists(mask):
        return 0.0
    m = nib.load(mask)
    M = np.asarray(m.dataobj)
    A = np.linalg.inv(m.affine) @ ref_affine
    ijk = np.indices(R.shape).reshape(3, -1)
    q = np.rint(A[:3, :3] @ ijk + A[:3, 3:]).astype(int)
    ok = np.all((q >= 0) & (q < np.array(M.shape)[:, None]), 0)
    B = np.zeros(R.size, bool)
    B[ok] = M[q[0, ok], q[1, ok], q[2, ok]] > 0
    B = B.reshape(R.shape)
    return 2 * (R & B).sum() / (R.sum() + B.sum())


if __name__ == "__main__":
    cmd = sys.argv[1]
    if cmd == "draw":
        n, mm, rng, ref, lab = sys.argv[2:7]
        for x, y, z, dd in draw(int(n), float(mm), int(rng), ref, int(lab)):
            print("%.2f,%.2f,%.2f %.1f" % (x, y, z, dd))
    elif cmd == "skip2":
        skip2(sys.argv[2], sys.argv[3])
    elif cmd == "dice":
        r = nib.load(sys.argv[2])
        R = np.asarray(r.dataobj) == int(sys.argv[3])
        for mask in sys.argv[4:]:
            print("%.4f" % dice(R, r.affine, mask))
    else:
        sys.exit("usage: seg_seeds.py draw|skip2|dice ...")
