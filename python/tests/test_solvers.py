"""lamina.steady and lamina.run: bitwise the command line's results."""

import csv
import json
import subprocess

import numpy as np
import pytest

import lamina


def cli(lamina_bin, *args):
    r = subprocess.run([lamina_bin, *args], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return r


def test_steady_equals_cli(lamina_bin, tmp_path):
    sets = ["sheet.resolution=4", "ca=0.25"]
    out = tmp_path / "cli"
    cli(lamina_bin, "steady", *sum([["--set", s] for s in sets], []), "--eigs", "2", "--out", str(out), "-q")
    scene = lamina.Scene().set("sheet.resolution", 4).set("ca", 0.25)
    st = lamina.steady(scene, eigs=2)
    ck = json.loads((out / "checkpoint.json").read_text())
    man = json.loads((out / "manifest.json").read_text())
    assert st.outcome == man["outcome"] == "steady"
    assert np.array_equal(st.x, np.array(ck["x"]))  # bitwise: the checkpoint keeps every bit
    assert st.residual == man["residual"] and st.newton_steps == man["newton_steps"]
    assert st.mobility_applications == man["mobility_applications"]
    values = man["eigenvalues"]["values"]
    assert np.array_equal(st.eigenvalues.real, [v["re"] for v in values])
    assert np.array_equal(st.eigenvalues.imag, [v["im"] for v in values])
    assert st.stability["stable"] == man["stability"]["stable"]
    assert st.stability["unstable"] == man["unstable"]
    rows = list(csv.DictReader((out / "newton.csv").open()))
    assert len(rows) == len(st.history["residual"])
    assert [int(r["gmres_iters"]) for r in rows] == list(st.history["gmres_iters"])
    assert st.l == pytest.approx(man["last"]["l"], rel=0, abs=0)
    assert st.mesh.nodes.shape == st.x.shape


def test_steady_threads_and_default_scene_options():
    scene = lamina.Scene().set("sheet.resolution", 3)
    a = lamina.steady(scene, eigs=0, threads=1)
    b = lamina.steady(scene, eigs=0, threads=2)
    assert a.converged and np.array_equal(a.x, b.x)
    assert a.eigenvalues is None and a.stability is None
    assert a.residual <= a.tol == 1e-10


@pytest.mark.parametrize(
    "kw,message",
    [(dict(tol=0.0), "tol"), (dict(tol=1.5), "tol"), (dict(dt0=-1.0), "dt0"), (dict(max_iter=0), "max_iter"),
     (dict(eigs=-1), "eigs"), (dict(threads=0), "threads")],
)
def test_steady_bad_options(kw, message):
    with pytest.raises(ValueError, match=message):
        lamina.steady(lamina.Scene().set("sheet.resolution", 3), **kw)


def test_steady_bad_scene_type():
    with pytest.raises(TypeError, match="lamina.Scene"):
        lamina.steady({"ca": 0.2})


def test_run_equals_cli(lamina_bin, tmp_path):
    sets = ["sheet.resolution=4", "stop.t_max=0.5", "output.every=0.1"]
    out = tmp_path / "cli"
    cli(lamina_bin, "run", *sum([["--set", s] for s in sets], []), "--out", str(out), "-q")
    scene = lamina.Scene()
    for s in sets:
        k, v = s.split("=")
        scene[k] = float(v) if "." in v else int(v)
    r = lamina.run(scene)
    ck = json.loads((out / "checkpoint.json").read_text())
    man = json.loads((out / "manifest.json").read_text())
    assert r.out is None and r.outcome == man["outcome"] == "t_max"
    assert r.t == man["t"] and r.steps == man["steps"] == ck["steps"]
    assert np.array_equal(r.x, np.array(ck.get("x_out") or ck["x"]))
    rows = list(csv.DictReader((out / "observables.csv").open()))
    assert len(rows) == len(r.observables["t"]) >= 5
    assert np.array_equal(r.observables["l"], [float(x["l"]) for x in rows])
    # with out: the same run folder as the command's
    r2 = lamina.run(scene, out=tmp_path / "py")
    assert r2.out == str(tmp_path / "py") and np.array_equal(r2.x, r.x)
    assert (tmp_path / "py" / "observables.csv").read_text() == (out / "observables.csv").read_text()
    with pytest.raises(RuntimeError):
        lamina.run(scene, out=tmp_path / "py")  # a finished run folder without force or resume
    with pytest.raises(ValueError, match="resume=True needs out"):
        lamina.run(scene, resume=True)


def test_follow_through_a_fold_equals_cli(lamina_bin, tmp_path):
    """The disc at resolution 4 has a fold in Ca between 0.3 and 0.45 (tests/continuation_lib.rs);
    the branch, the fold and its parameter are bitwise `lamina continue`'s."""
    out = tmp_path / "cli"
    args = ["--param", "ca", "--from", "0.3", "--to", "0.45", "--ds", "0.05", "--ds-max", "0.3",
            "--max-points", "14", "--eigs", "0"]
    cli(lamina_bin, "continue", "--set", "sheet.resolution=4", *args, "--out", str(out), "-q")
    scene = lamina.Scene().set("sheet.resolution", 4)
    b = lamina.follow(scene, "ca", start=0.3, stop=0.45, ds=0.05, ds_max=0.3, max_points=14, eigs=0, states=True)
    man = json.loads((out / "manifest.json").read_text())
    assert len(b.folds) == len(man["folds"]) == 1
    assert b.folds[0]["param"] == man["folds"][0]["param"] and 0.3 < b.folds[0]["param"] < 0.45
    assert b.folds[0]["l"] == man["folds"][0]["l"]
    assert b.fold.sum() == 1 and b.param[b.fold][0] == b.folds[0]["param"]
    # through the fold: the parameter rises to it, then falls back
    i = int(np.flatnonzero(b.fold)[0])
    assert b.param[:i].max() < b.param[i] and b.param[i + 1:].max() < b.param[i]
    assert np.all(np.diff(b.l) > 0)  # l grows along the S-curve's turn
    rows = list(csv.DictReader((out / "branch.csv").open()))
    assert len(rows) == len(b.param) == man["points"]
    np.testing.assert_allclose(b.param, [float(r["param"]) for r in rows], rtol=1e-9)
    np.testing.assert_allclose(b.l, [float(r["l"]) for r in rows], rtol=1e-9)
    assert list(b.unstable) == [-1] * len(b.param)  # no eigenvalues asked for
    assert b.states.shape == (len(b.param), 41, 3)
    assert b.messages == [m for m in man["message"].split("; ") if m]


@pytest.mark.parametrize(
    "kw,message",
    [(dict(param="cq"), "cq"), (dict(start=0.3, stop=0.3), "different"), (dict(ds=0.0), "ds"),
     (dict(ds=0.5, ds_max=0.3), "ds_max"), (dict(stop=-1.0), "stop"), (dict(branches=0), "branches"),
     (dict(branches=3, eigs=0), "eigs"), (dict(eigs=-1), "eigs"), (dict(ds_max=50.0), "ds_max")],
)
def test_follow_bad_options(kw, message):
    args = dict(param="ca", start=0.3, stop=0.45)
    args.update(kw)
    with pytest.raises(ValueError, match=message):
        lamina.follow(lamina.Scene().set("sheet.resolution", 3), **args)


@pytest.mark.parametrize("backend", ["direct", "fmm"])
def test_evaluate_equals_cli(lamina_bin, tmp_path, backend):
    """lamina.evaluate is `lamina eval`, bit for bit (targets too)."""
    r = np.random.default_rng(5)
    x, f, t = r.uniform(-1, 1, (3000, 3)), r.standard_normal((3000, 3)), r.uniform(-1, 1, (500, 3))
    for name, a in [("x", x), ("f", f), ("t", t)]:
        np.save(tmp_path / f"{name}.npy", a)
    common = ["--kernel", "regularized", "--kappa", "12.5", "--points", str(tmp_path / "x.npy"),
              "--forces", str(tmp_path / "f.npy"), "--backend", backend, "--tol", "1e-6"]
    cli(lamina_bin, "--fmm-cache", "off", "eval", *common, "--out", str(tmp_path / "u.npy"))
    cli(lamina_bin, "--fmm-cache", "off", "eval", *common, "--targets", str(tmp_path / "t.npy"),
        "--out", str(tmp_path / "ut.npy"))
    u = lamina.evaluate(x, f, kappa=12.5, backend=backend, tol=1e-6)
    ut = lamina.evaluate(x, f, kappa=12.5, targets=t, backend=backend, tol=1e-6)
    assert np.array_equal(u, np.load(tmp_path / "u.npy"))
    assert np.array_equal(ut, np.load(tmp_path / "ut.npy"))
