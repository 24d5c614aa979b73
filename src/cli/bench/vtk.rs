//! `lamina bench vtk`: the size and write time of one frame (every field of a simulation
//! frame, [`lamina::io::folder::write_frame`]) in the `zlib` and `ascii` encodings, on discs of
//! the given resolutions, deformed out of plane (a stretch and a bump, so every field is
//! non-trivial). The time is the median of `--repeat` writes of the whole frame (fields, encoding,
//! the file written and renamed into place), as wall time `write_s` and as the process's CPU time
//! `cpu_s` (user + system, all threads: less disturbed by other load on a shared machine).
//! Writes a CSV: `encoding,nodes,triangles,bytes,write_s,cpu_s`.

use anyhow::{bail, Context, Result};
use lamina::io::vtk::VtkFormat;
use lamina::model::flow::{Flow, FlowKind};
use lamina::model::material::Law;
use lamina::model::mesh::{Mesh, Shape};
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `lamina bench vtk`.
#[derive(clap::Args, Debug)]
pub struct VtkArgs {
    /// Disc resolutions (rings; comma separated): 20 is the paper's mesh (841 nodes), 224 about 1e5 nodes.
    #[arg(long, value_delimiter = ',', default_value = "20,224")]
    pub resolutions: Vec<usize>,
    /// Timed writes per case (median kept).
    #[arg(long, default_value_t = 5)]
    pub repeat: usize,
    /// Output CSV.
    #[arg(short = 'o', long, default_value = "runs/bench-vtk.csv")]
    pub out: PathBuf,
    /// Threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

/// CPU time of this process so far (user + system, seconds); 0 where unknown.
fn cpu_seconds() -> f64 {
    #[cfg(unix)]
    {
        let mut u = std::mem::MaybeUninit::<libc::rusage>::zeroed();
        // SAFETY: getrusage writes the struct it is given; RUSAGE_SELF is always valid
        if unsafe { libc::getrusage(libc::RUSAGE_SELF, u.as_mut_ptr()) } == 0 {
            // SAFETY: initialized by the successful call above
            let u = unsafe { u.assume_init() };
            let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
            return tv(u.ru_utime) + tv(u.ru_stime);
        }
    }
    0.0
}

/// Run the benchmark.
pub fn main(a: VtkArgs) -> Result<()> {
    if a.resolutions.is_empty() || a.resolutions.contains(&0) {
        bail!("--resolutions: give positive resolutions, e.g. 20,224");
    }
    if a.repeat == 0 {
        bail!("--repeat must be at least 1");
    }
    super::super::init_threads(a.threads)?;
    let dir = std::env::temp_dir().join(format!("lamina-bench-vtk-{}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    if let Some(p) = a.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(p).with_context(|| format!("creating {}", p.display()))?;
    }
    let mut csv = String::from("encoding,nodes,triangles,bytes,write_s,cpu_s\n");
    println!("# {}; {} threads", lamina::provenance::cpu_model(), rayon::current_num_threads());
    println!("{:>8} {:>8} {:>7} {:>12} {:>10} {:>10}", "encoding", "nodes", "tris", "bytes", "write_s", "cpu_s");
    for &r in &a.resolutions {
        let mesh = Mesh::generate(Shape::Disc, r)?;
        let x: Vec<[f64; 3]> = mesh
            .nodes
            .iter()
            .map(|p| [1.3 * p[0], p[1] / 1.3, 0.2 * (1.0 - p[0] * p[0] - p[1] * p[1]) * (3.0 * p[0]).cos()])
            .collect();
        let kernel = lamina_kernels::KernelSpec::Regularized { kappa: 2.1842 / mesh.l_min() };
        let mobility = lamina::model::mobility::build_mobility(kernel, lamina::model::mobility::Backend::Direct, 1e-6)?;
        let flow = Flow::new(FlowKind::Planar, 1.0);
        let mut sys = lamina::model::system::System::new(&mesh, Law::NeoHookean, 2.6e-3, flow, mobility, 0.2)?;
        sys.compute_forces(&x)?;
        // the imposed flow as the velocity field (a direct sum at 1e5 nodes would dominate the run)
        let mut v = vec![[0.0; 3]; x.len()];
        flow.add_velocity(&x, &mut v);
        for fmt in [VtkFormat::Zlib, VtkFormat::Ascii] {
            let path = dir.join(format!("frame-{r}-{fmt}.vtp"));
            let mut times = Vec::with_capacity(a.repeat);
            let mut cpu = Vec::with_capacity(a.repeat);
            for _ in 0..a.repeat {
                let (t, c) = (Instant::now(), cpu_seconds());
                lamina::io::folder::write_frame(&path, &sys, &x, &v, fmt, &[("TimeValue", 1.0)])?;
                times.push(t.elapsed().as_secs_f64());
                cpu.push(cpu_seconds() - c);
            }
            times.sort_by(f64::total_cmp);
            cpu.sort_by(f64::total_cmp);
            let c = cpu[cpu.len() / 2];
            let bytes = std::fs::metadata(&path).with_context(|| format!("{}", path.display()))?.len();
            let t = times[times.len() / 2];
            println!(
                "{:>8} {:>8} {:>7} {:>12} {:>10.4} {:>10.4}",
                fmt.to_string(),
                x.len(),
                mesh.tris.len(),
                bytes,
                t,
                c
            );
            csv.push_str(&format!(
                "{fmt},{},{},{bytes},{},{}\n",
                x.len(),
                mesh.tris.len(),
                lamina::io::csv::num(t),
                lamina::io::csv::num(c)
            ));
        }
    }
    std::fs::remove_dir_all(&dir).ok();
    std::fs::File::create(&a.out)
        .and_then(|mut f| f.write_all(csv.as_bytes()))
        .with_context(|| format!("writing {}", a.out.display()))?;
    println!("written {}", a.out.display());
    Ok(())
}
