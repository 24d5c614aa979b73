"""Offscreen rendering of a VTK renderer to a PNG file, shared by render.py and render_mode.py."""
import vtk


def write_png(ren, out, size=(1000, 600)):
    """Render `ren` offscreen at `size` pixels and write the image to the PNG file `out`."""
    win = vtk.vtkRenderWindow()
    win.SetOffScreenRendering(1)
    win.AddRenderer(ren)
    win.SetSize(*size)
    win.Render()
    grab = vtk.vtkWindowToImageFilter()
    grab.SetInput(win)
    grab.Update()
    png = vtk.vtkPNGWriter()
    png.SetFileName(str(out))
    png.SetInputConnection(grab.GetOutputPort())
    png.Write()
