#!/usr/bin/env python3
"""Read lamina's eigenvectors and branch series with VTK's own reader (the `vtk` wheel from PyPI,
what ParaView uses) and check them against what lamina wrote beside them.

    python3 validation/vtk-read/check_modes.py steady STEADY_DIR [K]
    python3 validation/vtk-read/check_modes.py branch CONTINUE_DIR

`steady`: a `lamina steady --modes K` folder. The last frame of sheet.pvd, read by
vtkXMLPolyDataReader, must hold for every mode k < K (field data `modes` = K, and K given):
  - point arrays `mode_k` (3 components per point), `mode_k_growth_rate` (1), `mode_k_imag` (3)
    exactly when the eigenvalue is complex, all finite;
  - `mode_k` mean-free (each component's mean below 1e-12) and of unit 2-norm (to 1e-12);
  - the eigenvalue's real and imaginary parts, residual, out-of-plane share and
    material-rotation overlap as field data, bitwise equal to row k of eigenvalues.csv; the point
    growth rate equal to it at every point; `mode_k_unstable` equal to the verdict's rule applied to
    the csv row (re > 0, not neutral, material rotation below 0.5);
  - the out-of-plane share computed here from the arrays (sum of squared z components over all)
    equal to eigenvalues.csv's to 1e-12: the arrays are the eigenvectors lamina classified;
  - a complex pair's two modes conjugate (same real part, opposite imaginary parts).
`branch`: a `lamina continue` folder. sheet.pvd is read as ParaView's PVD reader does (the
Collection's DataSet entries, in the order of their `timestep`), every frame is opened with
vtkXMLPolyDataReader; there must be one frame per row of branch.csv, the timesteps 0, 1, 2, ...
(the point index), and each frame's field data `TimeValue` (= its timestep), the parameter (named
as the manifest's `param`), `l`, `branch` and `unstable` (absent where the row's is empty)
bitwise equal to the row's columns.

Exit status 0 when all checks pass (the last line says "all checks passed").
"""
import csv
import json
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from vtk.util.numpy_support import vtk_to_numpy

sys.path.insert(0, str(Path(__file__).resolve().parent))
from check_vtk import read  # noqa: E402  (VTK's reader with errors made fatal)


def pvd(run):
    """(timestep, path) of the DataSet entries of RUN/sheet.pvd, in the order ParaView plays them."""
    root = ET.parse(Path(run) / "sheet.pvd").getroot()
    ds = [(float(d.get("timestep")), Path(run) / d.get("file")) for d in root.iter("DataSet")]
    if not ds:
        raise SystemExit(f"{run}: no frames in sheet.pvd")
    return sorted(ds, key=lambda d: d[0])


def field(pd, path):
    """The frame's field data as {name: value} (one value each)."""
    out = {}
    fd = pd.GetFieldData()
    for i in range(fd.GetNumberOfArrays()):
        a = fd.GetArray(i)
        v = vtk_to_numpy(a)
        assert v.shape == (1,), f"{path}: field data {a.GetName()} has shape {v.shape}"
        out[a.GetName()] = float(v[0])
    return out


def point_array(pd, name, nc, path):
    a = pd.GetPointData().GetArray(name)
    assert a is not None, f"{path}: point array {name} missing"
    assert a.GetNumberOfComponents() == nc, f"{path}: {name} has {a.GetNumberOfComponents()} components, not {nc}"
    v = vtk_to_numpy(a)
    assert v.shape[0] == pd.GetNumberOfPoints(), (path, name, v.shape)
    assert np.all(np.isfinite(v)), f"{path}: {name} has non-finite values"
    return v


def steady(run, want):
    path = pvd(run)[-1][1]
    pd = read(path)
    f = field(pd, path)
    rows = list(csv.DictReader(open(Path(run) / "eigenvalues.csv")))
    k_modes = int(f.get("modes", -1))
    assert k_modes >= 1, f"{path}: no field data `modes`"
    if want is not None:
        assert k_modes == want, f"{path}: {k_modes} modes, expected {want}"
    assert k_modes <= len(rows), (k_modes, len(rows))
    n = pd.GetNumberOfPoints()
    modes = []
    for k in range(k_modes):
        e = rows[k]
        re, im = float(e["re"]), float(e["im"])
        v = point_array(pd, f"mode_{k}", 3, path)
        rate = point_array(pd, f"mode_{k}_growth_rate", 1, path)
        has_imag = pd.GetPointData().GetArray(f"mode_{k}_imag") is not None
        assert has_imag == (im != 0.0), f"{path}: mode_{k}_imag {'present' if has_imag else 'missing'} for im = {im}"
        vi = point_array(pd, f"mode_{k}_imag", 3, path) if has_imag else np.zeros_like(v)
        assert np.all(np.abs(v.mean(axis=0)) < 1e-12), f"{path}: mode_{k} not mean-free: {v.mean(axis=0)}"
        assert abs(np.linalg.norm(v) - 1.0) < 1e-12, f"{path}: mode_{k} has 2-norm {np.linalg.norm(v)}"
        assert np.all(rate == re), f"{path}: mode_{k}_growth_rate is not eigenvalues.csv's re {re}"
        for key, col in (("growth_rate", "re"), ("frequency", "im"), ("residual", "residual"),
                         ("out_of_plane", "out_of_plane"), ("material_rotation", "material_rotation")):
            got = f.get(f"mode_{k}_{key}")
            assert got is not None, f"{path}: field data mode_{k}_{key} missing"
            assert got == float(e[col]), f"{path}: mode_{k}_{key} = {got!r}, eigenvalues.csv {col} = {e[col]}"
        counted = re > 0 and e["neutral"] == "false" and float(e["material_rotation"]) < 0.5
        assert f[f"mode_{k}_unstable"] == float(counted), f"{path}: mode_{k}_unstable {f[f'mode_{k}_unstable']}"
        oop = (np.sum(v[:, 2] ** 2) + np.sum(vi[:, 2] ** 2)) / (np.sum(v**2) + np.sum(vi**2))
        assert abs(oop - float(e["out_of_plane"])) < 1e-12, f"{path}: mode_{k} out of plane {oop} vs {e['out_of_plane']}"
        modes.append((re, im, v, vi))
    for k in range(k_modes - 1):
        (r1, i1, v1, w1), (r2, i2, v2, w2) = modes[k], modes[k + 1]
        if i1 != 0.0 and r1 == r2 and i1 == -i2:
            assert np.array_equal(v1, v2) and np.array_equal(w1, -w2), f"{path}: modes {k}, {k + 1} not conjugate"
    print(f"{path}: {n} points, {k_modes} modes " + ", ".join(f"{m[0]:.5g}{m[1]:+.3g}i" for m in modes)
          + ": equal to eigenvalues.csv")
    print(f"modes read by VTK: all checks passed")


def branch(run):
    frames = pvd(run)
    man = json.load(open(Path(run) / "manifest.json"))
    param = man["param"]
    rows = list(csv.DictReader(open(Path(run) / "branch.csv")))
    assert len(frames) == len(rows), f"{run}: {len(frames)} frames in sheet.pvd, {len(rows)} rows in branch.csv"
    npts = None
    for i, ((t, path), row) in enumerate(zip(frames, rows)):
        assert t == float(i), f"{path}: timestep {t}, expected the point index {i}"
        pd = read(path)
        n = pd.GetNumberOfPoints()
        assert n > 0 and (npts is None or n == npts), (path, n, npts)
        npts = n
        assert np.all(np.isfinite(vtk_to_numpy(pd.GetPoints().GetData()))), f"{path}: non-finite points"
        f = field(pd, path)
        assert f.get("TimeValue") == t, f"{path}: TimeValue {f.get('TimeValue')} vs timestep {t}"
        assert f.get(param) == float(row["param"]), f"{path}: {param} = {f.get(param)!r}, branch.csv {row['param']}"
        assert f.get("l") == float(row["l"]), f"{path}: l = {f.get('l')!r}, branch.csv {row['l']}"
        assert f.get("branch") == float(row["branch"]), f"{path}: branch {f.get('branch')!r}, branch.csv {row['branch']}"
        want = float(row["unstable"]) if row["unstable"] != "" else None
        assert f.get("unstable") == want, f"{path}: unstable {f.get('unstable')!r}, branch.csv {row['unstable']!r}"
    print(f"{run}: {len(frames)} frames, {param} from {rows[0]['param']} to {rows[-1]['param']}: equal to branch.csv")
    print(f"branch series read by VTK: all checks passed")


def main():
    if len(sys.argv) < 3 or sys.argv[1] not in ("steady", "branch"):
        raise SystemExit(__doc__)
    if sys.argv[1] == "steady":
        steady(sys.argv[2], int(sys.argv[3]) if len(sys.argv) > 3 else None)
    else:
        branch(sys.argv[2])


if __name__ == "__main__":
    main()
