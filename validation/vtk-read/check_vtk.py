#!/usr/bin/env python3
"""Read lamina's .vtp frames with VTK's own reader (the `vtk` wheel from PyPI, what ParaView
uses) and check them.

    python3 validation/vtk-read/check_vtk.py RUN_DIR [ASCII_RUN_DIR]

For every frame in RUN_DIR/sheet.pvd: VTK reads it without an error, its point and triangle
counts match the file's header, the arrays lamina writes are all there with their component
counts, and every value is finite (a frame that VTK cannot decode gives an error or garbage);
its field data are one value each, `TimeValue` the pvd's timestep.
With ASCII_RUN_DIR (the same run with output.vtk_format = "ascii"), every array of every frame
must be bitwise equal to the ASCII frame's. Exit status 0 when all checks pass.
"""
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import vtk
from vtk.util.numpy_support import vtk_to_numpy
import numpy as np

POINT = {"velocity": 3, "force": 3, "normal": 3, "mean_curvature": 1, "bending_energy_density": 1,
         "tension1": 1, "tension2": 1}
CELL = {"stretch1": 1, "stretch2": 1, "area_ratio": 1, "tension1": 1, "tension2": 1}


class Errors(vtk.vtkCommand):
    pass


def read(path):
    r = vtk.vtkXMLPolyDataReader()
    r.SetFileName(str(path))
    errs = []
    obs = vtk.vtkCallbackCommand
    out = vtk.vtkFileOutputWindow()
    out.SetFileName("/dev/null")
    vtk.vtkOutputWindow.SetInstance(out)
    r.AddObserver("ErrorEvent", lambda o, e: errs.append(e))
    r.Update()
    if errs or r.GetErrorCode() != 0:
        raise SystemExit(f"{path}: VTK reported an error (code {r.GetErrorCode()})")
    return r.GetOutput()


def arrays(pd):
    out = {}
    for kind, data in (("point", pd.GetPointData()), ("cell", pd.GetCellData())):
        for i in range(data.GetNumberOfArrays()):
            a = data.GetArray(i)
            out[(kind, a.GetName())] = vtk_to_numpy(a)
    out[("points", "points")] = vtk_to_numpy(pd.GetPoints().GetData())
    out[("polys", "connectivity")] = vtk_to_numpy(pd.GetPolys().GetConnectivityArray())
    return out


def frames(run):
    pvd = ET.parse(Path(run) / "sheet.pvd").getroot()
    return [Path(run) / d.get("file") for d in pvd.iter("DataSet")]


def timesteps(run):
    pvd = ET.parse(Path(run) / "sheet.pvd").getroot()
    return [float(d.get("timestep")) for d in pvd.iter("DataSet")]


def main():
    run = sys.argv[1]
    other = sys.argv[2] if len(sys.argv) > 2 else None
    fs = frames(run)
    if not fs:
        raise SystemExit(f"{run}: no frames in sheet.pvd")
    for k, f in enumerate(fs):
        head = f.read_bytes()[:2000].decode("latin-1")
        pd = read(f)
        npts = int(head.split('NumberOfPoints="')[1].split('"')[0])
        ntri = int(head.split('NumberOfPolys="')[1].split('"')[0])
        assert pd.GetNumberOfPoints() == npts, (f, pd.GetNumberOfPoints(), npts)
        assert pd.GetNumberOfCells() == ntri, (f, pd.GetNumberOfCells(), ntri)
        fd = pd.GetFieldData()
        for i in range(fd.GetNumberOfArrays()):
            # VTK reads a field array without NumberOfTuples as empty
            assert fd.GetArray(i).GetNumberOfTuples() == 1, f"{f}: field data {fd.GetArray(i).GetName()} not one value"
        tv = fd.GetArray("TimeValue")
        assert tv is not None and tv.GetValue(0) == timesteps(run)[k], f"{f}: TimeValue is not the pvd's timestep"
        a = arrays(pd)
        for names, kind, n in ((POINT, "point", npts), (CELL, "cell", ntri)):
            for name, nc in names.items():
                v = a.get((kind, name))
                assert v is not None, f"{f}: {kind} array {name} missing"
                assert v.shape[0] == n and (v.ndim == 1 if nc == 1 else v.shape[1] == nc), (f, name, v.shape)
                assert np.all(np.isfinite(v)), f"{f}: {kind} {name} has non-finite values"
        if other:
            g = frames(other)[k]
            b = arrays(read(g))
            assert a.keys() == b.keys(), (f, g)
            for key in a:
                assert a[key].dtype == b[key].dtype and np.array_equal(a[key], b[key]), f"{f} vs {g}: {key} differ"
        print(f"{f}: {npts} points, {ntri} triangles, {len(a)} arrays: ok" + (" (equal to ASCII)" if other else ""))
    print(f"{len(fs)} frames read by VTK {vtk.vtkVersion.GetVTKVersion()}: all checks passed")


if __name__ == "__main__":
    main()
