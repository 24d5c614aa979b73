"""Open a lamina run in ParaView with a sensible view.

    pvpython validation/vtk-read/open_run.py RUN_DIR [FIELD] [--png OUT.png]
    paraview --script=validation/vtk-read/open_run.py      (then RUN_DIR from $LAMINA_RUN)

Loads RUN_DIR/sheet.pvd (a run's time series, a `lamina steady` folder, or a continuation
branch, whose "time" is the point index), shows the sheet as a surface coloured by FIELD
(default `mean_curvature`; others: `velocity`, `force`, `normal` (magnitudes), `tension1`,
`tension2`, `bending_energy_density`; the cell fields `stretch1`, `stretch2`, `area_ratio`),
with a symmetric colour map for signed fields, a colour bar, edges hidden, the camera looking
down z at the flow's x-y plane tilted 30 degrees, and the animation on the last frame. With
--png it saves a screenshot and exits (pvpython, offscreen).
"""
import os
import sys

from paraview.simple import (  # noqa: E402  (pvpython / paraview only)
    ColorBy, GetActiveViewOrCreate, GetAnimationScene, GetColorTransferFunction, GetDisplayProperties,
    PVDReader, Render, ResetCamera, SaveScreenshot, Show,
)

args = [a for a in sys.argv[1:] if not a.startswith("--")]
png = sys.argv[sys.argv.index("--png") + 1] if "--png" in sys.argv else None
if png in args:
    args.remove(png)
run = args[0] if args else os.environ.get("LAMINA_RUN", ".")
field = args[1] if len(args) > 1 else "mean_curvature"
cell_fields = {"stretch1", "stretch2", "area_ratio"}

reader = PVDReader(FileName=os.path.join(run, "sheet.pvd"))
view = GetActiveViewOrCreate("RenderView")
display = Show(reader, view)
display.SetRepresentationType("Surface")
where = "CELLS" if field in cell_fields else "POINTS"
ColorBy(display, (where, field, "Magnitude") if field in ("velocity", "force", "normal") else (where, field))
lut = GetColorTransferFunction(field)
scene = GetAnimationScene()
scene.UpdateAnimationUsingDataTimeSteps()
scene.AnimationTime = reader.TimestepValues[-1] if reader.TimestepValues else 0.0
display.RescaleTransferFunctionToDataRange(False, True)
if field in ("mean_curvature", "tension2"):
    # signed: symmetric about 0, blue-white-red
    lut.ApplyPreset("Cool to Warm", True)
    lo, hi = lut.RGBPoints[0], lut.RGBPoints[-4]
    m = max(abs(lo), abs(hi)) or 1.0
    lut.RescaleTransferFunction(-m, m)
display.SetScalarBarVisibility(view, True)
view.CameraPosition = [0.0, -3.0, 5.0]
view.CameraFocalPoint = [0.0, 0.0, 0.0]
view.CameraViewUp = [0.0, 1.0, 0.0]
view.OrientationAxesVisibility = 1
ResetCamera(view)
Render(view)
if png:
    SaveScreenshot(png, view, ImageResolution=[1200, 800])
