#!/usr/bin/env python3
"""Render eigenvector K of a `lamina steady --modes` folder to a PNG with VTK alone (no ParaView;
`pip install vtk`), offscreen: what ParaView shows with Warp By Vector (mode_K) and the surface
coloured by mode_K's magnitude.

    python3 validation/vtk-read/render_mode.py RUN_DIR K OUT.png [AMPLITUDE]

The last frame of RUN_DIR/sheet.pvd is warped by `AMPLITUDE * mode_K / max |mode_K|` (default
0.25: the node that moves most moves by a quarter of the sheet's rest radius of 1), coloured by
|mode_K| (blue to red), with the undeformed state's edge in dark grey; the title gives the
eigenvalue from the frame's field data (`mode_K_growth_rate`, `mode_K_frequency`) and whether
the verdict counts it (`mode_K_unstable`). In ParaView: open sheet.pvd, last frame, Filters ->
Warp By Vector (Vectors: mode_K, Scale Factor: AMPLITUDE / max |mode_K|), Coloring: mode_K,
Magnitude.
"""
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import vtk

sys.path.insert(0, str(Path(__file__).resolve().parent))
from offscreen import write_png  # noqa: E402
from vtk.util.numpy_support import vtk_to_numpy

run, k, out = Path(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
amp = float(sys.argv[4]) if len(sys.argv) > 4 else 0.25
frames = [d.get("file") for d in ET.parse(run / "sheet.pvd").getroot().iter("DataSet")]
reader = vtk.vtkXMLPolyDataReader()
reader.SetFileName(str(run / frames[-1]))
reader.Update()
pd = reader.GetOutput()
name = f"mode_{k}"
arr = pd.GetPointData().GetArray(name)
if arr is None:
    raise SystemExit(f"{run / frames[-1]}: no point array {name} (run lamina steady with --modes {k + 1} or more)")
fd = pd.GetFieldData()
re = fd.GetArray(f"{name}_growth_rate").GetValue(0)
im = fd.GetArray(f"{name}_frequency").GetValue(0)
counted = fd.GetArray(f"{name}_unstable").GetValue(0) == 1.0
v = vtk_to_numpy(arr)
vmax = float(np.max(np.linalg.norm(v, axis=1)))
pd.GetPointData().SetActiveVectors(name)
warp = vtk.vtkWarpVector()
warp.SetInputData(pd)
warp.SetScaleFactor(amp / vmax)
warp.Update()

mapper = vtk.vtkPolyDataMapper()
mapper.SetInputConnection(warp.GetOutputPort())
mapper.SetScalarModeToUsePointFieldData()
mapper.SelectColorArray(name)
lut = vtk.vtkLookupTable()
lut.SetVectorModeToMagnitude()
lut.SetHueRange(0.667, 0.0)
lut.SetRange(0.0, vmax)
lut.Build()
mapper.SetLookupTable(lut)
mapper.SetScalarRange(0.0, vmax)
mapper.SetColorModeToMapScalars()
mapper.ScalarVisibilityOn()
actor = vtk.vtkActor()
actor.SetMapper(mapper)

edges = vtk.vtkFeatureEdges()
edges.SetInputData(pd)
edges.BoundaryEdgesOn()
edges.FeatureEdgesOff()
edges.ManifoldEdgesOff()
edges.NonManifoldEdgesOff()
rest = vtk.vtkPolyDataMapper()
rest.SetInputConnection(edges.GetOutputPort())
rest.ScalarVisibilityOff()
ghost = vtk.vtkActor()
ghost.SetMapper(rest)
ghost.GetProperty().SetColor(0.2, 0.2, 0.2)
ghost.GetProperty().SetLineWidth(2)

bar = vtk.vtkScalarBarActor()
bar.SetLookupTable(lut)
bar.SetTitle(f"{name} magnitude")
bar.GetTitleTextProperty().SetColor(0, 0, 0)
bar.GetLabelTextProperty().SetColor(0, 0, 0)
bar.SetNumberOfLabels(5)
bar.SetPosition(0.88, 0.1)
bar.SetWidth(0.1)
title = vtk.vtkTextActor()
title.SetInput(f"{name}: eigenvalue {re:.5g}{im:+.4g}i ({'unstable' if counted else 'not counted unstable'}); "
               f"warped by {amp} {name} / max |{name}|")
title.GetTextProperty().SetColor(0, 0, 0)
title.GetTextProperty().SetFontSize(18)
title.SetDisplayPosition(20, 565)

ren = vtk.vtkRenderer()
ren.AddActor(actor)
ren.AddActor(ghost)
ren.AddViewProp(bar)
ren.AddViewProp(title)
ren.SetBackground(1, 1, 1)
cam = ren.GetActiveCamera()
cam.SetPosition(1.0, -3.0, 3.0)
cam.SetFocalPoint(0.0, 0.0, 0.0)
cam.SetViewUp(0.0, 0.0, 1.0)
ren.ResetCamera()
cam.Zoom(1.1)
write_png(ren, out)
print(f"{out}: {run / frames[-1]}, {name} (eigenvalue {re:.6g}{im:+.4g}i), max |{name}| = {vmax:.4g}, amplitude {amp}")
