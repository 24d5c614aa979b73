#!/usr/bin/env python3
"""Amplitude of the material-rotation mode in time-stepped states.

The disc's rest state is invariant under rotations about z, so in the continuum model a steady
state x(X) has a one-parameter family x(R_theta X) (the same shape, the material labels
rotated): an exactly neutral in-plane mode with generator g(X) = (dx/dX) (z x X). The paper's
mesh (rings of 4k nodes) keeps only the 90-degree rotations, so the discrete mode is
near-neutral. This script projects d(t) = x(t) - x_steady (translations removed) on g:
a(t) = <d, g> / <g, g> (an angle, radians), and prints the share of |d| that g does not explain.

usage: rotation_mode.py REST_VTP STEADY_CHECKPOINT STATE... (checkpoint.json files or frames/frame_NNNNN.vtp
of a run folder, whose times come from its sheet.pvd; writes CSV to stdout)
"""
import json
import math
import os
import re
import sys


def vtp_points_tris(path):
    text = open(path).read()
    pts = re.search(r'Name="points"[^>]*>(.*?)</DataArray>', text, re.S).group(1).split()
    con = re.search(r'Name="connectivity"[^>]*>(.*?)</DataArray>', text, re.S).group(1).split()
    P = [[float(pts[3 * i + k]) for k in range(3)] for i in range(len(pts) // 3)]
    T = [[int(con[3 * i + k]) for k in range(3)] for i in range(len(con) // 3)]
    return P, T


def generator(X, x, tris):
    """Area-weighted nodal average of F (z x X), F the in-plane deformation gradient per triangle."""
    n = len(X)
    acc = [[0.0, 0.0] for _ in range(n)]
    wsum = [0.0] * n
    for a, b, c in tris:
        e1 = (X[b][0] - X[a][0], X[b][1] - X[a][1])
        e2 = (X[c][0] - X[a][0], X[c][1] - X[a][1])
        f1 = (x[b][0] - x[a][0], x[b][1] - x[a][1])
        f2 = (x[c][0] - x[a][0], x[c][1] - x[a][1])
        det = e1[0] * e2[1] - e2[0] * e1[1]
        area = 0.5 * abs(det)
        # F = [f1 f2] [e1 e2]^-1
        inv = ((e2[1] / det, -e2[0] / det), (-e1[1] / det, e1[0] / det))
        F = [[f1[i] * inv[0][j] + f2[i] * inv[1][j] for j in range(2)] for i in range(2)]
        for q in (a, b, c):
            r = (-X[q][1], X[q][0])
            acc[q][0] += area * (F[0][0] * r[0] + F[0][1] * r[1])
            acc[q][1] += area * (F[1][0] * r[0] + F[1][1] * r[1])
            wsum[q] += area
    return [[acc[i][0] / wsum[i], acc[i][1] / wsum[i], 0.0] for i in range(n)]


def demean(d):
    n = len(d)
    m = [sum(p[k] for p in d) / n for k in range(3)]
    return [[p[k] - m[k] for k in range(3)] for p in d]


def main():
    X, tris = vtp_points_tris(sys.argv[1])
    xs = json.load(open(sys.argv[2]))["x"]
    g = demean(generator(X, xs, tris))
    gg = sum(v * v for p in g for v in p)
    print("file,t,a_rad,unexplained_share,d_rms")
    for path in sys.argv[3:]:
        if path.endswith(".vtp"):
            # a frame of a run folder: positions from the file, time from its sheet.pvd
            x, _ = vtp_points_tris(path)
            pvd = open(os.path.join(os.path.dirname(os.path.dirname(path)), "sheet.pvd")).read()
            name = "frames/" + os.path.basename(path)
            t = float(re.search(r'timestep="([^"]+)"[^>]*file="' + re.escape(name) + '"', pvd).group(1))
            ck = {"t": t}
        else:
            ck = json.load(open(path))
            x = ck.get("x_out") or ck["x"]
        d = demean([[x[i][k] - xs[i][k] for k in range(3)] for i in range(len(x))])
        a = sum(d[i][k] * g[i][k] for i in range(len(d)) for k in range(3)) / gg
        dd = sum(v * v for p in d for v in p)
        rr = sum((d[i][k] - a * g[i][k]) ** 2 for i in range(len(d)) for k in range(3))
        print(f"{path},{ck['t']:.4f},{a:.6e},{math.sqrt(rr / dd):.4f},{math.sqrt(dd / len(d)):.4e}")


if __name__ == "__main__":
    main()
