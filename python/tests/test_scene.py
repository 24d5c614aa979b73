"""lamina.Scene: defaults, set by key (validated as --set), TOML round trip, bad keys and values."""

import numpy as np
import pytest

import lamina


def test_default_scene_values():
    s = lamina.Scene()
    assert s["ca"] == 0.2 and s["sheet.shape"] == "disc" and s["flow.kind"] == "planar"
    assert "hydro.kernel" in s.keys() and "ca" in s


def test_set_and_get():
    s = lamina.Scene()
    s["ca"] = 0.35
    s.set("sheet.resolution", 10).set("flow.kind", "biaxial").set("init.stretch", [1.1, 1.0, 1.0])
    assert s["ca"] == 0.35 and s["sheet.resolution"] == 10 and s["flow.kind"] == "biaxial"
    assert s["init.stretch"] == [1.1, 1.0, 1.0]
    assert s.sets == ["ca=0.35", "sheet.resolution=10", 'flow.kind="biaxial"', "init.stretch=[1.1, 1.0, 1.0]"]
    s["kb"] = np.float64(2e-3)  # numpy scalars
    s["sheet.resolution"] = np.int64(8)
    assert s["kb"] == 2e-3 and s["sheet.resolution"] == 8


def test_toml_round_trip(tmp_path):
    s = lamina.Scene().set("ca", 0.123456789012345).set("sheet.resolution", 7).set("name", 'quote " and \\')
    s.set("hydro.tol", 1e-7).set("time.method", "imex").set("stop.t_max", 3.5)
    text = s.to_toml(tmp_path / "s.toml")
    back = lamina.Scene.from_toml(tmp_path / "s.toml")
    assert back == s
    assert back.to_toml() == text
    assert lamina.Scene.from_string(text) == s
    assert back["ca"] == 0.123456789012345 and back["name"] == 'quote " and \\'
    assert lamina.Scene() != s


def test_unknown_key_names_the_valid_keys():
    s = lamina.Scene()
    with pytest.raises(KeyError, match="unknown field `cq`.*expected one of.*`ca`"):
        s["cq"] = 1.0
    with pytest.raises(KeyError, match="unknown field `rez`.*resolution"):
        s.set("sheet.rez", 3)
    with pytest.raises(KeyError, match="not a key of this scene"):
        s["nope.nope"]
    with pytest.raises(KeyError):
        s.set("", 1)
    assert s.get("nope") is None
    assert s.sets == []  # a refused set leaves the scene unchanged


@pytest.mark.parametrize(
    "key,value,message",
    [
        ("ca", -0.1, "ca"),
        ("ca", float("nan"), "ca"),
        ("ca", "fast", "ca"),
        ("sheet.resolution", 0, "resolution"),
        ("sheet.shape", "circle", "circle"),
        ("hydro.tol", 2.0, "tol"),
        ("flow.kind", 3, "kind"),
    ],
)
def test_bad_values_are_value_errors(key, value, message):
    s = lamina.Scene()
    with pytest.raises(ValueError, match=message):
        s[key] = value
    assert s.sets == []


def test_bad_types():
    with pytest.raises(TypeError, match="scene values are"):
        lamina.Scene()["ca"] = object()
    with pytest.raises(FileNotFoundError):
        lamina.Scene.from_toml("/nonexistent/scene.toml")
    with pytest.raises(ValueError):
        lamina.Scene.from_string("ca = [")


def test_scene_file_relative_paths(tmp_path):
    (tmp_path / "s.toml").write_text('ca = 0.25\n[sheet]\nresolution = 5\n')
    s = lamina.Scene.from_toml(str(tmp_path / "s.toml"))
    assert s["ca"] == 0.25 and s["sheet.resolution"] == 5


def test_mesh():
    m = lamina.mesh("disc", 4)
    assert m.nodes.shape == (1 + 2 * 4 * 5, 3) and m.triangles.dtype == np.int64
    assert m.triangles.min() == 0 and m.triangles.max() == len(m.nodes) - 1
    assert m.l_min > 0
    assert lamina.mesh("rectangle", 4).nodes.shape == (9 * 5, 3)
    assert lamina.mesh("square").nodes.shape == (33 * 33, 3)
    sm = lamina.Scene().set("sheet.resolution", 4).mesh()
    assert np.array_equal(sm.nodes, m.nodes) and np.array_equal(sm.triangles, m.triangles)
    with pytest.raises(ValueError, match="unknown shape"):
        lamina.mesh("circle", 3)
    with pytest.raises(ValueError, match="resolution must be at least 1"):
        lamina.mesh("disc", 0)
