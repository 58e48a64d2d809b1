"""Helper of the segmentation tests (tests/data/seg_ct.sh) and bench (tests/bench/seg.sh); it
lives here because every tests/data/*.py is run as a test. Prints the LPS mm point deepest inside a label of a
reference NIfTI (iterated 6-neighbour erosion; the z axis eroded only every round(sz/sx)-th
step so that anisotropic voxels erode by similar millimetres), or with --dice REF LABEL MASK the
Dice of REF == LABEL against MASK > 0, MASK mapped onto REF through both affines, or with
--spread N MIN_MM REF LABEL N seeds at least MIN_MM deep, spread out (one "x,y,z depth" a line)."""
import sys

import nibabel as nib
import numpy as np


def depth_steps(m, sp):
    """Per voxel of m, the erosion round at which it disappears (0 = not in m), with the rounds
    of deepest() below; times min(sp) it is the depth in mm, roughly."""
    every = erosion_rounds(sp)
    d = np.zeros(m.shape, np.int32)
    step = 0
    while m.any():
        step += 1
        d[m] = step
        m = erode(m, step - 1, every)
    return d


def erosion_rounds(sp):
    """Axis a is eroded every every[a]-th round, so that anisotropic voxels erode by similar mm."""
    return [max(1, int(round(s / min(sp)))) for s in sp]


def erode(m, step, every):
    """Round step of the 6-neighbour erosion of m (voxels beyond the grid count as outside)."""
    o = m.copy()
    for a in range(3):
        if step % every[a]:
            continue
        for s in (1, -1):
            sh = np.roll(m, s, a)
            idx = [slice(None)] * 3
            idx[a] = 0 if s == 1 else -1
            sh[tuple(idx)] = False
            o &= sh
    return o


def spread(ref, label, n, min_mm):
    """n seeds at least min_mm deep inside the label, spread out: the deepest point, then each
    next the candidate farthest (mm) from those chosen (farthest point sampling)."""
    img = nib.load(ref)
    m = np.asarray(img.dataobj) == label
    sp = np.array(img.header.get_zooms()[:3], float)
    d = depth_steps(m, sp) * sp.min()
    idx = np.argwhere(d >= min_mm)
    first = int(np.argmax(d[tuple(idx.T)]))
    chosen, far = [first], np.full(len(idx), np.inf)
    for _ in range(n - 1):
        far = np.minimum(far, (((idx - idx[chosen[-1]]) * sp) ** 2).sum(1))
        chosen.append(int(np.argmax(far)))
    out = []
    for c in chosen:
        ras = img.affine @ np.r_[idx[c], 1]
        out.append((-ras[0], -ras[1], ras[2], d[tuple(idx[c])]))  # RAS -> LPS
    return out


def deepest(ref, label):
    img = nib.load(ref)
    m = np.asarray(img.dataobj) == label
    sp = img.header.get_zooms()[:3]
    every = erosion_rounds(sp)
    step, last = 0, m
    while m.any():
        last = m
        m = erode(m, step, every)
        step += 1
    idx = np.argwhere(last)
    c = idx.mean(0)
    k = idx[np.argmin(((idx - c) ** 2).sum(1))]
    ras = img.affine @ np.r_[k, 1]
    return -ras[0], -ras[1], ras[2]  # RAS -> LPS


def dice(ref, label, mask):
    r, m = nib.load(ref), nib.load(mask)
    R = np.asarray(r.dataobj) == label
    M = np.asarray(m.dataobj)
    A = np.linalg.inv(m.affine) @ r.affine
    ijk = np.indices(R.shape).reshape(3, -1)
    q = np.rint(A[:3, :3] @ ijk + A[:3, 3:]).astype(int)
    ok = np.all((q >= 0) & (q < np.array(M.shape)[:, None]), 0)
    B = np.zeros(R.size, bool)
    B[ok] = M[q[0, ok], q[1, ok], q[2, ok]] > 0
    B = B.reshape(R.shape)
    return 2 * (R & B).sum() / (R.sum() + B.sum())


if __name__ == "__main__":
    if sys.argv[1] == "--dice":
        print("%.4f" % dice(sys.argv[2], int(sys.argv[3]), sys.argv[4]))
    elif sys.argv[1] == "--spread":  # --spread N MIN_MM REF LABEL: "x,y,z depth_mm" per line
        for x, y, z, dd in spread(sys.argv[4], int(sys.argv[5]), int(sys.argv[2]), float(sys.argv[3])):
            print("%.2f,%.2f,%.2f %.1f" % (x, y, z, dd))
    else:
        print("%.2f,%.2f,%.2f" % deepest(sys.argv[1], int(sys.argv[2])))
