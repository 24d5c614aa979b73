"""Shared fixtures of the lamina Python tests."""

import os
import pathlib
import shutil

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session", autouse=True)
def fmm_cache(tmp_path_factory):
    """Each test session its own FMM operator cache (never the user's ~/.cache)."""
    import lamina

    d = tmp_path_factory.mktemp("fmm-cache")
    lamina.set_fmm_cache(str(d))
    yield d


@pytest.fixture(scope="session")
def lamina_bin():
    """The `lamina` command line of this checkout, for the bitwise comparisons: $LAMINA_BIN
    (required to exist when set, as in .ci/run), else target/release/lamina; the comparisons
    are skipped when neither exists (a package installed without the repository's build)."""
    env = os.environ.get("LAMINA_BIN")
    if env:
        assert pathlib.Path(env).is_file(), f"LAMINA_BIN={env} does not exist"
        return env
    p = REPO / "target" / "release" / "lamina"
    if p.is_file():
        return str(p)
    found = shutil.which("lamina")
    if found:
        return found
    pytest.skip("no lamina binary (set LAMINA_BIN or build with cargo build --release)")
