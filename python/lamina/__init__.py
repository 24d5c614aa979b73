"""lamina: soft elastic sheets in Stokes flow, from Python.

The FMM and the Stokeslet kernels (:func:`evaluate`, :class:`Operator`), scenes
(:class:`Scene`), meshes (:func:`mesh`) and the solvers (:func:`steady`, :func:`run`,
:func:`follow`), with
numpy arrays in and out. Every call goes through the same library code as the ``lamina``
command line, so that results are bitwise the command's for the same inputs.

Units are the command line's: lengths in units of the sheet's radius (disc) or half edge,
velocities in units of the imposed flow's strain rate times that length; forces are the
nodal forces of the Stokeslet sum ``u(t) = sum_j G(t - x_j) F_j`` with ``G`` the kernel
over ``8 pi mu`` (see the Rust docs of ``lamina_kernels``).

Behaviour shared by every call:

* Arrays: C-contiguous float64 arrays are read in place (no copy); any other array-like of
  real numbers is converted once; anything else (wrong shape, non-finite values, complex or
  string data) is a ``ValueError`` naming the argument and the row.
* The GIL is released during the computation, so other Python threads run alongside.
* Ctrl-C raises ``KeyboardInterrupt``: a solver stops at its next step (a run folder stays
  resumable); an FMM evaluation finishes its pass first.
* ``threads``: the number of threads of this call (``None``: all cores, or
  ``RAYON_NUM_THREADS``). Results do not depend on it.
* Errors are Python exceptions carrying the command line's messages; a Rust panic becomes a
  ``RuntimeError``, never a crash.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Union

import numpy as np

from . import _lamina
from ._lamina import fmm_cache, set_fmm_cache

__version__ = _lamina.__version__

__all__ = [
    "evaluate",
    "Operator",
    "Scene",
    "Mesh",
    "mesh",
    "steady",
    "SteadyState",
    "run",
    "RunResult",
    "follow",
    "BranchSet",
    "set_fmm_cache",
    "fmm_cache",
]

PathLike = Union[str, "os.PathLike[str]"]


def evaluate(
    points: Any,
    forces: Any,
    *,
    kernel: str = "regularized",
    kappa: Optional[float] = None,
    alpha: Optional[float] = None,
    targets: Any = None,
    backend: str = "auto",
    tol: float = 1e-6,
    threads: Optional[int] = None,
) -> np.ndarray:
    """Velocities ``u(t_i) = sum_j G(t_i - x_j) F_j`` (``lamina eval``).

    Parameters
    ----------
    points : (N, 3) array of float
        Source positions.
    forces : (N, 3) array of float
        Forces at the sources.
    kernel : {"regularized", "oseen", "brinkman"}
        The Green's function: the regularized Stokeslet (needs ``kappa``), the singular
        Oseen tensor (no self term), or the Brinkmanlet (needs ``alpha``; ``kappa`` for its
        regularized self term).
    kappa : float, optional
        Regularization parameter (1/length), > 0.
    alpha : float, optional
        Brinkman screening parameter (1/length), > 0.
    targets : (M, 3) array of float, optional
        Evaluation points (default: the sources themselves, self terms included: the
        regularized kernels' ``G(0) = kappa / (2 pi^1.5) I``, none for Oseen). A target that
        coincides with a source gets the self term.
    backend : {"auto", "direct", "fmm"}
        The exact O(N M) sum, the FMM at relative tolerance ``tol``, or ``auto``: the FMM
        only where its first call (operators included, or loaded from the disk cache) is
        expected to beat the direct sum, as ``lamina eval --backend auto``.
    tol : float
        Relative tolerance of the FMM (1e-10 to 0.1).
    threads : int, optional
        Threads of this call (default: all cores).

    Returns
    -------
    (M, 3) float64 array
        The velocities (M = N without ``targets``).
    """
    u, _, _ = _lamina.evaluate(points, forces, kernel, kappa, alpha, targets, backend, tol, threads)
    return u


class Operator:
    """The mobility bound to fixed points: ``op.apply(F) = M F`` for many force vectors.

    The tree and the FMM's operators are built once, at the first application, and kept: every
    application is the same linear map, bit for bit, and equals :func:`evaluate` with the same
    arguments where both use the same backend.

    Parameters
    ----------
    points : (N, 3) array of float
        Source positions (copied once).
    kernel, kappa, alpha, targets, tol, threads
        As in :func:`evaluate`.
    backend : {"auto", "direct", "fmm"}
        ``auto`` here is the simulation's rule (the FMM above the measured crossover size,
        about 4100 points at 1e-6), since an operator is applied many times.
    """

    def __init__(
        self,
        points: Any,
        *,
        kernel: str = "regularized",
        kappa: Optional[float] = None,
        alpha: Optional[float] = None,
        targets: Any = None,
        backend: str = "auto",
        tol: float = 1e-6,
        threads: Optional[int] = None,
    ) -> None:
        self._op = _lamina._Operator(points, kernel, kappa, alpha, targets, backend, tol, threads)

    def apply(self, forces: Any) -> np.ndarray:
        """``M F`` for forces of shape ``(N, 3)``, or ``(k, N, 3)`` for k right-hand sides at
        once (the FMM shares its tree across them); returns ``(M, 3)`` or ``(k, M, 3)``."""
        return self._op.apply(forces)

    __call__ = apply

    @property
    def stats(self) -> Optional[Dict[str, Any]]:
        """The last FMM application's statistics: ``order``, ``leaf_size``, ``levels``,
        ``boxes``, timings in seconds (``t_setup`` with ``t_operators``, ``t_up``, ``t_down``,
        ``t_leaf``, ``t_total``), ``tree_reused``; ``None`` for the direct sum or before the
        first application."""
        return self._op.stats()

    @property
    def n_sources(self) -> int:
        """N, the number of points (rows of a force vector)."""
        return self._op.n_sources

    @property
    def n_targets(self) -> int:
        """M, the number of evaluation points (rows of a result)."""
        return self._op.n_targets

    @property
    def shape(self) -> tuple:
        """``(3 M, 3 N)``, the operator's matrix shape."""
        return (3 * self.n_targets, 3 * self.n_sources)

    def __repr__(self) -> str:
        return f"lamina.Operator({self.n_targets} x {self.n_sources}, {self._op.describe})"


class Scene:
    """A scene: the built-in default (``Scene()``), a TOML file (:meth:`from_toml`) or text
    (:meth:`from_string`), with keys set as the command line's ``--set KEY=VALUE``.

    ``scene["ca"] = 0.3`` and ``scene.set("sheet.resolution", 10)`` validate at once (a bad
    value is a ``ValueError`` with the command line's message, an unknown key a ``KeyError``
    naming the valid keys); ``scene["ca"]`` reads a value (every input key, defaults
    included); :meth:`to_toml` writes the scene as ``lamina run --print-scene`` would before
    resolving. Keys are documented in the repository's ``src/scene.rs``.
    """

    def __init__(self, _inner: Any = None) -> None:
        self._s = _inner if _inner is not None else _lamina._Scene()

    @classmethod
    def from_toml(cls, path: PathLike) -> "Scene":
        """Read a scene file (paths inside are relative to its folder)."""
        return cls(_lamina._Scene.from_toml(os.fspath(path)))

    @classmethod
    def from_string(cls, text: str) -> "Scene":
        """A scene from TOML text."""
        return cls(_lamina._Scene.from_string(text))

    def set(self, key: str, value: Any) -> "Scene":
        """Set a dotted key (validated); returns the scene, so calls chain."""
        self._s.set(key, value)
        return self

    def __setitem__(self, key: str, value: Any) -> None:
        self._s.set(key, value)

    def __getitem__(self, key: str) -> Any:
        return self._s.get(key)

    def get(self, key: str, default: Any = None) -> Any:
        """The value at ``key``, or ``default`` where the scene has none."""
        try:
            return self._s.get(key)
        except KeyError:
            return default

    def keys(self) -> List[str]:
        """The scene's dotted keys."""
        return self._s.keys()

    def __contains__(self, key: str) -> bool:
        return key in self._s.keys()

    def to_toml(self, path: Optional[PathLike] = None) -> str:
        """The scene as TOML text (every input value, defaults marked); also written to
        ``path`` when given."""
        text = self._s.to_toml()
        if path is not None:
            with open(path, "w", encoding="utf-8") as f:
                f.write(text)
        return text

    @property
    def sets(self) -> List[str]:
        """The ``KEY=VALUE`` overrides applied so far (the command line's ``--set``s)."""
        return self._s.sets

    def copy(self) -> "Scene":
        return Scene(self._s.copy())

    def mesh(self) -> "Mesh":
        """The scene's rest mesh."""
        return Mesh(**self._s.mesh())

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Scene) and self._s == other._s

    def __repr__(self) -> str:
        sets = ", ".join(self.sets)
        return f"lamina.Scene({sets})"


@dataclass(frozen=True)
class Mesh:
    """A triangulated sheet at rest.

    Attributes
    ----------
    nodes : (N, 3) float64 array
        Node positions.
    triangles : (T, 3) int64 array
        Node indices of each triangle, consistently oriented.
    l_min : float
        The shortest edge.
    """

    nodes: np.ndarray
    triangles: np.ndarray
    l_min: float


def mesh(shape: str = "disc", resolution: Optional[int] = None) -> Mesh:
    """The generated rest mesh (``lamina mesh``): ``shape`` in {"disc", "square",
    "rectangle"}; ``resolution`` rings (disc) or cells on the (short) edge, default the
    paper's (20, 32, 16)."""
    return Mesh(**_lamina.mesh(shape, resolution))


@dataclass(frozen=True)
class SteadyState:
    """A steady state (:func:`steady`).

    Attributes
    ----------
    outcome : str
        ``"steady"`` (converged) or ``"no_steady"``.
    message : str
        Why the solver stopped.
    x : (N, 3) float64 array
        The state's node positions (bitwise those of ``lamina steady``'s checkpoint).
    residual : float
        Final relative residual ``|G| / |v_inf|``.
    tol : float
        The residual aimed at.
    history : dict of str to 1-d arrays
        One entry per Newton step (``newton.csv``'s columns: iter, residual, gmres_iters,
        gmres_rel, dt, step, lambda, l, rejected, wall_s, factorized, applications).
    observables : dict of str to 1-d arrays
        ``observables.csv``'s columns, two rows: the start and the state.
    eigenvalues : (k,) complex array or None
        The rightmost eigenvalues of the Jacobian (shape subspace) with ``eigs > 0``.
    eigen : dict or None
        Per eigenvalue: residual, neutral, converged, out_of_plane, material_rotation.
    stability : dict or None
        The verdict: stable, unstable (count), unstable_in_plane, rotation_mode, describe.
    mesh : Mesh
        The rest mesh.
    """

    outcome: str
    message: str
    x: np.ndarray
    residual: float
    tol: float
    lambda_: float
    newton_steps: int
    gmres_iterations: int
    mobility_applications: int
    history: Dict[str, np.ndarray]
    observables: Dict[str, np.ndarray]
    eigenvalues: Optional[np.ndarray]
    eigen: Optional[Dict[str, Any]]
    stability: Optional[Dict[str, Any]]
    mesh: Mesh
    describe: str
    scene_toml: str

    @property
    def converged(self) -> bool:
        return self.outcome == "steady"

    @property
    def l(self) -> float:  # noqa: E743
        """The sheet's extent along the extension axis."""
        return float(self.observables["l"][-1])


def _scene(scene: Optional[Scene]) -> Any:
    if scene is None:
        return _lamina._Scene()
    if not isinstance(scene, Scene):
        raise TypeError(f"scene must be a lamina.Scene, not {type(scene).__name__}")
    return scene._s


def steady(
    scene: Optional[Scene] = None,
    *,
    eigs: int = 4,
    tol: Optional[float] = None,
    max_iter: int = 200,
    dt0: Optional[float] = None,
    threads: Optional[int] = None,
) -> SteadyState:
    """A steady state by Newton-Krylov (``lamina steady``), without writing files.

    Parameters
    ----------
    scene : Scene, optional
        Default: the built-in scene.
    eigs : int
        Rightmost eigenvalues to compute at the steady state (0: none, no stability verdict).
    tol : float, optional
        Relative residual to reach (default 1e-10; with the FMM at ``hydro.tol`` tau, at
        least 0.1 tau), in (0, 1).
    max_iter : int
        Newton (pseudo-transient) steps allowed.
    dt0 : float, optional
        First pseudo-time step (default 0.3 from the flat rest state, 0.1 otherwise).
    threads : int, optional
        Threads of this call (default: all cores).
    """
    if isinstance(eigs, bool) or not isinstance(eigs, int) or eigs < 0:
        raise ValueError(f"eigs must be an integer >= 0, got {eigs!r}")
    d = _lamina.steady(_scene(scene), eigs, tol, max_iter, dt0, threads)
    e = d.pop("eigenvalues")
    d["mesh"] = Mesh(**d["mesh"])
    if e is not None:
        d["eigenvalues"] = np.asarray(e.pop("re")) + 1j * np.asarray(e.pop("im"))
        d["eigen"] = e
    else:
        d["eigenvalues"] = None
        d["eigen"] = None
    return SteadyState(**d)


@dataclass(frozen=True)
class RunResult:
    """A run's end (:func:`run`).

    Attributes
    ----------
    outcome : str
        ``"steady"``, ``"unbounded"``, ``"t_max"`` or ``"failed"``.
    message : str
    t : float
        The time reached.
    steps, rejected_steps : int
    wall_time_s : float
    out : str or None
        The run folder (``None``: a temporary one, removed).
    observables : dict of str to 1-d arrays
        ``observables.csv``'s columns (t, step, h, l, lx, ly, lz, dmax, area, ...).
    x : (N, 3) float64 array
        The final state (at the last output time).
    mesh : Mesh
        The rest mesh.
    """

    outcome: str
    message: str
    t: float
    steps: int
    rejected_steps: int
    wall_time_s: float
    out: Optional[str]
    observables: Dict[str, np.ndarray]
    x: np.ndarray
    mesh: Mesh


def run(
    scene: Optional[Scene] = None,
    out: Optional[PathLike] = None,
    *,
    resume: bool = False,
    force: bool = False,
    progress: bool = False,
    threads: Optional[int] = None,
) -> RunResult:
    """Run a simulation (``lamina run``).

    With ``out``, the run folder the command writes (manifest, observables.csv, checkpoint,
    frames), resumable with ``resume=True`` (also after Ctrl-C); ``force`` overwrites the
    lamina files of a non-empty folder. Without ``out`` the run goes to a temporary folder
    that is removed. ``progress`` prints a line per checkpoint to stderr.
    """
    d = _lamina.run(
        _scene(scene), None if out is None else os.fspath(out), resume, force, progress, threads
    )
    d["mesh"] = Mesh(**d["mesh"])
    if d["out"] is not None:
        d["out"] = os.fspath(d["out"])
    return RunResult(**d)


@dataclass(frozen=True)
class BranchSet:
    """Branches of steady states (:func:`follow`), one entry per accepted point, in the order
    accepted (a located fold or branch point comes with the step that passed it: to draw a
    branch as a line, take its points, ``branch == k``, by arclength or by ``l``).

    Attributes
    ----------
    param_name : str
        The parameter followed (``ca``, ``c``, ``kb`` or ``hydro.alpha``).
    param, l : (P,) float64 arrays
        The parameter and the extent along the extension axis at each point.
    unstable : (P,) int64 array
        The unstable count of the stability verdict (-1 where not computed: ``eigs=0``).
    fold, branch_point : (P,) bool arrays
        The point is a located fold / branch point.
    branch : (P,) int64 array
        The branch it lies on (0: the first; 1, 2, ...: switched onto at branch points).
    residual, ds : (P,) float64 arrays; newton, gmres : (P,) int64 arrays
        The corrector's work per point.
    eigenvalues : (P, eigs) complex array
        The rightmost eigenvalues per point (NaN where fewer were computed).
    folds, branch_points : list of dict
        The special points: param, l, kind, bracket, branch, eigenvalue, switched_to.
    messages : list of str
        Why each branch ended.
    states : (P, N, 3) float64 array or None
        The node positions at each point, with ``states=True``.
    """

    param_name: str
    param: np.ndarray
    l: np.ndarray  # noqa: E741
    unstable: np.ndarray
    fold: np.ndarray
    branch_point: np.ndarray
    branch: np.ndarray
    residual: np.ndarray
    ds: np.ndarray
    newton: np.ndarray
    gmres: np.ndarray
    eigenvalues: np.ndarray
    folds: List[Dict[str, Any]]
    branch_points: List[Dict[str, Any]]
    messages: List[str]
    branches: int
    mobility_applications: int
    states: Optional[np.ndarray]


def follow(
    scene: Optional[Scene] = None,
    param: str = "ca",
    *,
    start: Optional[float] = None,
    stop: float,
    ds: float = 0.02,
    ds_max: float = 0.3,
    max_points: int = 200,
    eigs: int = 3,
    branches: Optional[int] = None,
    states: bool = False,
    threads: Optional[int] = None,
) -> BranchSet:
    """Follow a branch of steady states in a parameter (``lamina continue``), without files.

    Pseudo-arclength continuation from the steady state at ``param = start`` (default: the
    scene's value) towards ``stop``, through folds (located to 1e-7 in the parameter), with the
    stability (``eigs`` rightmost eigenvalues) per point; with ``eigs > 0`` branch points are
    located and up to ``branches`` branches followed (default 2, or 1 with ``eigs=0``).

    Parameters
    ----------
    scene : Scene, optional
        Default: the built-in scene.
    param : {"ca", "c", "kb", "hydro.alpha"}
    start, stop : float
        The parameter range (``ca > 0``, ``c >= 0``, ``kb >= 0``, ``hydro.alpha > 0``).
    ds, ds_max : float
        First and largest arclength step (``1e-6 <= ds <= ds_max``).
    max_points : int
        Points per branch, at most.
    states : bool
        Keep every point's node positions (``BranchSet.states``).
    threads : int, optional
        Threads of this call (default: all cores).
    """
    for name, v in [("eigs", eigs), ("max_points", max_points)]:
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise ValueError(f"{name} must be an integer >= 0, got {v!r}")
    d = _lamina.follow(_scene(scene), param, start, stop, ds, ds_max, max_points, eigs, branches, states, threads)
    d["eigenvalues"] = np.asarray(d.pop("eig_re")) + 1j * np.asarray(d.pop("eig_im"))
    d["fold"] = np.asarray(d["fold"], dtype=bool)
    d["branch_point"] = np.asarray(d["branch_point"], dtype=bool)
    return BranchSet(**d)
