"""Shared helpers for the validation post-processing scripts: read a `lamina run` output folder
(observables.csv, manifest.json), thin the observables for committing, find columns by name."""
import csv
import json
import os
import shutil
import sys

try:
    import numpy as np
    import matplotlib  # noqa: F401
except ImportError:  # for humans running the scripts by hand
    import subprocess
    subprocess.check_call([sys.executable, "-m", "pip", "install", "numpy", "scipy", "matplotlib"])
    import numpy as np


def read_observables(run_dir):
    """Columns of observables.csv as a dict of float arrays (non-numeric cells -> nan)."""
    path = os.path.join(run_dir, "observables.csv")
    with open(path) as f:
        rows = [r for r in csv.reader(f) if r and not r[0].startswith("#")]
    head = [h.strip() for h in rows[0]]
    cols = {h: [] for h in head}
    for r in rows[1:]:
        for h, v in zip(head, r):
            try:
                cols[h].append(float(v))
            except ValueError:
                cols[h].append(float("nan"))
    return {h: np.array(v) for h, v in cols.items()}


def col(obs, *names):
    """The first column whose name matches one of `names` (exactly, then as a prefix)."""
    for n in names:
        if n in obs:
            return obs[n]
    for n in names:
        for k in obs:
            if k.startswith(n):
                return obs[k]
    raise KeyError(f"none of {names} in observables columns {list(obs)}")


def read_branch(run_dir):
    """The columns of a `lamina continue` folder's branch.csv as float arrays (NaN where a cell
    is not a number, e.g. an empty `unstable`)."""
    with open(os.path.join(run_dir, "branch.csv")) as f:
        rows = list(csv.DictReader(f))
    out = {}
    for k in rows[0]:
        vals = []
        for r in rows:
            try:
                vals.append(float(r[k]))
            except ValueError:
                vals.append(np.nan)
        out[k] = np.array(vals)
    return out


def read_manifest(run_dir):
    p = os.path.join(run_dir, "manifest.json")
    if not os.path.exists(p):
        return {}
    with open(p) as f:
        return json.load(f)


def thin_copy(run_dir, dest_csv, max_rows=400):
    """Copy observables.csv keeping at most ~max_rows rows (evenly spaced, last row kept)."""
    with open(os.path.join(run_dir, "observables.csv")) as f:
        lines = f.readlines()
    comments = [l for l in lines if l.startswith("#")]
    data = [l for l in lines if not l.startswith("#")]
    head, body = data[0], data[1:]
    step = max(1, len(body) // max_rows)
    keep = body[::step]
    if body and keep[-1] is not body[-1]:
        keep.append(body[-1])
    os.makedirs(os.path.dirname(dest_csv), exist_ok=True)
    with open(dest_csv, "w") as f:
        f.writelines(comments + [head] + keep)


def copy_manifest(run_dir, dest):
    src = os.path.join(run_dir, "manifest.json")
    if os.path.exists(src):
        os.makedirs(os.path.dirname(dest), exist_ok=True)
        shutil.copyfile(src, dest)


def wall_time(man):
    for k in ("wall_time_s", "wall_s", "wall_time", "elapsed_s"):
        if k in man:
            return man[k]
    for v in man.values():
        if isinstance(v, dict):
            w = wall_time(v)
            if w is not None:
                return w
    return None


def write_rows_csv(path, keys, rows):
    """Write `rows` (dicts) to a CSV with columns `keys`, in that order."""
    import csv
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: r[k] for k in keys})
