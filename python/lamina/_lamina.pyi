"""Type stubs of the Rust extension lamina._lamina (python/src/lib.rs).

The public API is lamina/__init__.py (typed inline; the package ships py.typed); these are the
raw entry points it wraps, with positional arguments in the order it passes them.
"""

import os
from typing import Any, Dict, List, Optional, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str

ArrayLike = npt.ArrayLike
PathLike = Union[str, "os.PathLike[str]"]

def evaluate(
    points: ArrayLike,
    forces: ArrayLike,
    kernel: str,
    kappa: Optional[float],
    alpha: Optional[float],
    targets: Optional[ArrayLike],
    backend: str,
    tol: float,
    threads: Optional[int],
) -> Tuple[npt.NDArray[np.float64], str, float]:
    """Velocities (M, 3), the backend used ("direct" or "fmm") and the seconds spent in the
    library (mobility set-up and application; the binding's overhead is the rest)."""

def set_fmm_cache(path: Optional[PathLike]) -> None:
    """Set the FMM's on-disk operator cache folder (None: no cache). The default at import:
    $LAMINA_FMM_CACHE (``off``: none), else $XDG_CACHE_HOME/lamina/fmm, else
    ~/.cache/lamina/fmm, as the command line."""

def fmm_cache() -> Optional[str]:
    """The FMM's operator cache folder (None: none)."""

def mesh(shape: str, resolution: Optional[int]) -> Dict[str, Any]:
    """{"nodes": (N, 3) float64, "triangles": (T, 3) int64, "l_min": float}."""

def steady(
    scene: _Scene,
    eigs: int,
    tol: Optional[float],
    max_iter: int,
    dt0: Optional[float],
    threads: Optional[int],
) -> Dict[str, Any]:
    """The fields of lamina.SteadyState (eigenvalues as {"re", "im", ...} arrays)."""

def run(
    scene: _Scene,
    out: Optional[str],
    resume: bool,
    force: bool,
    progress: bool,
    threads: Optional[int],
) -> Dict[str, Any]:
    """The fields of lamina.RunResult."""

def follow(
    scene: _Scene,
    param: str,
    start: Optional[float],
    stop: float,
    ds: float,
    ds_max: float,
    max_points: int,
    eigs: int,
    branches: Optional[int],
    states: bool,
    threads: Optional[int],
) -> Dict[str, Any]:
    """The fields of lamina.BranchSet (eigenvalues as eig_re, eig_im (P, eigs) arrays)."""

def _panic_for_test(long: bool) -> None:
    """Panics inside a computation (tests the panic guard: raises RuntimeError)."""

class _Operator:
    def __init__(
        self,
        points: ArrayLike,
        kernel: str,
        kappa: Optional[float],
        alpha: Optional[float],
        targets: Optional[ArrayLike],
        backend: str,
        tol: float,
        threads: Optional[int],
    ) -> None: ...
    def apply(self, forces: ArrayLike) -> npt.NDArray[np.float64]:
        """(N, 3) -> (M, 3); (k, N, 3) -> (k, M, 3)."""
    def stats(self) -> Optional[Dict[str, Any]]: ...
    @property
    def last_seconds(self) -> float: ...
    @property
    def n_sources(self) -> int: ...
    @property
    def n_targets(self) -> int: ...
    @property
    def describe(self) -> str: ...

class _Scene:
    def __init__(self) -> None: ...
    @staticmethod
    def from_toml(path: PathLike) -> _Scene: ...
    @staticmethod
    def from_string(text: str) -> _Scene: ...
    def set(self, key: str, value: Any) -> None: ...
    def get(self, key: str) -> Any: ...
    def keys(self) -> List[str]: ...
    def to_toml(self) -> str: ...
    @property
    def sets(self) -> List[str]: ...
    def copy(self) -> _Scene: ...
    def mesh(self) -> Dict[str, Any]: ...
