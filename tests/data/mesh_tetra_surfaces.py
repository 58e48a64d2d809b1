#!/usr/bin/python3
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
"""tetrapacs-worker tetra on the shared marching-cubes surfaces (heart and brain, half resolution;
TetGen aborts on the brain): the command succeeds with its defaults, and the VTU it writes is
checked independently of the worker's own code, with VTK's reader, meshio and numpy: cell type 10
only, every tetrahedron positively oriented, conforming (no face in more than two tetrahedra, the
interior faces with opposite orientations), a closed boundary (each boundary edge in exactly two
boundary faces), every input vertex kept and flagged as boundary, the boundary area and the total
volume equal to the input surface's to 1e-9 relative, region 1 everywhere, the min_dihedral
cell array equal to the angles recomputed here, and the quality bars on the angles recomputed
here: every dihedral angle between 15 and 160 degrees."""
import gzip, json, os, subprocess, sys, tempfile

import numpy as np
import vtk
from vtk.util.numpy_support import vtk_to_numpy as v2n
import meshio

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from tplib import SHARED as shared, WORKER as worker  # noqa: E402


def read_off(path):
    words = [w for line in gzip.open(path, "rt") for w in line.split("#")[0].split()]
    assert words[0] == "OFF"
    nv, nf = int(words[1]), int(words[2])
    v = np.array(words[4:4 + 3 * nv], float).reshape(nv, 3)
    f = np.array(words[4 + 3 * nv:4 + 3 * nv + 4 * nf], int).reshape(nf, 4)
    assert (f[:, 0] == 3).all()
    return v, f[:, 1:]


def area(v, t):
    return 0.5 * np.linalg.norm(np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]]), axis=1).sum()


def enclosed(v, t):
    c = 0.5 * (v.min(0) + v.max(0))
    a, b, d = v[t[:, 0]] - c, v[t[:, 1]] - c, v[t[:, 2]] - c
    return np.einsum("ij,ij->i", a, np.cross(b, d)).sum() / 6.0


def dihedrals(p, tets):
    a, b, c, d = (p[tets[:, k]] for k in range(4))
    P = [a, b, c, d]
    faces = [(1, 2, 3), (0, 3, 2), (0, 1, 3), (0, 2, 1)]
    n = []
    for f in faces:
        x = np.cross(P[f[1]] - P[f[0]], P[f[2]] - P[f[0]])
        n.append(x / np.linalg.norm(x, axis=1)[:, None])
    pairs = [(2, 3), (1, 3), (1, 2), (0, 3), (0, 2), (0, 1)]
    ang = [np.degrees(np.arccos(np.clip(-np.einsum("ij,ij->i", n[i], n[j]), -1, 1))) for i, j in pairs]
    return np.min(ang, axis=0), np.max(ang, axis=0)


def check(name):
    src = os.path.join(shared, "surfaces", name + ".off.gz")
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, name + ".vtu")
        r = subprocess.run([worker, "tetra", src, "-o", out], capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr
        res = json.loads(r.stdout.strip().splitlines()[-1])
        assert res["quality_fallback"] is False, r.stderr  # the quality stage ran to the end
        assert sum(res["hist_after"][:1]) < sum(res["hist_before"][:1])  # fewer tets below 10 deg
        # VTK's own reader, errors and warnings captured
        win = vtk.vtkStringOutputWindow()
        vtk.vtkOutputWindow.SetInstance(win)
        rd = vtk.vtkXMLUnstructuredGridReader()
        rd.SetFileName(out)
        rd.Update()
        g = rd.GetOutput()
        assert win.GetOutput().strip() == "", win.GetOutput()
        p = v2n(g.GetPoints().GetData()).astype(float)
        types = v2n(g.GetCellTypesArray())
        assert (types == 10).all()
        tets = v2n(g.GetCells().GetConnectivityArray()).reshape(-1, 4).astype(np.int64)
        assert len(tets) == res["tets"]
        bflag = v2n(g.GetPointData().GetArray("boundary"))
        region = v2n(g.GetCellData().GetArray("region"))
        mind = v2n(g.GetCellData().GetArray("min_dihedral"))
        assert (region == 1).all()
        m = meshio.read(out)
        assert sum(len(c.data) for c in m.cells if c.type == "tetra") == len(tets)
        # orientation
        a, b, c, d = (p[tets[:, k]] for k in range(4))
        vol = np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a) / 6.0
        assert (vol > 0).all(), (vol <= 0).sum()
        # conformity: oriented faces (outward) of every tet
        F = np.concatenate([tets[:, [1, 2, 3]], tets[:, [0, 3, 2]], tets[:, [0, 1, 3]], tets[:, [0, 2, 1]]])
        key = np.sort(F, axis=1)
        uk, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
        inv = inv.ravel()
        assert cnt.max() <= 2
        bf = F[cnt[inv] == 1]
        # interior faces: the two copies run opposite ways (their cyclic order differs)
        def canon(f):
            k = np.argmin(f, axis=1)
            return np.stack([f[np.arange(len(f)), k], f[np.arange(len(f)), (k + 1) % 3], f[np.arange(len(f)), (k + 2) % 3]], 1)
        inner = canon(F[cnt[inv] == 2])
        _, c2 = np.unique(inner, axis=0, return_counts=True)
        assert (c2 == 1).all(), "an interior face appears twice with the same orientation"
        # closed boundary: each directed boundary edge has its reverse
        E = np.concatenate([bf[:, [0, 1]], bf[:, [1, 2]], bf[:, [2, 0]]])
        fwd = set(map(tuple, E))
        assert len(fwd) == len(E) and all((y, x) in fwd for x, y in E)
        v_in, t_in = read_off(src)
        v_surf = abs(enclosed(v_in, t_in))
        v_mesh = vol.sum()
        assert abs(v_mesh - v_surf) <= 1e-9 * v_surf, (v_mesh, v_surf)
        a_in, a_out = area(v_in, t_in), area(p, bf)
        assert abs(a_in - a_out) <= 1e-9 * a_in, (a_in, a_out)
        # every input vertex is a mesh vertex, flagged boundary
        idx = {tuple(x): i for i, x in enumerate(p)}
        ids = np.array([idx.get(tuple(x), -1) for x in v_in])
        assert (ids >= 0).all() and (bflag[ids] == 1).all()
        assert set(np.unique(bf)) == set(np.nonzero(bflag)[0])
        lo, hi = dihedrals(p, tets)
        assert np.allclose(mind, lo, atol=1e-6)
        assert lo.min() >= 15.0 and hi.max() <= 160.0, (lo.min(), hi.max())
        print(f"{name}: {len(tets)} tets, {len(p)} vertices, dihedral {res['min_dihedral']:.2f}-"
              f"{res['max_dihedral']:.2f}, volume {v_mesh:.6f} (surface {v_surf:.6f}), mesh {res['t_mesh']:.2f} s")


for n in ("heart_s2", "brain_s2"):
    check(n)
print("ok")
