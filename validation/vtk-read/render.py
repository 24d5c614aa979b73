#!/usr/bin/env python3
"""Render the last frame of a lamina run to a PNG with VTK alone (no ParaView; `pip install vtk`),
offscreen: the same view as open_run.py.

    python3 validation/vtk-read/render.py RUN_DIR [FIELD] [OUT.png]

FIELD: a point field (default mean_curvature; velocity, force, normal as magnitudes; tension1,
tension2, bending_energy_density) or a cell field (stretch1, stretch2, area_ratio). Signed fields
get a blue-white-red map symmetric about 0, the others blue to red.
"""
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import vtk

sys.path.insert(0, str(Path(__file__).resolve().parent))
from offscreen import write_png  # noqa: E402

run = Path(sys.argv[1] if len(sys.argv) > 1 else ".")
field = sys.argv[2] if len(sys.argv) > 2 else "mean_curvature"
out = sys.argv[3] if len(sys.argv) > 3 else str(run / f"{field}.png")
frames = [d.get("file") for d in ET.parse(run / "sheet.pvd").getroot().iter("DataSet")]
reader = vtk.vtkXMLPolyDataReader()
reader.SetFileName(str(run / frames[-1]))
reader.Update()
pd = reader.GetOutput()
cell = field in ("stretch1", "stretch2", "area_ratio")
data = pd.GetCellData() if cell else pd.GetPointData()
arr = data.GetArray(field)
if arr is None:
    raise SystemExit(f"{run / frames[-1]}: no field {field}")
mapper = vtk.vtkPolyDataMapper()
mapper.SetInputData(pd)
if cell:
    mapper.SetScalarModeToUseCellFieldData()
else:
    mapper.SetScalarModeToUsePointFieldData()
mapper.SelectColorArray(field)
lut = vtk.vtkLookupTable()
if arr.GetNumberOfComponents() == 3:
    lut.SetVectorModeToMagnitude()
    lo, hi = arr.GetRange(-1)
else:
    lo, hi = arr.GetRange()
if field in ("mean_curvature", "tension2") and arr.GetNumberOfComponents() == 1:
    m = max(abs(lo), abs(hi)) or 1.0
    lo, hi = -m, m
    ctf = vtk.vtkColorTransferFunction()
    ctf.AddRGBPoint(lo, 0.23, 0.30, 0.75)
    ctf.AddRGBPoint(0.0, 0.87, 0.87, 0.87)
    ctf.AddRGBPoint(hi, 0.71, 0.02, 0.15)
    lut.SetNumberOfTableValues(256)
    for i in range(256):
        c = ctf.GetColor(lo + (hi - lo) * i / 255)
        lut.SetTableValue(i, c[0], c[1], c[2], 1.0)
else:
    lut.SetHueRange(0.667, 0.0)
lut.SetRange(lo, hi)
lut.Build()
mapper.SetLookupTable(lut)
mapper.SetScalarRange(lo, hi)
mapper.SetColorModeToMapScalars()
mapper.ScalarVisibilityOn()
actor = vtk.vtkActor()
actor.SetMapper(mapper)
bar = vtk.vtkScalarBarActor()
bar.SetLookupTable(lut)
bar.SetTitle(field)
bar.GetTitleTextProperty().SetColor(0, 0, 0)
bar.GetLabelTextProperty().SetColor(0, 0, 0)
bar.SetNumberOfLabels(5)
ren = vtk.vtkRenderer()
ren.AddActor(actor)
ren.AddViewProp(bar)
ren.SetBackground(1, 1, 1)
cam = ren.GetActiveCamera()
cam.SetPosition(0.0, -3.0, 5.0)
cam.SetFocalPoint(0.0, 0.0, 0.0)
cam.SetViewUp(0.0, 1.0, 0.0)
ren.ResetCamera()
write_png(ren, out)
print(f"{out}: {run / frames[-1]}, {field} in [{lo:.4g}, {hi:.4g}]")
