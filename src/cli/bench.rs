//! `lamina bench fmm`: FMM against the direct sum, time per evaluation and measured error;
//! `lamina bench vtk`: the size and write time of a frame, zlib against ascii ([`vtk`]).
//!
//! * `lamina bench fmm` (sweep): for each N and tolerance, points on the unit disc (z = 0),
//!   random forces; times the FMM (first evaluation = tree + operators; then the best of
//!   `--repeat` evaluations on the kept tree) and the direct sum, and measures the relative L2
//!   and max errors of the FMM against the direct sum. Above `--direct-max` points the direct sum
//!   runs on `--check` random targets only: its time is scaled up by `N / check` (column
//!   `direct_estimated = 1`) and the errors are measured on those targets. Writes a CSV, the
//!   crossover N per tolerance ([`crossover`]: the smallest N from which the FMM stays faster,
//!   ignoring sizes where its tree has no far field), an SVG plot of time against error, and (with `--points-dir`) the
//!   points and forces as raw little-endian f64 files for `benches/fmm3d_compare.py`.
//! * `lamina bench fmm --calibrate`: for each surface order p, the measured error on every point
//!   set (disc, the paper's meshes, stretched and wrinkled sheets, clustered points, two sheets far
//!   apart, a random 3-D cloud) and every kernel; the calibration table picks, per tolerance, the
//!   smallest p whose worst error is at most half the tolerance.

use anyhow::{bail, Context, Result};
use lamina::io::csv::num;
use lamina_fmm::{rel_errors, Fmm, FmmOptions};
use lamina_kernels::{KernelSpec, SourcesBuf, Vec3};
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

pub mod drag;
pub mod vtk;

/// Arguments of `lamina bench`: the benchmark.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub what: Bench,
}

/// The benchmarks.
#[derive(clap::Subcommand, Debug)]
pub enum Bench {
    /// FMM against the direct sum: time per evaluation and error, CSV + crossover + SVG plot.
    Fmm(Box<FmmArgs>),
    /// VTK frames: size and write time of the zlib and ascii encodings, CSV.
    Vtk(vtk::VtkArgs),
    /// Rigid-disc drags (broadside, edgewise) against the exact 16 and 32/3 over a mesh series, CSV.
    Drag(drag::DragArgs),
}

/// Arguments of `lamina bench fmm`.
#[derive(clap::Args, Debug)]
pub struct FmmArgs {
    /// Point counts (comma separated).
    #[arg(long, value_delimiter = ',', default_value = "1000,3000,10000,30000,100000,1000000")]
    pub sizes: Vec<usize>,
    /// Requested tolerances (comma separated).
    #[arg(long, value_delimiter = ',', default_value = "1e-3,1e-4,1e-5,1e-6,1e-7,1e-8,1e-9,1e-10")]
    pub tols: Vec<f64>,
    /// Kernel: oseen, regularized (kappa from --kappa) or brinkman (--alpha, --kappa).
    #[arg(long, default_value = "oseen")]
    pub kernel: String,
    /// Regularization parameter of the regularized kernel (and the Brinkman self term).
    #[arg(long, default_value_t = 50.0)]
    pub kappa: f64,
    /// Brinkman screening parameter.
    #[arg(long, default_value_t = 2.0)]
    pub alpha: f64,
    /// Above this N the direct sum runs on `--check` targets only (time extrapolated).
    #[arg(long, default_value_t = 30000)]
    pub direct_max: usize,
    /// Targets on which errors are measured (and the direct sum timed) above `--direct-max`.
    #[arg(long, default_value_t = 4000)]
    pub check: usize,
    /// Timed FMM evaluations per case (best kept).
    #[arg(long, default_value_t = 2)]
    pub repeat: usize,
    /// Skip FMM cases whose first evaluation would exceed this many seconds (estimated).
    #[arg(long, default_value_t = 120.0)]
    pub max_seconds: f64,
    /// Output CSV (written as OUT.partial and renamed when complete, so an existing file is
    /// replaced only by a finished benchmark). The published results are written by naming
    /// their file here.
    #[arg(short = 'o', long, default_value = "runs/bench-fmm.csv")]
    pub out: PathBuf,
    /// Output plot (SVG) of run time against measured error (default: --out with .svg).
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Write points/forces (raw f64 LE, x y z interleaved) per N here, for the fmm3d script.
    #[arg(long)]
    pub points_dir: Option<PathBuf>,
    /// Calibration mode (see module docs); writes `--out` as the calibration CSV.
    #[arg(long)]
    pub calibrate: bool,
    /// Orders tried in calibration mode.
    #[arg(long, value_delimiter = ',', default_value = "5,6,7,8,9,10,11,12,13,14")]
    pub orders: Vec<usize>,
    /// Points per set in calibration mode.
    #[arg(long, default_value_t = 3000)]
    pub calib_n: usize,
    /// Leaf size in calibration mode (small: deep trees, every list used).
    #[arg(long, default_value_t = 48)]
    pub calib_leaf: usize,
    /// Kernels in calibration mode (comma separated: oseen, regularized, brinkman).
    #[arg(long, value_delimiter = ',', default_value = "oseen,regularized,brinkman")]
    pub calib_kernels: Vec<String>,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

/// A small deterministic generator (SplitMix64), so that the points do not depend on crates.
pub struct Rng(u64);
impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9E3779B97F4A7C15) ^ 0xD1B54A32D192ED03)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E3779B97F4A7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
        z ^ (z >> 31)
    }
    /// Uniform in [-1, 1).
    pub fn sym(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

pub fn disc_points(n: usize, rng: &mut Rng) -> Vec<Vec3> {
    (0..n)
        .map(|_| loop {
            let (x, y) = (rng.sym(), rng.sym());
            if x * x + y * y < 1.0 {
                break [x, y, 0.0];
            }
        })
        .collect()
}

pub fn random_forces(n: usize, rng: &mut Rng) -> Vec<Vec3> {
    (0..n).map(|_| [rng.sym(), rng.sym(), rng.sym()]).collect()
}

/// The calibration point sets.
pub fn point_sets(n: usize, seed: u64) -> Vec<(String, Vec<Vec3>)> {
    let mut rng = Rng::new(seed);
    let mut sets = Vec::new();
    sets.push(("disc".to_string(), disc_points(n, &mut rng)));
    for shape in
        [lamina::model::mesh::Shape::Disc, lamina::model::mesh::Shape::Square, lamina::model::mesh::Shape::Rectangle]
    {
        if let Ok(m) = lamina::model::mesh::Mesh::generate(shape, shape.default_resolution()) {
            sets.push((format!("paper_{}", shape.name()), m.nodes));
        }
    }
    // a fine paper-style disc mesh
    if let Ok(m) = lamina::model::mesh::Mesh::generate(lamina::model::mesh::Shape::Disc, 60) {
        sets.push(("mesh_disc_60rings".to_string(), m.nodes));
    }
    let d = disc_points(n, &mut rng);
    sets.push(("stretched".to_string(), d.iter().map(|p| [4.0 * p[0], 0.25 * p[1], 0.0]).collect()));
    sets.push((
        "wrinkled".to_string(),
        d.iter().map(|p| [2.0 * p[0], 0.5 * p[1], 0.08 * (15.0 * p[0]).sin()]).collect(),
    ));
    sets.push((
        "folded".to_string(),
        d.iter().map(|p| if p[0] > 0.0 { [p[0], p[1], 0.0] } else { [0.0, p[1], -p[0] * 0.3] }).collect(),
    ));
    sets.push((
        "clustered".to_string(),
        (0..n)
            .map(|i| {
                let (s, c) = if i % 3 == 0 { (2e-3, [0.3, -0.2, 0.0]) } else { (1.0, [0.0; 3]) };
                let mut p = [0.0; 3];
                for (k, pk) in p.iter_mut().enumerate() {
                    *pk = c[k] + s * rng.sym().powi(3);
                }
                p
            })
            .collect(),
    ));
    sets.push((
        "two_sheets_far".to_string(),
        d.iter().enumerate().map(|(i, p)| if i % 2 == 0 { *p } else { [p[0] + 50.0, p[1] + 20.0, 3.0] }).collect(),
    ));
    sets.push(("cloud3d".to_string(), (0..n).map(|_| [rng.sym(), rng.sym(), rng.sym()]).collect()));
    sets
}

pub fn kernel_of(a: &FmmArgs) -> Result<KernelSpec> {
    let k = match a.kernel.as_str() {
        "oseen" => KernelSpec::Oseen,
        "regularized" => KernelSpec::Regularized { kappa: a.kappa },
        "brinkman" => KernelSpec::Brinkman { alpha: a.alpha, self_kappa: a.kappa },
        other => bail!("unknown kernel {other:?} (oseen, regularized, brinkman)"),
    };
    k.validate()?;
    Ok(k)
}

/// Direct sum at `targets` (indices into `pts`).
fn direct_at(k: KernelSpec, pts: &[Vec3], f: &[Vec3], idx: &[usize]) -> (Vec<Vec3>, f64) {
    let buf = SourcesBuf::from_aos(pts, f);
    let tg: Vec<Vec3> = idx.iter().map(|&i| pts[i]).collect();
    let mut out = vec![[0.0; 3]; tg.len()];
    let t = Instant::now();
    k.accumulate(&tg, buf.view(), &mut out, true);
    (out, t.elapsed().as_secs_f64())
}

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown cpu".into());
    let avx512 = {
        #[cfg(target_arch = "x86_64")]
        {
            is_x86_feature_detected!("avx512f")
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            false
        }
    };
    format!("{cpu}; {} threads{}", rayon::current_num_threads(), if avx512 { "; AVX-512" } else { "" })
}

/// Check every argument before any file is opened.
fn validate(a: &FmmArgs) -> Result<()> {
    kernel_of(a)?;
    if a.calibrate {
        if a.calib_n == 0 {
            bail!("--calib-n must be at least 1");
        }
        if a.orders.is_empty() {
            bail!("--orders: give at least one order");
        }
        for &p in &a.orders {
            Fmm::new(
                KernelSpec::Oseen,
                FmmOptions { tol: 1e-6, order: Some(p), leaf_size: Some(a.calib_leaf), ..Default::default() },
            )
            .with_context(|| format!("--orders {p} / --calib-leaf {}", a.calib_leaf))?;
        }
        for k in &a.calib_kernels {
            if !["oseen", "regularized", "brinkman"].contains(&k.as_str()) {
                bail!("--calib-kernels: unknown kernel {k:?} (oseen, regularized, brinkman)");
            }
        }
    } else {
        if a.sizes.is_empty() {
            bail!("--sizes: give at least one N");
        }
        if let Some(n) = a.sizes.iter().find(|&&n| n == 0) {
            bail!("--sizes: N must be positive, got {n}");
        }
        if a.tols.is_empty() {
            bail!("--tols: give at least one tolerance");
        }
        for &tol in &a.tols {
            Fmm::new(kernel_of(a)?, FmmOptions { tol, ..Default::default() })
                .with_context(|| format!("--tols {tol:e}"))?;
        }
        if a.check == 0 {
            bail!("--check must be at least 1");
        }
        if a.max_seconds.is_nan() || a.max_seconds <= 0.0 {
            bail!("--max-seconds must be > 0, got {}", a.max_seconds);
        }
    }
    Ok(())
}

/// A file written under a temporary name and renamed into place when complete.
struct Staged {
    tmp: PathBuf,
    dest: PathBuf,
}

impl Staged {
    fn create(dest: &std::path::Path) -> Result<(Staged, std::io::BufWriter<std::fs::File>)> {
        let mut name = dest.file_name().unwrap_or_default().to_os_string();
        name.push(".partial");
        let tmp = dest.with_file_name(name);
        let f = std::fs::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        Ok((Staged { tmp, dest: dest.to_path_buf() }, std::io::BufWriter::new(f)))
    }
    fn commit(self, mut w: std::io::BufWriter<std::fs::File>) -> Result<()> {
        w.flush().with_context(|| format!("writing {}", self.tmp.display()))?;
        drop(w);
        std::fs::rename(&self.tmp, &self.dest)
            .with_context(|| format!("renaming {} to {}", self.tmp.display(), self.dest.display()))
    }
}

pub fn main(a: Args) -> Result<()> {
    match a.what {
        Bench::Fmm(a) => fmm_main(*a),
        Bench::Vtk(a) => vtk::main(a),
        Bench::Drag(a) => drag::main(a),
    }
}

fn fmm_main(a: FmmArgs) -> Result<()> {
    validate(&a)?;
    super::init_threads(a.threads)?;
    if let Some(dir) = a.out.parent() {
        if !dir.as_os_str().is_empty() {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
    }
    if a.calibrate {
        return calibrate(&a);
    }
    sweep(&a)
}

fn calibrate(a: &FmmArgs) -> Result<()> {
    let (staged, mut w) = Staged::create(&a.out)?;
    writeln!(w, "kernel,points,n,order,leaf,rel_l2,rel_max,t_eval_s")?;
    let kernels = [
        ("oseen", KernelSpec::Oseen),
        ("regularized_k50", KernelSpec::Regularized { kappa: 50.0 }),
        ("brinkman_a2", KernelSpec::Brinkman { alpha: 2.0, self_kappa: 50.0 }),
    ];
    let sets = point_sets(a.calib_n, a.seed);
    let mut rng = Rng::new(a.seed + 7);
    for (name, pts) in &sets {
        let f = random_forces(pts.len(), &mut rng);
        let idx: Vec<usize> = (0..pts.len()).collect();
        for (kname, k) in kernels {
            if !a.calib_kernels.iter().any(|c| kname.starts_with(c.as_str())) {
                continue;
            }
            let (d, _) = direct_at(k, pts, &f, &idx);
            for &p in &a.orders {
                let mut fmm = Fmm::new(
                    k,
                    FmmOptions { tol: 1e-6, order: Some(p), leaf_size: Some(a.calib_leaf), ..Default::default() },
                )?;
                let mut u = vec![[0.0; 3]; pts.len()];
                let st = fmm.evaluate(pts, &f, &mut u)?;
                let (l2, mx) = rel_errors(&u, &d);
                writeln!(
                    w,
                    "{kname},{name},{},{p},{},{},{},{}",
                    pts.len(),
                    a.calib_leaf,
                    num(l2),
                    num(mx),
                    num(st.t_total)
                )?;
                eprintln!("{kname:16} {name:18} n {:6} p {p:2}: relL2 {l2:.2e} max {mx:.2e}", pts.len());
                w.flush()?;
            }
        }
    }
    staged.commit(w)?;
    eprintln!("wrote {}", a.out.display());
    Ok(())
}

/// What the plot and the crossover need of a CSV row.
struct Row {
    imp: String,
    n: usize,
    tol: f64,
    t_eval: f64,
    l2: f64,
    /// An FMM row whose tree had no far field (one leaf, or no M2L pair): the direct sum by
    /// another name, not a point of the crossover.
    direct_only: bool,
}

/// One size's timings for [`crossover`].
#[derive(Clone, Copy, Debug)]
pub struct Timing {
    pub n: usize,
    pub t_fmm: f64,
    pub t_direct: f64,
    /// The FMM's tree had no far field (a single leaf, or no M2L pair): it computed the direct
    /// sum, so the size says nothing about the crossover and is ignored.
    pub direct_only: bool,
}

/// Where the FMM overtakes the direct sum, for one tolerance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Crossover {
    /// The smallest measured N from which the FMM is faster at every larger measured N.
    pub first_n_faster: Option<usize>,
    /// The largest measured N below it where the direct sum was faster (`None`: the FMM was
    /// faster at every size where it had a far field, so the crossover is at or below
    /// `first_n_faster`).
    pub last_n_slower: Option<usize>,
    /// The crossover N, interpolated log-log in the time ratio between `last_n_slower` and
    /// `first_n_faster`.
    pub interpolated: Option<f64>,
}

/// The crossover of one tolerance from its timings (any order). Sizes where the FMM had no far
/// field are ignored; a size where the FMM is faster but the direct sum wins again at a larger
/// size does not count (the crossover is where the FMM *stays* faster).
pub fn crossover(timings: &[Timing]) -> Crossover {
    let mut t: Vec<Timing> =
        timings.iter().copied().filter(|t| !t.direct_only && t.t_fmm > 0.0 && t.t_direct > 0.0).collect();
    t.sort_by_key(|t| t.n);
    let faster = |t: &Timing| t.t_fmm < t.t_direct;
    let from = t.iter().rposition(|x| !faster(x)).map_or(0, |i| i + 1);
    if from == t.len() {
        return Crossover { first_n_faster: None, last_n_slower: t.last().map(|x| x.n), interpolated: None };
    }
    let hi = t[from];
    let Some(lo) = from.checked_sub(1).map(|i| t[i]) else {
        return Crossover { first_n_faster: Some(hi.n), last_n_slower: None, interpolated: None };
    };
    let (r0, r1) = ((lo.t_fmm / lo.t_direct).ln(), (hi.t_fmm / hi.t_direct).ln());
    let s = r0 / (r0 - r1);
    let (l0, l1) = ((lo.n as f64).ln(), (hi.n as f64).ln());
    Crossover { first_n_faster: Some(hi.n), last_n_slower: Some(lo.n), interpolated: Some((l0 + s * (l1 - l0)).exp()) }
}

/// The crossover in words, as `lamina bench fmm` prints it.
pub fn crossover_text(c: &Crossover, largest_n: Option<usize>) -> String {
    match (c.first_n_faster, c.interpolated) {
        (Some(first), Some(x)) => format!("crossover N ~ {x:.0} (the FMM is faster from N = {first} on)"),
        (Some(first), None) => {
            format!("crossover N <= {first} (the FMM is faster at every measured size where it has a far field)")
        }
        (None, _) => match largest_n.or(c.last_n_slower) {
            Some(n) => format!("no crossover up to N = {n} (the direct sum is faster at the largest size)"),
            None => "no crossover (no size where the FMM has a far field)".to_string(),
        },
    }
}

fn sweep(a: &FmmArgs) -> Result<()> {
    let k = kernel_of(a)?;
    let mach = machine();
    let mut rows: Vec<Row> = Vec::new();
    let (staged, mut w) = Staged::create(&a.out)?;
    writeln!(
        w,
        "impl,kernel,points,n,tol,order,leaf,t_first_s,t_eval_s,rel_l2,rel_max,err_targets,direct_estimated,machine"
    )?;
    for &n in &a.sizes {
        let mut rng = Rng::new(a.seed ^ n as u64);
        let pts = disc_points(n, &mut rng);
        let f = random_forces(n, &mut rng);
        if let Some(dir) = &a.points_dir {
            std::fs::create_dir_all(dir)?;
            let dump = |name: &str, v: &[Vec3]| -> Result<()> {
                let bytes: Vec<u8> = v.iter().flat_map(|p| p.iter().flat_map(|x| x.to_le_bytes())).collect();
                std::fs::write(dir.join(format!("{name}_{n}.f64")), bytes)?;
                Ok(())
            };
            dump("points", &pts)?;
            dump("forces", &f)?;
        }
        let estimated = n > a.direct_max;
        let idx: Vec<usize> = if estimated {
            let step = n as f64 / a.check as f64;
            (0..a.check).map(|i| ((i as f64 + 0.5) * step) as usize).collect()
        } else {
            (0..n).collect()
        };
        let (d, td) = direct_at(k, &pts, &f, &idx);
        let td_full = td * n as f64 / idx.len() as f64;
        let r = Row { imp: "direct".into(), n, tol: 0.0, t_eval: td_full, l2: 0.0, direct_only: false };
        writeln!(
            w,
            "direct,{},disc,{n},,,,{},{},0,0,{},{},{mach}",
            a.kernel,
            num(td_full),
            num(td_full),
            idx.len(),
            estimated as u8
        )?;
        rows.push(r);
        for &tol in &a.tols {
            let mut fmm = Fmm::new(k, FmmOptions { tol, ..Default::default() })?;
            // rough cost model from the smaller runs: skip what would take too long
            if let Some(prev) = rows.iter().rev().find(|r| r.imp == "lamina_fmm" && r.tol == tol) {
                let est = prev.t_eval * n as f64 / prev.n as f64;
                if est > a.max_seconds {
                    eprintln!("skip n {n} tol {tol:e}: estimated {est:.0} s > --max-seconds");
                    continue;
                }
            }
            let mut u = vec![[0.0; 3]; n];
            let t0 = Instant::now();
            let st = fmm.evaluate(&pts, &f, &mut u)?;
            let t_first = t0.elapsed().as_secs_f64();
            let direct_only = st.leaves <= 1 || st.m2l_pairs == 0;
            let mut best = f64::INFINITY;
            let mut best_st = st.clone();
            for _ in 0..a.repeat.max(1) {
                let t = Instant::now();
                let s = fmm.evaluate(&pts, &f, &mut u)?;
                let dt = t.elapsed().as_secs_f64();
                if dt < best {
                    (best, best_st) = (dt, s);
                }
            }
            let us: Vec<Vec3> = idx.iter().map(|&i| u[i]).collect();
            let (l2, mx) = rel_errors(&us, &d);
            eprintln!("{}", phases_line(&best_st));
            eprintln!(
                "n {n:8} tol {tol:.0e}: fmm {best:8.4} s (first {t_first:7.3} s, p {}, leaf {}) relL2 {l2:.2e} max {mx:.2e} | direct {td_full:8.3} s{}",
                fmm.order(),
                fmm.leaf_size(),
                if estimated { " (est)" } else { "" }
            );
            writeln!(
                w,
                "lamina_fmm,{},disc,{n},{},{},{},{},{},{},{},{},{},{mach}",
                a.kernel,
                num(tol),
                fmm.order(),
                fmm.leaf_size(),
                num(t_first),
                num(best),
                num(l2),
                num(mx),
                idx.len(),
                estimated as u8
            )?;
            w.flush()?;
            rows.push(Row { imp: "lamina_fmm".into(), n, tol, t_eval: best, l2, direct_only });
        }
    }
    // crossover per tolerance: the smallest N from which the FMM stays faster ([`crossover`])
    let cpath =
        a.out.with_file_name(format!("{}_crossover.csv", a.out.file_stem().unwrap_or_default().to_string_lossy()));
    let (cstaged, mut cw) = Staged::create(&cpath)?;
    writeln!(cw, "tol,crossover_n_interpolated,first_n_faster,last_n_slower")?;
    for &tol in &a.tols {
        let mut timings: Vec<Timing> = Vec::new();
        for r in rows.iter().filter(|r| r.imp == "lamina_fmm" && r.tol == tol) {
            if let Some(d) = rows.iter().find(|x| x.imp == "direct" && x.n == r.n) {
                timings.push(Timing { n: r.n, t_fmm: r.t_eval, t_direct: d.t_eval, direct_only: r.direct_only });
            }
        }
        let c = crossover(&timings);
        let opt = |v: Option<usize>| v.map(|c| c.to_string()).unwrap_or_default();
        writeln!(
            cw,
            "{},{},{},{}",
            num(tol),
            c.interpolated.map(|c| format!("{c:.0}")).unwrap_or_default(),
            opt(c.first_n_faster),
            opt(c.last_n_slower)
        )?;
        let ignored: Vec<String> = timings.iter().filter(|t| t.direct_only).map(|t| t.n.to_string()).collect();
        let largest = timings.iter().filter(|t| !t.direct_only).map(|t| t.n).max();
        eprintln!(
            "tol {tol:.0e}: {}{}",
            crossover_text(&c, largest),
            if ignored.is_empty() {
                String::new()
            } else {
                format!("; ignored N = {} (no far field: the direct sum)", ignored.join(", "))
            }
        );
    }
    staged.commit(w)?;
    cstaged.commit(cw)?;
    let plot = a.plot.clone().unwrap_or_else(|| a.out.with_extension("svg"));
    write_plot(&plot, &rows, &a.kernel)?;
    eprintln!("wrote {}, {}, {}", a.out.display(), cpath.display(), plot.display());
    Ok(())
}

/// The passes' time by phase of one evaluation ([`lamina_fmm::Phases`]), one line: the upward
/// and downward phases in wall seconds, the leaf pass's two in thread seconds.
pub fn phases_line(s: &lamina_fmm::Stats) -> String {
    let p = &s.phases;
    format!(
        "  passes: up {:.4} (p2m {:.4} m2m {:.4} c2e {:.4}) down {:.4} (p2l {:.4} fft {:.4} m2l {:.4} ifft {:.4} l2l \
         {:.4} c2e {:.4}) leaf {:.4} (thread s: far {:.4} p2p {:.4}; {:.3e} p2p pairs) s",
        s.t_up,
        p.p2m,
        p.m2m,
        p.up_c2e,
        s.t_down,
        p.p2l,
        p.fft_fwd,
        p.m2l,
        p.fft_inv,
        p.l2l,
        p.down_c2e,
        s.t_leaf,
        p.leaf_far,
        p.p2p,
        s.p2p_pairs as f64
    )
}

/// Time per evaluation against measured relative L2 error, one series per N (log-log), SVG
/// (drawn with [`lamina::io::plot`]); the direct sum's time per N is a dashed line of the same colour.
fn write_plot(path: &std::path::Path, rows: &[Row], kernel: &str) -> Result<()> {
    use lamina::io::plot::{Plot, Series};
    let pts: Vec<&Row> = rows.iter().filter(|r| r.imp == "lamina_fmm" && r.l2 > 0.0).collect();
    if pts.is_empty() {
        return Ok(());
    }
    let mut plot = Plot::new(
        format!("lamina FMM ({kernel}, unit-disc points): time per evaluation vs measured error"),
        "relative L2 error vs direct sum",
        "time per evaluation (s)",
    );
    plot.log_x = true;
    plot.log_y = true;
    let (e_lo, e_hi) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), r| (a.min(r.l2), b.max(r.l2)));
    let mut ns: Vec<usize> = pts.iter().map(|r| r.n).collect();
    ns.sort();
    ns.dedup();
    for n in &ns {
        let label = format!("N = {n}");
        let mut series: Vec<&&Row> = pts.iter().filter(|r| r.n == *n).collect();
        series.sort_by(|a, b| b.l2.total_cmp(&a.l2));
        plot.series.push(Series {
            label: label.clone(),
            points: series.iter().map(|r| (r.l2, r.t_eval)).collect(),
            dashed: false,
            markers: true,
        });
        if let Some(d) = rows.iter().find(|r| r.imp == "direct" && r.n == *n) {
            plot.series.push(Series {
                label,
                points: vec![(e_lo, d.t_eval), (e_hi, d.t_eval)],
                dashed: true,
                markers: false,
            });
        }
    }
    plot.series.push(Series { label: "direct sum (dashed)".into(), points: vec![], dashed: true, markers: false });
    plot.write_svg(path).with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(n: usize, t_fmm: f64, t_direct: f64, direct_only: bool) -> Timing {
        Timing { n, t_fmm, t_direct, direct_only }
    }

    /// Issue 24 item 16: at N = 1000 the FMM's tree is one leaf (the direct sum, "faster" by
    /// noise); the crossover is where it stays faster with a far field, printed as a number.
    #[test]
    fn crossover_ignores_direct_only_sizes_and_needs_the_fmm_to_stay_faster() {
        let ts = [
            t(1000, 0.0013, 0.0014, true),
            t(3000, 0.020, 0.012, false),
            t(10000, 0.060, 0.130, false),
            t(30000, 0.25, 1.17, false),
        ];
        let c = crossover(&ts);
        assert_eq!(c.first_n_faster, Some(10000));
        assert_eq!(c.last_n_slower, Some(3000));
        let x = c.interpolated.unwrap();
        assert!(x > 3000.0 && x < 10000.0, "{x}");
        // ratio 5/3 at 3000 and 6/13 at 10000, log-log: exact value
        let (r0, r1) = ((0.020f64 / 0.012).ln(), (0.060f64 / 0.130).ln());
        let want = (3000f64.ln() + r0 / (r0 - r1) * (10000f64.ln() - 3000f64.ln())).exp();
        assert!((x - want).abs() < 1e-9 * want, "{x} {want}");
        let text = crossover_text(&c, Some(30000));
        assert!(text.starts_with(&format!("crossover N ~ {want:.0}")), "{text}");
        // the old rule: first N where the FMM was faster (1000, the single leaf), no interpolation
        // when the first size was already "faster"
        assert_ne!(c.first_n_faster, Some(1000));

        // faster at a small size, slower again above: the crossover is the later one
        let ts = [t(3000, 0.01, 0.02, false), t(10000, 0.2, 0.1, false), t(30000, 0.3, 1.0, false)];
        let c = crossover(&ts);
        assert_eq!((c.first_n_faster, c.last_n_slower), (Some(30000), Some(10000)));

        // faster at every size with a far field: at or below the first such size
        let ts = [t(30000, 0.3, 1.0, false), t(1000, 0.001, 0.002, true), t(10000, 0.05, 0.1, false)];
        let c = crossover(&ts);
        assert_eq!(c, Crossover { first_n_faster: Some(10000), last_n_slower: None, interpolated: None });
        assert!(crossover_text(&c, Some(30000)).starts_with("crossover N <= 10000"));

        // never faster
        let ts = [t(1000, 0.01, 0.001, false), t(3000, 0.05, 0.01, false)];
        let c = crossover(&ts);
        assert_eq!(c.first_n_faster, None);
        assert!(crossover_text(&c, Some(3000)).starts_with("no crossover up to N = 3000"));
        // nothing but direct-only sizes
        let c = crossover(&[t(1000, 0.001, 0.002, true)]);
        assert_eq!(c, Crossover { first_n_faster: None, last_n_slower: None, interpolated: None });
        assert!(crossover_text(&c, None).starts_with("no crossover (no size"));
    }
}
