#!/usr/bin/python3
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
"""Mask and mesh in their frames: one landmark seen through each output, and the surface files
as VTK reads them.

  mesh_frames.py --check S.off S.stl S.vtp   the three files of one surface (used by
                                             tests/unit/worker_surfio): VTK's vtkSTLReader and
                                             vtkXMLPolyDataReader load the STL and the VTP without
                                             an error or warning, with the OFF's triangles (the
                                             STL's corners its float32 values, the VTP's exact),
                                             the frame where each format holds it (the STL header
                                             and the VTP FieldData SPACE, as 3D Slicer reads them;
                                             the OFF's last line)
  mesh_frames.py                             as a test: `volume --spacing 3` and `segment --profile
                                             ct-organ --method region` make the spleen mask of the
                                             shared CT from its DICOM series (seeded at the point
                                             deepest inside TotalSegmentator's spleen), `mesh`
                                             meshes it (no remeshing, no quality stage: the frame
                                             is the point, not the mesh) with --surface-out S.vtp,
                                             then S.stl (the STL checked against the VTP)

The landmark is the organ's centroid: the mask's through nibabel's affine (RAS), the mesh's
(the tetrahedra's volume-weighted centroid, VTK's reader: LPS) and each surface's (the enclosed
volume's centroid): equal after x and y are negated to within a tenth of the smallest voxel
spacing, and more than ten voxels apart without the negation (so the check tells the frames
apart). The ParaView recipe of docs/worker.md is checked too: VTK's NIfTI reader places the
mask's voxels at index x spacing from the origin 0, without the sform, so the mask does not line
up as read; the Transform the docs give (Translate by voxel 0's LPS point) puts its centroid on
the mesh's."""
import json
import os
import subprocess
import sys
import tempfile

import numpy as np
import vtk
from vtk.util import numpy_support as ns

import meshio

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from tplib import EXIT, SHARED, WORKER, check, failures  # noqa: E402

LPS_TO_RAS = np.array([-1.0, -1.0, 1.0])


def vtk_read(reader_class, path):
    """path through a VTK reader; no error or warning may be reported"""
    out = vtk.vtkStringOutputWindow()
    vtk.vtkOutputWindow.SetInstance(out)
    events = []
    r = reader_class()
    for ev in ("ErrorEvent", "WarningEvent"):
        r.AddObserver(ev, lambda obj, e: events.append(e))
    r.SetFileName(path)
    r.Update()
    check(not events and not out.GetOutput().strip() and not r.GetErrorCode(),
          "%s reads %s without an error or warning %s" %
          (reader_class.__name__, os.path.basename(path), (events, out.GetOutput().strip())))
    return r


def polys(pd):
    """points and triangles of a vtkPolyData"""
    if not check(pd.GetPoints() is not None and pd.GetPolys() is not None, "the file holds points and polygons"):
        return np.zeros((0, 3)), np.zeros((0, 3), int)
    pts = ns.vtk_to_numpy(pd.GetPoints().GetData())
    c = pd.GetPolys()
    offs = ns.vtk_to_numpy(c.GetOffsetsArray())
    if not check(np.all(np.diff(offs) == 3), "every polygon is a triangle"):
        return pts, np.zeros((0, 3), int)
    return pts, ns.vtk_to_numpy(c.GetConnectivityArray()).reshape(-1, 3)


def read_off(path):
    """vertices, triangles and the text's last line of an uncompressed OFF"""
    text = open(path).read()
    words = [w for line in text.splitlines() for w in line.split("#")[0].split()]
    assert words[0] == "OFF"
    nv, nf = int(words[1]), int(words[2])
    v = np.array(words[4:4 + 3 * nv], float).reshape(nv, 3)
    f = np.array(words[4 + 3 * nv:4 + 3 * nv + 4 * nf], int).reshape(nf, 4)
    assert (f[:, 0] == 3).all()
    return v, f[:, 1:], text.rstrip("\n").splitlines()[-1]


def field_string(data, name):
    a = data.GetFieldData().GetAbstractArray(name)
    return a.GetValue(0) if isinstance(a, vtk.vtkStringArray) and a.GetNumberOfValues() == 1 else None


def check_off(off):
    """the OFF's triangles, and its frame comment; returns (points, triangles)"""
    v, f, last = read_off(off)
    check(last.startswith("#") and "LPS" in last and "millimetres" in last,
          "the OFF's last line names the frame: %r" % last)
    m = meshio.read(off)
    check(np.array_equal(m.points, v) and np.array_equal(m.cells[0].data, f),
          "meshio reads the OFF (its frame comment included) with the same triangles")
    return v, f


def check_stl(stl, v, f):
    """the STL as vtkSTLReader reads it against the surface (v, f); returns (points, triangles)"""
    rs = vtk_read(vtk.vtkSTLReader, stl)
    sp, st = polys(rs.GetOutput())
    header = rs.GetHeader() or ""
    # Slicer's vtkMRMLModelStorageNode looks for "SPACE=RAS" or "SPACE=LPS" in the STL header
    check("SPACE=LPS" in header and "SPACE=RAS" not in header, "STL header states LPS: %r" % header)
    check(len(st) == len(f), "STL: %d triangles, the reference %d" % (len(st), len(f)))
    if len(st) == len(f):
        check(np.array_equal(sp[st], v[f].astype(np.float32)),
              "STL: every triangle's corners are the reference's, as float32, in its order")
    try:
        n = sum(len(c.data) for c in meshio.read(stl).cells)
    except Exception as e:  # meshio raises its own errors and numpy's on a file that is not STL
        n = "none: %s" % e
    check(n == len(f), "meshio reads the STL's %d triangles (%s)" % (len(f), n))
    return sp, st


def check_vtp(vtp):
    """the VTP as vtkXMLPolyDataReader reads it, its frame; returns (points, triangles)"""
    rv = vtk_read(vtk.vtkXMLPolyDataReader, vtp)
    pd = rv.GetOutput()
    vp, vt = polys(pd)
    check(pd.GetPoints() is not None and pd.GetPoints().GetDataType() == vtk.VTK_DOUBLE, "VTP points are Float64")
    # Slicer's reader takes the FieldData string array SPACE of a .vtp/.vtu
    check(field_string(pd, "SPACE") == "LPS" and field_string(pd, "UNITS") == "mm",
          "VTP FieldData: SPACE=%r UNITS=%r" % (field_string(pd, "SPACE"), field_string(pd, "UNITS")))
    return vp, vt


def check_files(off, stl, vtp):
    """--check: the STL and the VTP against the OFF of the same surface"""
    v, f = check_off(off)
    check_stl(stl, v, f)
    vp, vt = check_vtp(vtp)
    check(np.array_equal(vp, v) and np.array_equal(vt, f),
          "VTP: the OFF's points (exactly) and triangles (%d, %d)" % (len(vp), len(vt)))


def surface_centroid(p, t):
    """centroid of the volume a closed, consistently oriented triangle surface encloses"""
    a, b, c = p[t[:, 0]], p[t[:, 1]], p[t[:, 2]]
    o = p.mean(0)
    vol = np.einsum("ij,ij->i", a - o, np.cross(b - o, c - o)) / 6.0
    return o + ((a + b + c - 3 * o) / 4.0 * vol[:, None]).sum(0) / vol.sum(), vol.sum()


def tet_centroid(path):
    r = vtk_read(vtk.vtkXMLUnstructuredGridReader, path)
    g = r.GetOutput()
    p = ns.vtk_to_numpy(g.GetPoints().GetData())
    t = ns.vtk_to_numpy(g.GetCells().GetConnectivityArray()).reshape(-1, 4)
    a, b, c, d = (p[t[:, k]] for k in range(4))
    vol = np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a) / 6.0
    return ((a + b + c + d) / 4.0 * vol[:, None]).sum(0) / vol.sum(), vol.sum()


def landmark(name, lps, ras_ref, tol, sep):
    d = np.abs(lps * LPS_TO_RAS - ras_ref).max()
    d0 = np.abs(lps - ras_ref).max()
    check(d <= tol, "%s centroid (LPS) %s = the mask's (RAS) %s with x, y negated: %.4f mm (<= %.3f)" %
          (name, np.round(lps, 3), np.round(ras_ref, 3), d, tol))
    check(d0 > sep, "%s: without the negation %.1f mm apart (> %.1f): the check tells the frames apart" %
          (name, d0, sep))


def paraview_recipe(mask, affine, lps_ref, tol, sep):
    """the mask as VTK's NIfTI reader gives it, before and after the Transform of docs/worker.md:
    Translate = the LPS point of voxel (0, 0, 0) (the sform's last column, x and y negated),
    Scale 1, no rotation, for a mask tetrapacs wrote from an axial series"""
    r = vtk_read(vtk.vtkNIFTIImageReader, mask)
    img = r.GetOutput()
    vals = ns.vtk_to_numpy(img.GetPointData().GetScalars()).reshape(-1)
    pts = np.array([img.GetPoint(i) for i in np.flatnonzero(vals > 0)])
    check(np.allclose(img.GetOrigin(), 0) and np.abs(pts.mean(0) - lps_ref).max() > sep,
          "VTK's NIfTI reader alone: origin %s, the mask %.1f mm off the mesh (the sform not applied)" %
          (img.GetOrigin(), np.abs(pts.mean(0) - lps_ref).max()))
    s = r.GetSFormMatrix()
    S = np.array([[s.GetElement(i, j) for j in range(4)] for i in range(4)])
    M = np.diag([-1.0, -1.0, 1.0, 1.0]) @ S  # VTK's image point -> LPS
    translate = affine[:3, 3] * LPS_TO_RAS
    check(np.allclose(M[:3, :3], np.eye(3)) and np.allclose(M[:3, 3], translate, atol=1e-3),
          "VTK image point -> LPS is a translation by voxel 0's LPS point %s" % np.round(translate, 3))
    tr = vtk.vtkTransform()
    tr.Translate(*translate)
    tf = vtk.vtkTransformFilter()
    tf.SetTransform(tr)
    tf.SetInputData(img)
    tf.Update()
    q = ns.vtk_to_numpy(tf.GetOutput().GetPoints().GetData())[vals > 0]
    d = np.abs(q.mean(0) - lps_ref).max()
    check(d <= tol, "ParaView's Transform (Translate %s): the mask's voxel centroid on the mesh's, %.4f mm" %
          (np.round(translate, 3), d))


def main():
    if len(sys.argv) > 1:
        if sys.argv[1] != "--check" or len(sys.argv) != 5:
            sys.exit("usage: mesh_frames.py [--check S.off S.stl S.vtp]")
        check_files(*sys.argv[2:5])
        sys.exit(1 if failures else 0)
    import nibabel as nib
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "bench"))
    from seg_seed import deepest
    dicom = os.path.join(SHARED, "ct-abdomen", "dicom")
    ref = os.path.join(SHARED, "ct-abdomen", "reference", "totalsegmentator.nii.gz")
    seed = "%.2f,%.2f,%.2f" % deepest(ref, 1)
    with tempfile.TemporaryDirectory() as tmp:
        # the CT at 3 mm (a mask of a ninth of the voxels: a mesh of a few seconds) and the spleen
        # grown from the seed (ct-organ's region growing and leak cut, without the level set)
        ct, mask = os.path.join(tmp, "ct2.nii.gz"), os.path.join(tmp, "spleen.nii.gz")
        for what, args in (("volume --spacing 3", ["volume", dicom, "-o", ct, "--spacing", "3"]),
                           ("segment ct-organ spleen (seed %s)" % seed,
                            ["segment", ct, "-o", mask, "--profile", "ct-organ", "--method", "region", "--seed-mm",
                             seed])):
            p = subprocess.run([WORKER] + args + ["-q"], capture_output=True, text=True)
            if not check(p.returncode == 0, "%s: exit %d %s" % (what, p.returncode, p.stderr.strip())):
                sys.exit(1)
        paths = {e: os.path.join(tmp, "spleen." + e) for e in ("vtp", "stl")}
        vtu = os.path.join(tmp, "spleen.vtu")
        for e, s in paths.items():
            p = subprocess.run([WORKER, "mesh", mask, "-o", vtu, "--edge-mm", "0", "--radius-edge", "0",
                                "--min-dihedral", "0", "--surface-out", s, "-q"], capture_output=True, text=True)
            # a mesh without the quality stage is below the quality bar: written, and said degraded
            # (TP_EDEGRADED's status) where the worker has that status
            ok = p.returncode == 0 or ("DEGRADED" in EXIT and p.returncode == EXIT["DEGRADED"])
            if not check(ok and os.path.exists(s) and os.path.exists(vtu), "mesh --surface-out %s exit %d %s" %
                         (os.path.basename(s), p.returncode, p.stderr.strip())):
                sys.exit(1)
        fig = json.loads(p.stdout.strip().splitlines()[-1])
        bad = os.path.join(tmp, "spleen.txt")
        p = subprocess.run([WORKER, "mesh", mask, "-o", os.path.join(tmp, "x.vtu"), "--edge-mm", "0",
                            "--surface-out", bad, "-q"], capture_output=True, text=True)
        check(p.returncode == EXIT["INVAL"] and ".stl, .vtp, .off or .off.gz" in p.stderr and
              not os.path.exists(bad), "--surface-out spleen.txt refused: exit %d, %r" % (p.returncode, p.stderr.strip()))
        vtp_s = check_vtp(paths["vtp"])
        stl_s = check_stl(paths["stl"], *vtp_s)
        check(len(vtp_s[1]) == fig["surface_triangles"], "the VTP holds the %d triangles meshed" %
              fig["surface_triangles"])
        if failures:  # the landmark needs the files read
            sys.exit("%d failed" % len(failures))

        im = nib.load(mask)
        d = np.asarray(im.dataobj)
        ijk = np.argwhere(d == 1)
        ras = (ijk @ im.affine[:3, :3].T + im.affine[:3, 3]).mean(0)
        sp = np.array(im.header.get_zooms()[:3], float)
        tol, sep = 0.1 * sp.min(), 10 * sp.max()
        print("mask: %d voxels, spacing %s mm, centroid (RAS) %s" % (len(ijk), sp, np.round(ras, 3)))

        c_tet, v_tet = tet_centroid(vtu)
        check(abs(v_tet - fig["volume_mm3"]) <= 1e-6 * fig["volume_mm3"],
              "VTK's mesh volume %.3f mm3 = mesh's %.3f" % (v_tet, fig["volume_mm3"]))
        check(abs(v_tet - len(ijk) * sp.prod()) <= 0.02 * len(ijk) * sp.prod(),
              "the mesh's volume %.1f mm3 within 2 %% of the mask's %.1f" % (v_tet, len(ijk) * sp.prod()))
        landmark("mesh (VTU)", c_tet, ras, tol, sep)
        for name, (pts, tri) in (("surface (STL)", stl_s), ("surface (VTP)", vtp_s)):
            c, v = surface_centroid(pts, tri)
            check(v > 0, "%s encloses %.1f mm3, outward" % (name, v))
            landmark(name, c, ras, tol, sep)
        paraview_recipe(mask, im.affine, c_tet, tol, sep)
    print("%d failed" % len(failures))
    sys.exit(1 if failures else 0)


if __name__ == "__main__":
    main()
