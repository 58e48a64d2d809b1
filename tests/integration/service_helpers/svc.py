#!/usr/bin/env python3
"""Helpers of the service tests (tests/integration/service_*.sh), on a real tetrapacsd:

  svc.py job BASE ID                          print the job's JSON
  svc.py wait-job BASE ID STATES SECONDS      poll GET /api/v1/jobs/ID until its state is one of
                                              STATES (comma-separated); print it; exit 1 on time-out
  svc.py wait-profile BASE SERIES PROFILE STATES SECONDS
                                              the same on GET /api/v1/series/SERIES/results
  svc.py field JSONFILE KEY[.KEY...]          print one field of a JSON file
  svc.py mask-equal A.nii.gz B.nii.gz         the two masks are equal voxel for voxel, same affine
  svc.py vtu-check FILE.vtu                   VTK's reader and meshio load it, with tetrahedra
"""
import json
import sys
import time
import urllib.error
import urllib.request


def get(url):
    try:
        with urllib.request.urlopen(url, timeout=30) as r:
            return r.status, json.loads(r.read() or b"null")
    except urllib.error.HTTPError as e:
        body = e.read()
        try:
            return e.code, json.loads(body)
        except ValueError:
            return e.code, body.decode(errors="replace")


def wait(fetch, states, seconds):
    end = time.time() + seconds
    last = None
    while time.time() < end:
        last = fetch()
        if last is not None and last.get("state") in states:
            print(json.dumps(last))
            return 0
        time.sleep(0.5)
    print("timed out; last seen: %s" % json.dumps(last), file=sys.stderr)
    return 1


def profile_of(base, series, profile):
    code, body = get("%s/api/v1/series/%s/results" % (base, series))
    if code != 200:
        return None
    for p in body.get("profiles", []):
        if p.get("profile") == profile:
            return p
    return None


def main(a):
    if a[0] == "job":
        code, body = get("%s/api/v1/jobs/%s" % (a[1], a[2]))
        print(json.dumps(body))
        return 0 if code == 200 else 1
    if a[0] == "wait-job":
        states = a[3].split(",")
        return wait(lambda: get("%s/api/v1/jobs/%s" % (a[1], a[2]))[1], states, float(a[4]))
    if a[0] == "wait-profile":
        return wait(lambda: profile_of(a[1], a[2], a[3]), a[4].split(","), float(a[5]))
    if a[0] == "field":
        v = json.load(open(a[1]))
        for k in a[2].split("."):
            v = v[int(k)] if isinstance(v, list) else v[k]
        print(v if not isinstance(v, (dict, list)) else json.dumps(v))
        return 0
    if a[0] == "mask-equal":
        import nibabel as nib
        import numpy as np
        x, y = nib.load(a[1]), nib.load(a[2])
        dx, dy = np.asarray(x.dataobj), np.asarray(y.dataobj)
        ok = dx.shape == dy.shape and np.array_equal(dx, dy) and np.allclose(x.affine, y.affine, atol=1e-6)
        print("shape", dx.shape, dy.shape, "voxels", int((dx > 0).sum()), int((dy > 0).sum()),
              "equal" if ok else "DIFFERENT")
        return 0 if ok and (dx > 0).sum() > 0 else 1
    if a[0] == "vtu-check":
        import meshio
        import vtk
        r = vtk.vtkXMLUnstructuredGridReader()
        r.SetFileName(a[1])
        r.Update()
        g = r.GetOutput()
        m = meshio.read(a[1])
        ntet = sum(len(c.data) for c in m.cells if c.type == "tetra")
        print("vtk points", g.GetNumberOfPoints(), "cells", g.GetNumberOfCells(), "meshio tetra", ntet)
        return 0 if g.GetNumberOfCells() > 0 and ntet == g.GetNumberOfCells() else 1
    print(__doc__, file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
