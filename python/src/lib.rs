//! `lamina._lamina`: the Rust side of the Python package `lamina` (pyo3, abi3).
//!
//! Every entry point mirrors a `lamina` subcommand and goes through the same library calls, so
//! that its results are bitwise the command's: `evaluate` / `Operator` are `lamina eval`
//! (`lamina::model::mobility::Bound`), `steady` is `lamina steady`, `run` is `lamina run`,
//! `mesh` is `lamina mesh`. The Python layer (`python/lamina/__init__.py`) wraps the plain
//! dictionaries returned here into result classes.
//!
//! Conventions of the binding:
//! * Arrays: float64 C-contiguous `(N, 3)` arrays are read in place (no copy); any other
//!   array-like of real numbers is converted once by `numpy.ascontiguousarray`; others are a
//!   `ValueError`. Results are numpy arrays that own the Rust buffer they were computed in (no
//!   copy either).
//! * The GIL is released during every computation ([`compute`]); calls that may last (more than
//!   [`LONG_PAIRS`] kernel pairs, every solver) run on a helper thread while the calling thread
//!   polls `PyErr_CheckSignals` every [`POLL`], so Ctrl-C raises `KeyboardInterrupt` (solvers
//!   stop at their next step through their interrupt flag, keeping a run folder resumable).
//! * A Rust panic never reaches Python: it is caught and raised as `RuntimeError`.
//! * `threads=n` runs the call on a rayon pool of `n` threads (kept for later calls with the
//!   same `n`); `None` uses rayon's global pool (all cores, or `RAYON_NUM_THREADS`). Results do
//!   not depend on the thread count (the library reduces in a fixed order).

use lamina::model::mesh::{Mesh, Shape};
use lamina::model::mobility::{self as mob, build_mobility, Backend, Bound as MobBound, Mobility, MobilityError};
use lamina::scene::{KernelKind, Scene, SceneError};
use lamina_kernels::{KernelSpec, Vec3};
use numpy::{PyArray1, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyKeyError, PyKeyboardInterrupt, PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering::SeqCst};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// Kernel pairs (targets x sources) from which an evaluation runs on a helper thread and
/// watches for Ctrl-C; below it (about a millisecond of direct sum) it runs on the calling
/// thread, so that a small call costs no thread start.
const LONG_PAIRS: usize = 1 << 20;

/// How often a long call checks for Ctrl-C.
const POLL: Duration = Duration::from_millis(50);

/// The signal number stored in a solver's interrupt flag when Ctrl-C reached Python.
const SIGINT: usize = 2;

fn value_err(msg: impl Into<String>) -> PyErr {
    PyValueError::new_err(msg.into())
}

/// The error chain of a library error, as the command line prints it (`{:#}`).
fn chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut src = e.source();
    while let Some(c) = src {
        s.push_str(": ");
        s.push_str(&c.to_string());
        src = c.source();
    }
    s
}

fn mobility_err(e: MobilityError) -> PyErr {
    match e {
        MobilityError::Length(..) | MobilityError::NonFinite { .. } => value_err(chain(&e)),
        _ => PyRuntimeError::new_err(chain(&e)),
    }
}

fn run_err(e: lamina::run::driver::RunError) -> PyErr {
    use lamina::run::driver::RunError;
    match e {
        RunError::Scene(_) | RunError::Mesh(_) | RunError::Init(_) => value_err(chain(&e)),
        _ => PyRuntimeError::new_err(chain(&e)),
    }
}

// ---------------------------------------------------------------------------------------------
// threads, the GIL, Ctrl-C and panics

static POOLS: Mutex<Vec<(usize, Arc<rayon::ThreadPool>)>> = Mutex::new(Vec::new());

/// The rayon pool of `threads` threads (`None`: the global pool).
fn pool(threads: Option<usize>) -> PyResult<Option<Arc<rayon::ThreadPool>>> {
    let Some(n) = threads else { return Ok(None) };
    if n == 0 {
        return Err(value_err("threads must be at least 1 (None: all cores)"));
    }
    let mut pools = POOLS.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, p)) = pools.iter().find(|(k, _)| *k == n) {
        return Ok(Some(p.clone()));
    }
    let p = Arc::new(
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map_err(|e| PyRuntimeError::new_err(format!("could not set up {n} threads: {e}")))?,
    );
    pools.push((n, p.clone()));
    Ok(Some(p))
}

fn panic_message(p: Box<dyn std::any::Any + Send>) -> PyErr {
    let msg = p
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into());
    PyRuntimeError::new_err(format!("internal error in lamina (a bug; please report it): {msg}"))
}

/// Run `f` without the GIL, on `threads`' pool, panics caught. With `long`, on a helper thread
/// while this one checks for Ctrl-C every [`POLL`]: on one, `stop` (if any) is set to
/// [`SIGINT`] so that a solver ends at its next check, and once `f` has returned the
/// `KeyboardInterrupt` is raised (what `f` computed is dropped; a run folder keeps it) -- with
/// `stop`, the caller raises it, having seen the flag.
fn compute<T: Send>(
    py: Python<'_>,
    threads: Option<usize>,
    long: bool,
    stop: Option<&AtomicUsize>,
    f: impl FnOnce() -> T + Send,
) -> PyResult<T> {
    let pool = pool(threads)?;
    let run = move || -> std::thread::Result<T> {
        let g = move || std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
        match &pool {
            Some(p) => p.install(g),
            None => g(),
        }
    };
    if !long {
        return py.detach(run).map_err(panic_message);
    }
    let (res, interrupt) = py.detach(|| {
        std::thread::scope(|s| {
            let (tx, rx) = std::sync::mpsc::channel::<()>();
            let h = s.spawn(move || {
                let r = run();
                let _ = tx.send(());
                r
            });
            let mut interrupt: Option<PyErr> = None;
            while let Err(std::sync::mpsc::RecvTimeoutError::Timeout) = rx.recv_timeout(POLL) {
                if interrupt.is_none() {
                    if let Err(e) = Python::attach(|py| py.check_signals()) {
                        if let Some(s) = stop {
                            s.store(SIGINT, SeqCst);
                        }
                        interrupt = Some(e);
                    }
                }
            }
            let res = h.join().unwrap_or_else(Err);
            (res, interrupt)
        })
    });
    if let Some(e) = interrupt {
        // a solver that was told to stop reports it itself (with how to go on)
        let told = stop.is_some() && e.is_instance_of::<PyKeyboardInterrupt>(py);
        if !told {
            return Err(e);
        }
    }
    res.map_err(panic_message)
}

// ---------------------------------------------------------------------------------------------
// arrays

/// `obj` as a C-contiguous float64 array: the array itself when it is one, else converted once.
fn f64_array<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<PyReadonlyArrayDyn<'py, f64>> {
    if let Ok(a) = obj.cast::<PyArrayDyn<f64>>() {
        if a.is_c_contiguous() {
            return Ok(a.readonly());
        }
    }
    let py = obj.py();
    let np = py.import("numpy")?;
    let arr =
        np.call_method1("asarray", (obj,)).map_err(|e| value_err(format!("{name}: not an array of numbers ({e})")))?;
    let dtype = arr.getattr("dtype")?;
    let kind: String = dtype.getattr("kind")?.extract()?;
    if !matches!(kind.as_str(), "b" | "i" | "u" | "f") {
        return Err(value_err(format!("{name}: dtype {} is not a real number type", dtype.str()?)));
    }
    let kw = PyDict::new(py);
    kw.set_item("dtype", np.getattr("float64")?)?;
    let c = np.call_method("ascontiguousarray", (arr,), Some(&kw))?;
    Ok(c.cast_into::<PyArrayDyn<f64>>()?.readonly())
}

fn shape_text(s: &[usize]) -> String {
    match s {
        [a] => format!("({a},)"),
        _ => format!("({})", s.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(", ")),
    }
}

/// The rows of a `(N, 3)` array (`k_ok`: also `(k, N, 3)`, rows of all k back to back); the
/// shape is returned beside them.
fn rows<'a>(a: &'a PyReadonlyArrayDyn<'_, f64>, name: &str, k_ok: bool) -> PyResult<(&'a [Vec3], Vec<usize>)> {
    let shape = a.shape().to_vec();
    let ok = match shape.len() {
        2 => shape[1] == 3,
        3 => k_ok && shape[2] == 3,
        _ => false,
    };
    if !ok {
        let want = if k_ok { "(N, 3) or (k, N, 3)" } else { "(N, 3)" };
        return Err(value_err(format!("{name} must have shape {want}, got {}", shape_text(&shape))));
    }
    let flat = a.as_slice().map_err(|e| value_err(format!("{name}: {e}")))?;
    let (v, rest) = flat.as_chunks::<3>();
    debug_assert!(rest.is_empty());
    Ok((v, shape))
}

fn check_finite(name: &str, v: &[Vec3]) -> PyResult<()> {
    match v.iter().position(|p| !p.iter().all(|x| x.is_finite())) {
        Some(i) => Err(value_err(format!("{name} row {i} is not finite: {:?}", v[i]))),
        None => Ok(()),
    }
}

/// A float64 array of `shape` that owns `data` (no copy).
fn to_numpy<'py>(py: Python<'py>, data: Vec<f64>, shape: &[usize]) -> PyResult<Bound<'py, PyAny>> {
    Ok(PyArray1::from_vec(py, data).reshape(shape.to_vec())?.into_any())
}

fn vec3s_to_numpy<'py>(py: Python<'py>, v: Vec<Vec3>) -> PyResult<Bound<'py, PyAny>> {
    let n = v.len();
    to_numpy(py, v.into_iter().flatten().collect(), &[n, 3])
}

// ---------------------------------------------------------------------------------------------
// kernels and the FMM

fn parse_kernel(kernel: &str) -> PyResult<KernelKind> {
    match kernel {
        "oseen" => Ok(KernelKind::Oseen),
        "regularized" => Ok(KernelKind::Regularized),
        "brinkman" => Ok(KernelKind::Brinkman),
        k => Err(value_err(format!("unknown kernel {k:?}: expected \"oseen\", \"regularized\" or \"brinkman\""))),
    }
}

fn positive(name: &str, v: Option<f64>, kernel: &str) -> PyResult<f64> {
    match v {
        None => Err(value_err(format!("kernel=\"{kernel}\" needs {name}"))),
        Some(v) if !(v.is_finite() && v > 0.0) => Err(value_err(format!("{name} must be finite and > 0, got {v}"))),
        Some(v) => Ok(v),
    }
}

/// The kernel with its parameters checked, as `lamina eval` (`cli::eval::kernel_spec`).
fn kernel_spec(kernel: KernelKind, kappa: Option<f64>, alpha: Option<f64>) -> PyResult<KernelSpec> {
    Ok(match kernel {
        KernelKind::Oseen => KernelSpec::Oseen,
        KernelKind::Regularized => KernelSpec::Regularized { kappa: positive("kappa", kappa, "regularized")? },
        KernelKind::Brinkman => KernelSpec::Brinkman {
            alpha: positive("alpha", alpha, "brinkman")?,
            self_kappa: positive("kappa", kappa, "brinkman (the regularized self term)")?,
        },
    })
}

fn parse_backend(b: &str) -> PyResult<Backend> {
    match b {
        "direct" => Ok(Backend::Direct),
        "fmm" => Ok(Backend::Fmm),
        "auto" => Ok(Backend::Auto),
        b => Err(value_err(format!("unknown backend {b:?}: expected \"direct\", \"fmm\" or \"auto\""))),
    }
}

fn check_tol(tol: f64, backend: Backend) -> PyResult<()> {
    lamina_fmm::validate_tolerance(tol).map_err(|e| value_err(format!("tol: {}", chain(&e))))?;
    if backend == Backend::Fmm && tol < lamina_fmm::MIN_TOL * (1.0 - 1e-12) {
        return Err(value_err(format!(
            "tol {tol:e} is below the FMM's calibrated floor {:e}: use backend=\"direct\" (the exact sum; \
             backend=\"auto\" picks it at such tolerances), or backend=\"fmm\" with a tol of at least {:e}",
            lamina_fmm::MIN_TOL,
            lamina_fmm::MIN_TOL
        )));
    }
    Ok(())
}

/// The parsed arguments shared by `evaluate` and `Operator`.
struct KernelArgs {
    spec: KernelSpec,
    backend: Backend,
    tol: f64,
}

/// Parse kernel, parameters, backend and tolerance as `lamina eval` does. Brinkman with separate
/// targets and no kappa: the self term matters only for a target on a source, refused then.
fn kernel_args(
    kernel: &str,
    kappa: Option<f64>,
    alpha: Option<f64>,
    backend: &str,
    tol: f64,
    has_targets: bool,
) -> PyResult<(KernelArgs, bool)> {
    let kind = parse_kernel(kernel)?;
    let backend = parse_backend(backend)?;
    let brinkman_needs_kappa = matches!(kind, KernelKind::Brinkman) && kappa.is_none() && has_targets;
    let kappa = if brinkman_needs_kappa { Some(1.0) } else { kappa };
    let spec = kernel_spec(kind, kappa, alpha)?;
    check_tol(tol, backend)?;
    Ok((KernelArgs { spec, backend, tol }, brinkman_needs_kappa))
}

fn check_no_coincidence(points: &[Vec3], targets: &[Vec3]) -> PyResult<()> {
    let bits = |p: &Vec3| p.map(|c| (c + 0.0).to_bits());
    let src: std::collections::HashSet<[u64; 3]> = points.iter().map(bits).collect();
    if let Some(i) = targets.iter().position(|p| src.contains(&bits(p))) {
        return Err(value_err(format!(
            "targets row {i} coincides with a source, where the Brinkmanlet uses the regularized self term: give its kappa"
        )));
    }
    Ok(())
}

fn stats_dict<'py>(py: Python<'py>, s: &lamina_fmm::Stats) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("n_sources", s.n_sources)?;
    d.set_item("n_targets", s.n_targets)?;
    d.set_item("order", s.order)?;
    d.set_item("leaf_size", s.leaf_size)?;
    d.set_item("levels", s.levels)?;
    d.set_item("boxes", s.boxes)?;
    d.set_item("leaves", s.leaves)?;
    d.set_item("m2l_pairs", s.m2l_pairs)?;
    d.set_item("p2p_pairs", s.p2p_pairs)?;
    d.set_item("tree_reused", s.tree_reused)?;
    d.set_item("t_setup", s.t_setup)?;
    d.set_item("t_up", s.t_up)?;
    d.set_item("t_down", s.t_down)?;
    d.set_item("t_leaf", s.t_leaf)?;
    d.set_item("t_total", s.t_total)?;
    d.set_item("t_operators", s.ops.t_c2e + s.ops.t_translations + s.ops.t_m2l)?;
    d.set_item("operators_loaded", s.ops.loaded)?;
    d.set_item("operators_computed", s.ops.computed)?;
    d.set_item("notes", s.ops.notes.clone())?;
    Ok(d)
}

/// `lamina.evaluate`: see the Python docstring (python/lamina/__init__.py).
#[pyfunction]
#[pyo3(signature = (points, forces, kernel, kappa, alpha, targets, backend, tol, threads))]
#[allow(clippy::too_many_arguments)]
fn evaluate<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    forces: &Bound<'py, PyAny>,
    kernel: &str,
    kappa: Option<f64>,
    alpha: Option<f64>,
    targets: Option<&Bound<'py, PyAny>>,
    backend: &str,
    tol: f64,
    threads: Option<usize>,
) -> PyResult<(Bound<'py, PyAny>, String, f64)> {
    let (k, brinkman_needs_kappa) = kernel_args(kernel, kappa, alpha, backend, tol, targets.is_some())?;
    let pa = f64_array(points, "points")?;
    let fa = f64_array(forces, "forces")?;
    let (x, _) = rows(&pa, "points", false)?;
    let (f, _) = rows(&fa, "forces", false)?;
    if x.len() != f.len() {
        return Err(value_err(format!("points has {} rows but forces has {}", x.len(), f.len())));
    }
    check_finite("points", x)?;
    check_finite("forces", f)?;
    let ta = targets.map(|t| f64_array(t, "targets")).transpose()?;
    let t = match &ta {
        Some(a) => {
            let (t, _) = rows(a, "targets", false)?;
            check_finite("targets", t)?;
            if brinkman_needs_kappa {
                check_no_coincidence(x, t)?;
            }
            Some(t)
        }
        None => None,
    };
    let m = t.map_or(x.len(), |t| t.len());
    // the backend as `lamina eval` picks it for one call (operators counted, cached or not)
    let backend = match k.backend {
        Backend::Auto => {
            let warm = mob::fmm_operators_on_disk(k.spec, k.tol);
            if mob::oneshot_prefers_fmm_cached(m, x.len(), k.tol, warm) {
                Backend::Fmm
            } else {
                Backend::Direct
            }
        }
        b => b,
    };
    let long = m.saturating_mul(x.len()) >= LONG_PAIRS;
    let (spec, tol) = (k.spec, k.tol);
    let (out, secs) = compute(py, threads, long, None, move || -> Result<(Vec<f64>, f64), MobilityError> {
        let t0 = std::time::Instant::now();
        let mut mobility = build_mobility(spec, backend, tol)?;
        let op = match t {
            None => MobBound::new(mobility.as_mut(), x)?,
            Some(t) => MobBound::with_targets(mobility.as_mut(), x, t)?,
        };
        let mut v = vec![0.0; 3 * m];
        op.apply(f, v.as_chunks_mut::<3>().0)?;
        // the FMM's tree and operators are freed inside the timed span (library work)
        drop(mobility);
        Ok((v, t0.elapsed().as_secs_f64()))
    })?
    .map_err(mobility_err)?;
    Ok((to_numpy(py, out, &[m, 3])?, format!("{backend:?}").to_lowercase(), secs))
}

struct OpState {
    mobility: Box<dyn Mobility>,
    x: Vec<Vec3>,
    targets: Option<Vec<Vec3>>,
}

/// `lamina.Operator`: the mobility bound to fixed points (see python/lamina/__init__.py).
#[pyclass(module = "lamina._lamina", name = "_Operator", frozen)]
struct Operator {
    state: Mutex<OpState>,
    n_sources: usize,
    n_targets: usize,
    describe: String,
    threads: Option<usize>,
    /// Seconds inside the library of the last `apply` (the binding's overhead is the rest).
    last_seconds: Mutex<f64>,
}

#[pymethods]
impl Operator {
    #[new]
    #[pyo3(signature = (points, kernel, kappa, alpha, targets, backend, tol, threads))]
    #[allow(clippy::too_many_arguments)]
    fn new<'py>(
        points: &Bound<'py, PyAny>,
        kernel: &str,
        kappa: Option<f64>,
        alpha: Option<f64>,
        targets: Option<&Bound<'py, PyAny>>,
        backend: &str,
        tol: f64,
        threads: Option<usize>,
    ) -> PyResult<Self> {
        let (k, brinkman_needs_kappa) = kernel_args(kernel, kappa, alpha, backend, tol, targets.is_some())?;
        pool(threads)?;
        let pa = f64_array(points, "points")?;
        let (x, _) = rows(&pa, "points", false)?;
        check_finite("points", x)?;
        let t = match targets {
            Some(t) => {
                let ta = f64_array(t, "targets")?;
                let (t, _) = rows(&ta, "targets", false)?;
                check_finite("targets", t)?;
                if brinkman_needs_kappa {
                    check_no_coincidence(x, t)?;
                }
                Some(t.to_vec())
            }
            None => None,
        };
        // `auto` for an operator applied many times: the simulation's rule (the FMM above the
        // crossover size, `mobility::fmm_crossover`), not the one-call rule of `evaluate`
        let mobility = build_mobility(k.spec, k.backend, k.tol).map_err(mobility_err)?;
        let n_sources = x.len();
        let n_targets = t.as_ref().map_or(n_sources, |t| t.len());
        let describe = mobility.describe();
        Ok(Operator {
            state: Mutex::new(OpState { mobility, x: x.to_vec(), targets: t }),
            n_sources,
            n_targets,
            describe,
            threads,
            last_seconds: Mutex::new(0.0),
        })
    }

    /// Apply to `(N, 3)` or `(k, N, 3)` forces; returns `(M, 3)` or `(k, M, 3)`.
    fn apply<'py>(&self, py: Python<'py>, forces: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let fa = f64_array(forces, "forces")?;
        let (f, shape) = rows(&fa, "forces", true)?;
        let n = shape[shape.len() - 2];
        if n != self.n_sources {
            return Err(value_err(format!("forces has {n} rows but the operator has {} points", self.n_sources)));
        }
        check_finite("forces", f)?;
        let k = if shape.len() == 3 { shape[0] } else { 1 };
        let m = self.n_targets;
        let long = k.saturating_mul(m).saturating_mul(n) >= LONG_PAIRS;
        let state = &self.state;
        let (out, secs) = compute(py, self.threads, long, None, move || -> Result<(Vec<f64>, f64), MobilityError> {
            let mut st = state.lock().unwrap_or_else(|e| e.into_inner());
            let t0 = std::time::Instant::now();
            let OpState { mobility, x, targets } = &mut *st;
            let op = match targets {
                None => MobBound::new(mobility.as_mut(), x)?,
                Some(t) => MobBound::with_targets(mobility.as_mut(), x, t)?,
            };
            let mut v = vec![0.0; k * m * 3];
            let outs = v.as_chunks_mut::<3>().0;
            if k == 1 {
                op.apply(f, outs)?;
            } else if n == 0 || m == 0 {
                // nothing to compute (chunks of length 0 cannot be split)
            } else {
                let fs: Vec<&[Vec3]> = f.chunks(n).collect();
                let mut os: Vec<&mut [Vec3]> = outs.chunks_mut(m).collect();
                op.apply_many(&fs, &mut os)?;
            }
            Ok((v, t0.elapsed().as_secs_f64()))
        })?
        .map_err(mobility_err)?;
        *self.last_seconds.lock().unwrap_or_else(|e| e.into_inner()) = secs;
        let out_shape = if shape.len() == 3 { vec![k, m, 3] } else { vec![m, 3] };
        to_numpy(py, out, &out_shape)
    }

    /// The statistics of the last FMM application (`None` for the direct sum).
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let st = self.state.lock().unwrap_or_else(|e| e.into_inner());
        match st.mobility.fmm_stats() {
            Some(s) if s.n_sources > 0 => Ok(Some(stats_dict(py, &s)?)),
            _ => Ok(None),
        }
    }

    /// Seconds the last `apply` spent in the library (binding, GIL and conversions excluded).
    #[getter]
    fn last_seconds(&self) -> f64 {
        *self.last_seconds.lock().unwrap_or_else(|e| e.into_inner())
    }

    #[getter]
    fn n_sources(&self) -> usize {
        self.n_sources
    }

    #[getter]
    fn n_targets(&self) -> usize {
        self.n_targets
    }

    #[getter]
    fn describe(&self) -> String {
        self.describe.clone()
    }
}

/// Set the FMM's on-disk operator cache folder (`None`: no cache).
#[pyfunction]
#[pyo3(signature = (path))]
fn set_fmm_cache(path: Option<PathBuf>) {
    mob::set_fmm_disk_cache(path.map(lamina_fmm::DiskCache::new));
}

/// The FMM's on-disk operator cache folder (`None`: none).
#[pyfunction]
fn fmm_cache() -> Option<PathBuf> {
    mob::fmm_disk_cache().map(|c| c.dir().to_path_buf())
}

// ---------------------------------------------------------------------------------------------
// scenes

#[derive(Clone)]
enum Base {
    Builtin,
    File(PathBuf),
    Text(String),
}

/// `lamina.Scene`: a base (built-in, file or text) plus `KEY=VALUE` overrides, rebuilt through
/// the library's parser at each `set` (`Scene::from_file(path, sets)`), exactly as the command
/// line's `--set`.
#[pyclass(module = "lamina._lamina", name = "_Scene")]
#[derive(Clone)]
struct PyScene {
    base: Base,
    sets: Vec<String>,
    scene: Scene,
}

fn scene_err(e: SceneError) -> PyErr {
    let msg = chain(&e);
    match &e {
        SceneError::Io { err, .. } if err.kind() == std::io::ErrorKind::NotFound => {
            pyo3::exceptions::PyFileNotFoundError::new_err(msg)
        }
        SceneError::Io { .. } => pyo3::exceptions::PyOSError::new_err(msg),
        _ if msg.contains("unknown field") => PyKeyError::new_err(msg),
        _ => value_err(msg),
    }
}

fn build_scene(base: &Base, sets: &[String]) -> Result<Scene, SceneError> {
    match base {
        Base::Builtin => Scene::builtin(sets),
        Base::File(p) => Scene::from_file(p, sets),
        Base::Text(t) => Scene::from_toml_str(t, "scene text", sets),
    }
}

/// A Python value as TOML text (the VALUE of `--set KEY=VALUE`).
fn toml_text(v: &Bound<'_, PyAny>) -> PyResult<String> {
    if v.is_instance_of::<PyBool>() {
        return Ok(if v.extract::<bool>()? { "true" } else { "false" }.into());
    }
    if v.is_instance_of::<PyInt>() {
        return Ok(v.str()?.to_string());
    }
    if v.is_instance_of::<PyFloat>() {
        let f: f64 = v.extract()?;
        return Ok(if f.is_nan() {
            "nan".into()
        } else if f.is_infinite() {
            (if f > 0.0 { "inf" } else { "-inf" }).into()
        } else {
            format!("{f:?}")
        });
    }
    if v.is_instance_of::<PyString>() {
        let s: String = v.extract()?;
        return Ok(serde_json::to_string(&s).unwrap_or_default());
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let parts = v.try_iter()?.map(|x| toml_text(&x?)).collect::<PyResult<Vec<_>>>()?;
        return Ok(format!("[{}]", parts.join(", ")));
    }
    if let Ok(p) = v.extract::<PathBuf>() {
        return Ok(serde_json::to_string(&p.to_string_lossy()).unwrap_or_default());
    }
    // numpy scalars and the like
    if let Ok(f) = v.call_method0("__float__").and_then(|f| f.extract::<f64>()) {
        if v.hasattr("__index__")? {
            return Ok(v.call_method0("__index__")?.str()?.to_string());
        }
        return toml_text(&PyFloat::new(v.py(), f).into_any());
    }
    Err(PyTypeError::new_err(format!(
        "scene values are bool, int, float, str, path or lists of them, not {}",
        v.get_type().name()?
    )))
}

fn toml_to_py<'py>(py: Python<'py>, v: &toml::Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        toml::Value::String(s) => s.into_pyobject(py)?.into_any(),
        toml::Value::Integer(i) => i.into_pyobject(py)?.into_any(),
        toml::Value::Float(f) => f.into_pyobject(py)?.into_any(),
        toml::Value::Boolean(b) => PyBool::new(py, *b).to_owned().into_any(),
        toml::Value::Datetime(d) => d.to_string().into_pyobject(py)?.into_any(),
        toml::Value::Array(a) => {
            PyList::new(py, a.iter().map(|x| toml_to_py(py, x)).collect::<PyResult<Vec<_>>>()?)?.into_any()
        }
        toml::Value::Table(t) => {
            let d = PyDict::new(py);
            for (k, x) in t {
                d.set_item(k, toml_to_py(py, x)?)?;
            }
            d.into_any()
        }
    })
}

fn leaf_keys(t: &toml::Table, prefix: &str, out: &mut Vec<String>) {
    for (k, v) in t {
        let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
        match v {
            toml::Value::Table(t) => leaf_keys(t, &key, out),
            _ => out.push(key),
        }
    }
}

impl PyScene {
    /// The scene as its written TOML (every input key, defaults included) read back as a table.
    fn table(&self) -> PyResult<toml::Table> {
        toml::from_str(&self.scene.to_toml()).map_err(|e| PyRuntimeError::new_err(format!("scene as TOML: {e}")))
    }
}

#[pymethods]
impl PyScene {
    #[new]
    fn new() -> PyResult<Self> {
        let scene = build_scene(&Base::Builtin, &[]).map_err(scene_err)?;
        Ok(PyScene { base: Base::Builtin, sets: Vec::new(), scene })
    }

    #[staticmethod]
    fn from_toml(path: PathBuf) -> PyResult<Self> {
        let base = Base::File(path);
        let scene = build_scene(&base, &[]).map_err(scene_err)?;
        Ok(PyScene { base, sets: Vec::new(), scene })
    }

    #[staticmethod]
    fn from_string(text: String) -> PyResult<Self> {
        let base = Base::Text(text);
        let scene = build_scene(&base, &[]).map_err(scene_err)?;
        Ok(PyScene { base, sets: Vec::new(), scene })
    }

    /// Set a dotted key, validated as the command line's `--set KEY=VALUE`.
    fn set(&mut self, key: &str, value: &Bound<'_, PyAny>) -> PyResult<()> {
        if key.trim().is_empty() || key.contains('=') || key.split('.').any(|p| p.trim().is_empty()) {
            return Err(PyKeyError::new_err(format!(
                "{key:?} is not a scene key (a dotted name such as \"sheet.resolution\")"
            )));
        }
        let text = toml_text(value)?;
        let mut sets = self.sets.clone();
        sets.push(format!("{key}={text}"));
        let scene = build_scene(&self.base, &sets).map_err(|e| {
            let msg = chain(&e);
            if msg.contains("unknown field") {
                let keys = self.keys().unwrap_or_default().join(", ");
                PyKeyError::new_err(format!("{key}: {msg} (the scene's keys: {keys})"))
            } else {
                scene_err(e)
            }
        })?;
        self.sets = sets;
        self.scene = scene;
        Ok(())
    }

    /// The value at a dotted key (every input key, defaults included); `KeyError` if absent.
    fn get<'py>(&self, py: Python<'py>, key: &str) -> PyResult<Bound<'py, PyAny>> {
        let table = self.table()?;
        let mut parts = key.split('.');
        let mut v = parts.next().and_then(|p| table.get(p));
        for p in parts {
            v = v.and_then(|x| x.as_table()).and_then(|t| t.get(p));
        }
        match v {
            Some(v) if !v.is_table() => toml_to_py(py, v),
            _ => Err(PyKeyError::new_err(format!(
                "{key:?} is not a key of this scene (its keys: {})",
                self.keys()?.join(", ")
            ))),
        }
    }

    /// The dotted keys of the scene (every input key, defaults included).
    fn keys(&self) -> PyResult<Vec<String>> {
        let mut out = Vec::new();
        leaf_keys(&self.table()?, "", &mut out);
        Ok(out)
    }

    /// The scene as TOML text (`Scene::to_toml`: every input value, defaults marked).
    fn to_toml(&self) -> String {
        self.scene.to_toml()
    }

    /// The `KEY=VALUE` overrides applied so far.
    #[getter]
    fn sets(&self) -> Vec<String> {
        self.sets.clone()
    }

    fn __eq__(&self, other: &PyScene) -> bool {
        self.scene == other.scene
    }

    fn copy(&self) -> Self {
        self.clone()
    }

    /// The rest mesh of the scene (nodes, triangles).
    fn mesh<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let scene = self.scene.clone();
        let mesh = compute(py, None, false, None, move || scene.build_mesh())?.map_err(|e| value_err(chain(&e)))?;
        mesh_dict(py, mesh)
    }
}

// ---------------------------------------------------------------------------------------------
// meshes

fn mesh_dict(py: Python<'_>, mesh: Mesh) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    let nt = mesh.tris.len();
    let tris: Vec<i64> = mesh.tris.iter().flatten().map(|&i| i as i64).collect();
    let l_min = mesh.l_min();
    d.set_item("nodes", vec3s_to_numpy(py, mesh.nodes)?)?;
    d.set_item("triangles", PyArray1::from_vec(py, tris).reshape(vec![nt, 3])?)?;
    d.set_item("l_min", l_min)?;
    Ok(d)
}

/// `lamina.mesh(shape, resolution)`: the generated rest mesh, as `lamina mesh`.
#[pyfunction]
#[pyo3(signature = (shape, resolution))]
fn mesh<'py>(py: Python<'py>, shape: &str, resolution: Option<i64>) -> PyResult<Bound<'py, PyDict>> {
    let s = match shape {
        "disc" => Shape::Disc,
        "square" => Shape::Square,
        "rectangle" => Shape::Rectangle,
        s => return Err(value_err(format!("unknown shape {s:?}: expected \"disc\", \"square\" or \"rectangle\""))),
    };
    let r = match resolution {
        None => s.default_resolution(),
        Some(r) if r < 1 => return Err(value_err(format!("resolution must be at least 1, got {r}"))),
        Some(r) => r as usize,
    };
    let m = compute(py, None, false, None, move || Mesh::generate(s, r))?.map_err(|e| value_err(chain(&e)))?;
    mesh_dict(py, m)
}

// ---------------------------------------------------------------------------------------------
// solvers

fn observables_dict<'py>(
    py: Python<'py>,
    rows: &[lamina::model::observables::Observables],
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let cols = lamina::model::observables::COLUMNS;
    let vals: Vec<[f64; 26]> = rows.iter().map(|o| o.values()).collect();
    for (j, c) in cols.iter().enumerate() {
        let col: Vec<f64> = vals.iter().map(|v| v[j]).collect();
        d.set_item(*c, PyArray1::from_vec(py, col))?;
    }
    Ok(d)
}

/// What `steady` computes, before it becomes Python objects.
struct SteadyOut {
    outcome: &'static str,
    message: String,
    x: Vec<Vec3>,
    residual: f64,
    lambda: f64,
    tol: f64,
    history: Vec<lamina::solve::newton::NewtonRecord>,
    newton_steps: usize,
    gmres: usize,
    apps: usize,
    first: lamina::model::observables::Observables,
    last: lamina::model::observables::Observables,
    eigs: Option<(Vec<lamina::solve::eigs::Eig>, lamina::solve::eigs::Verdict)>,
    mesh: Mesh,
    describe: String,
    scene_toml: String,
    interrupted: bool,
}

/// `lamina steady` without its files: the library's steady state
/// (`lamina::run::steady_state::solve_steady`), as `src/cli/steady.rs` calls it (every
/// eigenvalue right of the default threshold, at least `eigs`).
fn steady_core(
    scene: Scene,
    eigs: usize,
    tol: Option<f64>,
    max_iter: usize,
    dt0: Option<f64>,
    interrupt: Arc<AtomicUsize>,
) -> Result<SteadyOut, String> {
    use lamina::run::steady_state::{solve_steady, SteadyStateOptions};
    let e = |e: &dyn std::error::Error| chain(e);
    let mut p = lamina::run::steady::prepare(scene).map_err(|x| e(&x))?;
    let opts = SteadyStateOptions { tol, max_iter, dt0, eigs, interrupt: Some(interrupt), ..Default::default() };
    let mut history = Vec::new();
    let mut st = solve_steady(&mut p, &opts, &mut |r| history.push(r.clone())).map_err(|x| e(&x))?;
    let eig = match st.stability.take() {
        Some(r) => {
            let s = r.map_err(|x| e(&x))?;
            Some((s.spectrum.eigs, s.verdict))
        }
        None => None,
    };
    Ok(SteadyOut {
        outcome: st.outcome(),
        message: match &st.error {
            Some(err) => format!("the solver stopped: {}", e(err)),
            None => st.message,
        },
        x: st.x,
        residual: st.residual,
        lambda: st.lambda,
        tol: st.tol,
        history,
        newton_steps: st.newton_steps,
        gmres: st.gmres_iterations,
        apps: st.mobility_applications,
        first: st.first,
        last: st.last,
        eigs: eig,
        describe: p.sys.mobility().describe(),
        scene_toml: p.scene.to_toml(),
        mesh: p.mesh,
        interrupted: st.interrupted,
    })
}

/// `lamina.steady`: see python/lamina/__init__.py.
#[pyfunction]
#[pyo3(signature = (scene, eigs, tol, max_iter, dt0, threads))]
fn steady<'py>(
    py: Python<'py>,
    scene: &PyScene,
    eigs: usize,
    tol: Option<f64>,
    max_iter: usize,
    dt0: Option<f64>,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyDict>> {
    if let Some(t) = tol {
        if !(t > 0.0 && t < 1.0) {
            return Err(value_err(format!("tol {t}: must be in (0, 1)")));
        }
    }
    if let Some(d) = dt0 {
        if !(d > 0.0 && d.is_finite()) {
            return Err(value_err(format!("dt0 {d}: must be a positive number")));
        }
    }
    if max_iter == 0 {
        return Err(value_err("max_iter must be at least 1"));
    }
    let sc = scene.scene.clone();
    let flag = Arc::new(AtomicUsize::new(0));
    let f2 = flag.clone();
    let r = compute(py, threads, true, Some(&flag), move || steady_core(sc, eigs, tol, max_iter, dt0, f2))?
        .map_err(PyRuntimeError::new_err)?;
    if r.interrupted {
        return Err(PyKeyboardInterrupt::new_err("lamina.steady interrupted"));
    }
    let d = PyDict::new(py);
    d.set_item("outcome", r.outcome)?;
    d.set_item("message", r.message)?;
    d.set_item("x", vec3s_to_numpy(py, r.x)?)?;
    d.set_item("residual", r.residual)?;
    d.set_item("lambda_", r.lambda)?;
    d.set_item("tol", r.tol)?;
    d.set_item("newton_steps", r.newton_steps)?;
    d.set_item("gmres_iterations", r.gmres)?;
    d.set_item("mobility_applications", r.apps)?;
    d.set_item("observables", observables_dict(py, &[r.first, r.last])?)?;
    let h = PyDict::new(py);
    macro_rules! col {
        ($name:ident, $conv:expr) => {
            h.set_item(stringify!($name), PyArray1::from_vec(py, r.history.iter().map($conv).collect::<Vec<f64>>()))?;
        };
    }
    col!(iter, |x| x.iter as f64);
    col!(residual, |x| x.residual);
    col!(gmres_iters, |x| x.gmres_iters as f64);
    col!(gmres_rel, |x| x.gmres_rel);
    col!(dt, |x| x.dt);
    col!(step, |x| x.step);
    col!(lambda, |x| x.lambda);
    col!(l, |x| x.l);
    col!(rejected, |x| x.rejected as f64);
    col!(wall_s, |x| x.wall_s);
    col!(factorized, |x| x.factorized as u8 as f64);
    col!(applications, |x| x.applications as f64);
    d.set_item("history", h)?;
    match r.eigs {
        Some((values, v)) => {
            let e = PyDict::new(py);
            e.set_item("re", PyArray1::from_vec(py, values.iter().map(|x| x.re).collect::<Vec<_>>()))?;
            e.set_item("im", PyArray1::from_vec(py, values.iter().map(|x| x.im).collect::<Vec<_>>()))?;
            e.set_item("residual", PyArray1::from_vec(py, values.iter().map(|x| x.residual).collect::<Vec<_>>()))?;
            e.set_item("neutral", values.iter().map(|x| x.neutral).collect::<Vec<_>>())?;
            e.set_item("converged", values.iter().map(|x| x.converged).collect::<Vec<_>>())?;
            e.set_item(
                "out_of_plane",
                PyArray1::from_vec(py, values.iter().map(|x| x.out_of_plane).collect::<Vec<_>>()),
            )?;
            e.set_item(
                "material_rotation",
                PyArray1::from_vec(py, values.iter().map(|x| x.material_rotation).collect::<Vec<_>>()),
            )?;
            d.set_item("eigenvalues", e)?;
            let s = PyDict::new(py);
            s.set_item("stable", v.stable)?;
            s.set_item("unstable", v.unstable)?;
            s.set_item("unstable_in_plane", v.unstable_in_plane)?;
            s.set_item("rotation_mode", v.rotation_mode.is_some())?;
            s.set_item("describe", v.describe())?;
            d.set_item("stability", s)?;
        }
        None => {
            d.set_item("eigenvalues", py.None())?;
            d.set_item("stability", py.None())?;
        }
    }
    d.set_item("mesh", mesh_dict(py, r.mesh)?)?;
    d.set_item("describe", r.describe)?;
    d.set_item("scene_toml", r.scene_toml)?;
    Ok(d)
}

/// The continuation's observer of the binding: records each point's extent `l` (and its state
/// when asked) and stops the continuation when Ctrl-C set the flag.
struct FollowObserver {
    interrupt: Arc<AtomicUsize>,
    keep_states: bool,
    l: Vec<f64>,
    states: Vec<Vec<f64>>,
}

impl lamina::solve::continuation::Observer<lamina::run::problem::SheetProblem> for FollowObserver {
    fn point(
        &mut self,
        problem: &mut lamina::run::problem::SheetProblem,
        pt: &lamina::solve::continuation::Point,
        _kind: lamina::solve::continuation::PointKind,
    ) -> Result<(), lamina::solve::continuation::ObserverError> {
        use lamina::solve::problem::SteadyProblem;
        self.l.push(problem.size(&pt.state.x));
        if self.keep_states {
            self.states.push(pt.state.x.clone());
        }
        Ok(())
    }
    fn stop(&self) -> bool {
        self.interrupt.load(SeqCst) != 0
    }
}

/// The options of `follow`, checked as `lamina continue` checks its flags.
struct FollowArgs {
    axis: lamina::ParamAxis,
    param: String,
    from: f64,
    to: f64,
    ds: f64,
    ds_max: f64,
    max_points: usize,
    eigs: usize,
    branches: usize,
}

/// `lamina continue`'s step checks (`cli::cont::check_steps`).
fn check_steps(ds: f64, ds_max: f64, ds_min: f64, reach: f64) -> Result<(), String> {
    for (name, v) in [("ds", ds), ("ds_max", ds_max)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(format!("{name} {v}: must be a finite positive number (an arclength step)"));
        }
    }
    if ds < ds_min {
        return Err(format!("ds {ds:e}: below the smallest step the corrector halves down to ({ds_min:e})"));
    }
    if ds > ds_max {
        return Err(format!("ds {ds} ds_max {ds_max}: need ds <= ds_max (raise ds_max, or lower ds)"));
    }
    if ds_max > reach {
        return Err(format!(
            "ds_max {ds_max:e}: longer than the whole branch can be ({reach:.4}: the larger of |stop - start| and the \
             RMS displacement stop.max_stretch * l_rest); use at most that"
        ));
    }
    Ok(())
}

struct FollowOut {
    set: lamina::solve::continuation::BranchSet,
    failure: Option<String>,
    obs: FollowObserver,
    n_nodes: usize,
}

/// `lamina continue` without its files: the same scene (`param=start` set as `--set`), first
/// steady state, options and `follow_branches` call as `src/cli/cont.rs`.
/// Errors: `Err(Ok(m))` bad options (`ValueError`), `Err(Err(m))` a failure (`RuntimeError`).
fn follow_core(scene: Scene, a: &FollowArgs, obs: FollowObserver) -> Result<FollowOut, Result<String, String>> {
    use lamina::run::problem::SheetProblem;
    use lamina::run::steady_state::{first_state, FirstStateError};
    use lamina::solve::continuation::{follow_branches, ContOptions};
    let e = |e: &dyn std::error::Error| Err(chain(e));
    let mut p = lamina::run::steady::prepare(scene).map_err(|x| Ok(chain(&x)))?;
    let opts = ContOptions {
        from: a.from,
        to: a.to,
        ds: a.ds,
        ds_max: a.ds_max,
        max_points: a.max_points,
        eigs: a.eigs,
        branches: a.branches,
        ..p.cont_options()
    };
    check_steps(a.ds, a.ds_max, opts.ds_min, (a.to - a.from).abs().max(opts.max_size)).map_err(Ok)?;
    let start = match first_state(&mut p, &a.param, a.from, Some(obs.interrupt.clone())) {
        Ok((start, _)) => start,
        Err(FirstStateError::NoSteady { interrupted: true, .. }) => {
            return Ok(FollowOut { set: Default::default(), failure: None, obs, n_nodes: 0 });
        }
        Err(x) => return Err(Err(chain(&x))),
    };
    let n_nodes = p.mesh.nodes.len();
    let mut problem = SheetProblem::new(p, a.axis).map_err(|x| e(&x))?;
    let mut obs = obs;
    let (set, failure) = match follow_branches(&mut problem, start, &opts, &mut obs) {
        Ok(set) => (set, None),
        Err(err) => (*err.partial, Some(chain(&err.error))),
    };
    Ok(FollowOut { set, failure, obs, n_nodes })
}

fn special_dict<'py>(py: Python<'py>, s: &lamina::solve::continuation::Special) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("param", s.param)?;
    d.set_item("l", s.l)?;
    d.set_item("kind", s.kind.clone())?;
    d.set_item("bracket", (s.bracket[0], s.bracket[1]))?;
    d.set_item("branch", s.branch)?;
    d.set_item("eigenvalue", s.eigenvalue)?;
    d.set_item("switched_to", s.switched_to)?;
    Ok(d)
}

/// `lamina.follow`: see python/lamina/__init__.py.
#[pyfunction]
#[pyo3(signature = (scene, param, start, stop, ds, ds_max, max_points, eigs, branches, states, threads))]
#[allow(clippy::too_many_arguments)]
fn follow<'py>(
    py: Python<'py>,
    scene: &PyScene,
    param: &str,
    start: Option<f64>,
    stop: f64,
    ds: f64,
    ds_max: f64,
    max_points: usize,
    eigs: usize,
    branches: Option<usize>,
    states: bool,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyDict>> {
    use lamina::run::steady::{check_param, get_param};
    let axis: lamina::ParamAxis = param.parse().map_err(|e: lamina::run::steady::ParamError| value_err(chain(&e)))?;
    let from = start.unwrap_or_else(|| get_param(&scene.scene, axis));
    if !(from.is_finite() && stop.is_finite() && from != stop) {
        return Err(value_err(format!("start {from} stop {stop}: need two different finite values")));
    }
    check_param(&scene.scene, axis, from).map_err(|e| value_err(format!("start {from}: {}", chain(&e))))?;
    check_param(&scene.scene, axis, stop).map_err(|e| value_err(format!("stop {stop}: {}", chain(&e))))?;
    check_steps(ds, ds_max, lamina::solve::continuation::ContOptions::default().ds_min, f64::INFINITY)
        .map_err(value_err)?;
    if max_points == 0 {
        return Err(value_err("max_points must be at least 1"));
    }
    let branches = match branches {
        Some(0) => return Err(value_err("branches=0: need at least 1 (the first branch)")),
        Some(b) if b > 1 && eigs == 0 => {
            return Err(value_err(format!(
                "branches={b} with eigs=0: branch points are found by eigenvalues crossing zero, so switching needs \
                 them: give eigs > 0, or branches=1"
            )))
        }
        Some(b) => b,
        None if eigs == 0 => 1,
        None => 2,
    };
    let mut sets = scene.sets.clone();
    sets.push(format!("{param}={from}"));
    let sc = build_scene(&scene.base, &sets).map_err(scene_err)?;
    let a = FollowArgs { axis, param: param.to_string(), from, to: stop, ds, ds_max, max_points, eigs, branches };
    let flag = Arc::new(AtomicUsize::new(0));
    let obs = FollowObserver { interrupt: flag.clone(), keep_states: states, l: Vec::new(), states: Vec::new() };
    let r = compute(py, threads, true, Some(&flag), move || follow_core(sc, &a, obs))?.map_err(|m| match m {
        Ok(bad) => value_err(bad),
        Err(failure) => PyRuntimeError::new_err(failure),
    })?;
    if flag.load(SeqCst) != 0 {
        return Err(PyKeyboardInterrupt::new_err(format!(
            "lamina.follow interrupted after {} points",
            r.set.points.len()
        )));
    }
    if let Some(f) = &r.failure {
        if r.set.points.is_empty() {
            return Err(PyRuntimeError::new_err(f.clone()));
        }
    }
    let pts = &r.set.points;
    let d = PyDict::new(py);
    let col = |f: &dyn Fn(&lamina::solve::continuation::Point) -> f64| -> Vec<f64> { pts.iter().map(f).collect() };
    d.set_item("param", PyArray1::from_vec(py, col(&|p| p.state.p)))?;
    d.set_item("l", PyArray1::from_vec(py, r.obs.l.clone()))?;
    d.set_item(
        "unstable",
        PyArray1::from_vec(py, pts.iter().map(|p| p.unstable.map_or(-1, |u| u as i64)).collect::<Vec<i64>>()),
    )?;
    d.set_item("fold", pts.iter().map(|p| p.fold).collect::<Vec<bool>>())?;
    d.set_item("branch_point", pts.iter().map(|p| p.branch_point).collect::<Vec<bool>>())?;
    d.set_item("branch", PyArray1::from_vec(py, pts.iter().map(|p| p.branch as i64).collect::<Vec<i64>>()))?;
    d.set_item("residual", PyArray1::from_vec(py, col(&|p| p.residual)))?;
    d.set_item("ds", PyArray1::from_vec(py, col(&|p| p.ds)))?;
    d.set_item("newton", PyArray1::from_vec(py, pts.iter().map(|p| p.newton as i64).collect::<Vec<i64>>()))?;
    d.set_item("gmres", PyArray1::from_vec(py, pts.iter().map(|p| p.gmres as i64).collect::<Vec<i64>>()))?;
    let ne = eigs;
    let mut re = vec![f64::NAN; pts.len() * ne];
    let mut im = vec![f64::NAN; pts.len() * ne];
    for (i, p) in pts.iter().enumerate() {
        for (k, e) in p.eigs.iter().take(ne).enumerate() {
            re[i * ne + k] = e.re;
            im[i * ne + k] = e.im;
        }
    }
    d.set_item("eig_re", to_numpy(py, re, &[pts.len(), ne])?)?;
    d.set_item("eig_im", to_numpy(py, im, &[pts.len(), ne])?)?;
    let folds = r.set.folds.iter().map(|s| special_dict(py, s)).collect::<PyResult<Vec<_>>>()?;
    d.set_item("folds", folds)?;
    let bps = r.set.branch_points.iter().map(|s| special_dict(py, s)).collect::<PyResult<Vec<_>>>()?;
    d.set_item("branch_points", bps)?;
    let mut messages = r.set.messages.clone();
    if let Some(f) = r.failure {
        messages.push(format!("failed: {f}"));
    }
    d.set_item("messages", messages)?;
    d.set_item("branches", r.set.branches)?;
    d.set_item("mobility_applications", r.set.applications)?;
    if states {
        let n = r.n_nodes;
        let flat: Vec<f64> = r.obs.states.into_iter().flatten().collect();
        let k = if n == 0 { 0 } else { flat.len() / (3 * n) };
        d.set_item("states", to_numpy(py, flat, &[k, n, 3])?)?;
    } else {
        d.set_item("states", py.None())?;
    }
    d.set_item("param_name", param)?;
    Ok(d)
}

/// A temporary run folder, removed on drop (`lamina.run` without `out`).
struct TempDir(PathBuf);

impl TempDir {
    fn new() -> std::io::Result<TempDir> {
        static COUNT: AtomicUsize = AtomicUsize::new(0);
        let nanos =
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0);
        let p = std::env::temp_dir().join(format!(
            "lamina-py-{}-{}-{nanos}",
            std::process::id(),
            COUNT.fetch_add(1, SeqCst)
        ));
        std::fs::create_dir_all(&p)?;
        Ok(TempDir(p))
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

struct RunOut {
    summary: lamina::run::driver::RunSummary,
    rows: Vec<lamina::model::observables::Observables>,
    x: Vec<Vec3>,
    mesh: Mesh,
}

/// `lamina.run`: see python/lamina/__init__.py.
#[pyfunction]
#[pyo3(signature = (scene, out, resume, force, progress, threads))]
fn run<'py>(
    py: Python<'py>,
    scene: &PyScene,
    out: Option<PathBuf>,
    resume: bool,
    force: bool,
    progress: bool,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyDict>> {
    use lamina::run::driver::{run_scene, Progress, RunOptions};
    if resume && out.is_none() {
        return Err(value_err("resume=True needs out (the run folder to continue)"));
    }
    if resume && force {
        return Err(value_err("resume and force exclude each other"));
    }
    let tmp = match &out {
        Some(_) => None,
        None => Some(TempDir::new().map_err(|e| PyRuntimeError::new_err(format!("temporary run folder: {e}")))?),
    };
    let dir = out.clone().unwrap_or_else(|| tmp.as_ref().map(|t| t.0.clone()).unwrap_or_default());
    let sc = scene.scene.clone();
    let flag = Arc::new(AtomicUsize::new(0));
    let opts = RunOptions { out: dir.clone(), resume, force: force || tmp.is_some(), interrupt: Some(flag.clone()) };
    let r = compute(py, threads, true, Some(&flag), move || -> Result<RunOut, PyErr> {
        let start = std::time::Instant::now();
        let mut on = |p: Progress<'_>| {
            if !progress {
                return;
            }
            match p {
                Progress::Start { t0, t_max, n_nodes, describe } => {
                    eprintln!("lamina.run: {n_nodes} nodes, {describe}, t = {t0} .. {t_max}")
                }
                Progress::Checkpoint(o) => eprintln!(
                    "[{:>7.1} s] t = {:.3}  l = {:.5}  area = {:.4}  resid = {:.3e}  steps {}",
                    start.elapsed().as_secs_f64(),
                    o.t,
                    o.l,
                    o.area,
                    o.resid,
                    o.step
                ),
                Progress::Warning(w) => eprintln!("warning: {w}"),
                Progress::Note(n) => eprintln!("note: {n}"),
                Progress::Row(_) => {}
            }
        };
        let mesh_scene = sc.clone();
        let summary = run_scene(sc, &opts, &mut on).map_err(run_err)?;
        let ferr = |e: lamina::io::folder::FolderError| PyRuntimeError::new_err(chain(&e));
        let rows = lamina::io::folder::read_observables(&summary.out.join("observables.csv")).map_err(ferr)?;
        let ck = lamina::io::folder::read_checkpoint(&summary.out).map_err(ferr)?;
        let mesh = mesh_scene.build_mesh().map_err(|e| value_err(chain(&e)))?;
        Ok(RunOut { summary, rows, x: ck.final_state().to_vec(), mesh })
    })??;
    if flag.load(SeqCst) != 0 {
        return Err(PyKeyboardInterrupt::new_err(match &out {
            Some(o) => format!("lamina.run interrupted; resumable: lamina.run(scene, out={o:?}, resume=True)"),
            None => "lamina.run interrupted".to_string(),
        }));
    }
    let s = &r.summary;
    let d = PyDict::new(py);
    d.set_item("outcome", s.outcome.as_str())?;
    d.set_item("message", s.message.clone())?;
    d.set_item("t", s.t)?;
    d.set_item("steps", s.steps)?;
    d.set_item("rejected_steps", s.rejected_steps)?;
    d.set_item("wall_time_s", s.wall_time_s)?;
    d.set_item("out", out)?;
    d.set_item("observables", observables_dict(py, &r.rows)?)?;
    d.set_item("x", vec3s_to_numpy(py, r.x)?)?;
    d.set_item("mesh", mesh_dict(py, r.mesh)?)?;
    drop(tmp);
    Ok(d)
}

/// The test hook for the panic guard: panics inside a released-GIL computation.
#[pyfunction]
fn _panic_for_test(py: Python<'_>, long: bool) -> PyResult<()> {
    compute(py, Some(1), long, None, || -> () { panic!("deliberate test panic") })
}

/// The package's Rust half.
#[pymodule]
fn _lamina(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // the direct sums' code paths as `lamina` resolves them (LAMINA_NO_SIMD_DISPATCH, ...)
    lamina_kernels::set_code_paths(lamina_kernels::CodePaths::from_lookup(|k| std::env::var_os(k)));
    // the FMM operator cache as the command line resolves it (`lamina --fmm-cache`):
    // $LAMINA_FMM_CACHE (`off`: none), else $XDG_CACHE_HOME/lamina/fmm, else ~/.cache/lamina/fmm
    let env = |k: &str| std::env::var_os(k).filter(|v| !v.is_empty());
    let cache = match env("LAMINA_FMM_CACHE").map(PathBuf::from) {
        Some(c) if matches!(c.to_string_lossy().to_ascii_lowercase().as_str(), "off" | "none") => None,
        Some(c) => Some(c),
        None => env("XDG_CACHE_HOME")
            .map(PathBuf::from)
            .or_else(|| env("HOME").map(|h| PathBuf::from(h).join(".cache")))
            .map(|b| b.join("lamina").join("fmm")),
    };
    mob::set_fmm_disk_cache(cache.map(lamina_fmm::DiskCache::new));
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(set_fmm_cache, m)?)?;
    m.add_function(wrap_pyfunction!(fmm_cache, m)?)?;
    m.add_function(wrap_pyfunction!(mesh, m)?)?;
    m.add_function(wrap_pyfunction!(steady, m)?)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(follow, m)?)?;
    m.add_function(wrap_pyfunction!(_panic_for_test, m)?)?;
    m.add_class::<Operator>()?;
    m.add_class::<PyScene>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
