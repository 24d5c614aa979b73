"""Read the ParaView series (sheet.pvd + ASCII .vtp frames) of a `lamina run` folder."""
import os
import re

import numpy as np


def read_vtp(path):
    """Positions, triangles and the point arrays of one frame."""
    s = open(path).read()
    m = re.search(r"<Points>\s*<DataArray[^>]*>(.*?)</DataArray>", s, re.S)
    x = np.array(m.group(1).split(), float).reshape(-1, 3)
    m = re.search(r'Name="connectivity"[^>]*>(.*?)</DataArray>', s, re.S)
    tri = np.array(m.group(1).split(), int).reshape(-1, 3)
    arrays = {}
    for name in ("velocity", "force"):
        m = re.search(r'Name="%s"[^>]*>(.*?)</DataArray>' % name, s, re.S)
        if m:
            arrays[name] = np.array(m.group(1).split(), float).reshape(-1, 3)
    return x, tri, arrays


def frames(run_dir):
    """[(t, x, tris)] for every frame of run_dir/sheet.pvd, in time order."""
    p = os.path.join(run_dir, "sheet.pvd")
    if not os.path.exists(p):
        return []
    items = re.findall(r'timestep="([^"]+)"[^>]*file="([^"]+)"', open(p).read())
    out = []
    for t, f in sorted(((float(a), b) for a, b in items), key=lambda q: q[0]):
        x, tri, _ = read_vtp(os.path.join(run_dir, f))
        out.append((t, x, tri))
    return out
