#!/usr/bin/python3
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
"""The VTU files tetrapacs writes, loaded by VTK's own reader and by meshio.

  mesh_vtu_readers.py FILE.vtu [NPOINTS NCELLS]   check one file (used by tests/unit/worker_vtu)
  mesh_vtu_readers.py                             as a test: `tetrapacs-worker mesh` with its
                                                  defaults on the spleen of the shared CT, then
                                                  `meshinfo --surface` (every validity check) and
                                                  this check of the file it wrote

Checks, with VTK (vtkXMLUnstructuredGridReader): no error or warning reported through the output
window or the reader's observers, every cell of type 10, the arrays region (Int32), min_dihedral
(Float64) and boundary (UInt8) present with the right lengths, Float64 points, every tetrahedron's
signed volume positive, and the counts; with meshio: one 'tetra' block, the same counts, arrays
and points as VTK read."""
import os
import subprocess
import sys
import tempfile

import numpy as np
import vtk
from vtk.util import numpy_support as ns

import meshio


def fail(msg):
    print("FAIL:", msg)
    sys.exit(1)


def check(path, npts=None, ncells=None):
    out = vtk.vtkStringOutputWindow()
    vtk.vtkOutputWindow.SetInstance(out)
    events = []
    r = vtk.vtkXMLUnstructuredGridReader()
    for ev in ("ErrorEvent", "WarningEvent"):
        r.AddObserver(ev, lambda obj, e: events.append(e))
    r.SetFileName(path)
    r.Update()
    text = out.GetOutput()
    if events or text.strip() or r.GetErrorCode():
        fail("VTK reported: %s %s (error code %d)" % (events, text, r.GetErrorCode()))
    g = r.GetOutput()
    n, c = g.GetNumberOfPoints(), g.GetNumberOfCells()
    if npts is not None and (n, c) != (npts, ncells):
        fail("VTK counts %d points %d cells, expected %d %d" % (n, c, npts, ncells))
    if c == 0:
        fail("no cells")
    types = ns.vtk_to_numpy(g.GetCellTypesArray())
    if not np.all(types == 10):
        fail("cell types other than 10: %s" % np.unique(types))
    if g.GetPoints().GetDataType() != vtk.VTK_DOUBLE:
        fail("points are not Float64")
    arrays = {
        "region": (g.GetCellData(), vtk.VTK_INT, c),
        "min_dihedral": (g.GetCellData(), vtk.VTK_DOUBLE, c),
        "boundary": (g.GetPointData(), vtk.VTK_UNSIGNED_CHAR, n),
    }
    for name, (data, typ, length) in arrays.items():
        a = data.GetArray(name)
        if a is None:
            fail("array %s missing" % name)
        if a.GetDataType() != typ or a.GetNumberOfTuples() != length:
            fail("array %s: type %d, %d tuples" % (name, a.GetDataType(), a.GetNumberOfTuples()))
    pts = ns.vtk_to_numpy(g.GetPoints().GetData())
    conn = ns.vtk_to_numpy(g.GetCells().GetConnectivityArray()).reshape(-1, 4)
    a, b, cc, d = (pts[conn[:, k]] for k in range(4))
    vol = np.einsum("ij,ij->i", np.cross(b - a, cc - a), d - a) / 6.0
    if not np.all(vol > 0):
        fail("%d tetrahedra with non-positive volume in VTK's reading" % np.sum(vol <= 0))
    mind = ns.vtk_to_numpy(g.GetCellData().GetArray("min_dihedral"))
    if not (np.all(mind > 0) and np.all(mind < 90)):
        fail("min_dihedral out of (0, 90)")

    m = meshio.read(path)
    if len(m.cells) != 1 or m.cells[0].type != "tetra":
        fail("meshio cell blocks: %s" % [cb.type for cb in m.cells])
    if m.points.shape != (n, 3) or len(m.cells[0].data) != c:
        fail("meshio counts differ from VTK's")
    if not np.array_equal(m.points, pts) or not np.array_equal(m.cells[0].data, conn):
        fail("meshio points/connectivity differ from VTK's")
    for name in ("region", "min_dihedral"):
        if name not in m.cell_data or not np.array_equal(
            m.cell_data[name][0], ns.vtk_to_numpy(g.GetCellData().GetArray(name))
        ):
            fail("meshio cell data %s missing or different" % name)
    if "boundary" not in m.point_data or not np.array_equal(
        m.point_data["boundary"], ns.vtk_to_numpy(g.GetPointData().GetArray("boundary"))
    ):
        fail("meshio point data boundary missing or different")
    print("ok: %s: %d points, %d tetrahedra, volume %.3f mm3, VTK and meshio agree" %
          (os.path.basename(path), n, c, vol.sum()))
    return vol.sum()


def main():
    if len(sys.argv) > 1:
        npts = int(sys.argv[2]) if len(sys.argv) > 3 else None
        ncells = int(sys.argv[3]) if len(sys.argv) > 3 else None
        check(sys.argv[1], npts, ncells)
        return
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
    from tplib import SHARED as shared, WORKER as worker
    mask = os.path.join(shared, "ct-abdomen", "reference", "totalsegmentator.nii.gz")
    with tempfile.TemporaryDirectory() as tmp:
        vtu = os.path.join(tmp, "spleen.vtu")
        off = os.path.join(tmp, "spleen.off.gz")
        p = subprocess.run([worker, "mesh", mask, "-o", vtu, "--label", "1", "--surface-out", off,
                            "--allow-degraded"], capture_output=True, text=True)
        print(p.stdout, p.stderr)
        if p.returncode != 0:
            fail("tetrapacs-worker mesh exited %d" % p.returncode)
        import json
        fig = json.loads(p.stdout.strip().splitlines()[-1])
        # The quality bar (every dihedral angle in 18..160 degrees): a mesh outside it must say
        # "degraded" with the reason (and exit 106 without --allow-degraded); one inside must not.
        print("quality: dihedral %.2f..%.2f (bar 18..160), degraded %s" %
              (fig["min_dihedral"], fig["max_dihedral"], fig["degraded"]))
        if not (0 < fig["min_dihedral"] <= fig["max_dihedral"] < 180):
            fail("dihedral range %.2f..%.2f is not that of positive tetrahedra" % (fig["min_dihedral"], fig["max_dihedral"]))
        outside = fig["min_dihedral"] < 18 or fig["max_dihedral"] > 160
        if fig["degraded"] != outside or (outside and "quality bar" not in fig.get("degraded_reason", "")):
            fail("degraded %s for dihedral angles %.2f..%.2f" % (fig["degraded"], fig["min_dihedral"], fig["max_dihedral"]))
        q = subprocess.run([worker, "meshinfo", vtu, "--surface", off], capture_output=True, text=True)
        print(q.stdout, q.stderr)
        if q.returncode != 0 or not json.loads(q.stdout)["valid"]:
            fail("meshinfo reports an invalid mesh (exit %d)" % q.returncode)
        if json.loads(q.stdout)["degraded"] != fig["degraded"]:
            fail("meshinfo and mesh disagree on degraded")
        vol = check(vtu, fig["vertices"], fig["tets"])
        if abs(vol - fig["surface_volume_mm3"]) > 1e-9 * fig["surface_volume_mm3"]:
            fail("VTK's volume %.9f differs from the surface's %.9f" % (vol, fig["surface_volume_mm3"]))


if __name__ == "__main__":
    main()
