//! The M2L's forward and inverse transforms, pruned (what the passes use) against the full
//! 3-D transforms, per box and order, one thread, CPU time (load-independent; each measurement long enough for
//! the scheduler's CPU clock, best of 5 rounds):
//! `cargo run --release -p lamina-fmm --example fft_cost -- [p ...]`; prints CSV
//! `p,forward_full_us,forward_pruned_us,inverse_full_us,inverse_pruned_us` (best of 5 rounds).
use lamina_fmm::fftm2l::FftPlan;

/// Nanoseconds this thread has run on a CPU (Linux schedstat); 0 elsewhere.
fn cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()))
        .unwrap_or(0)
}

fn main() {
    let ps: Vec<usize> = std::env::args().skip(1).map(|a| a.parse().expect("p")).collect();
    let ps = if ps.is_empty() { vec![6, 9, 13] } else { ps };
    println!("p,forward_full_us,forward_pruned_us,inverse_full_us,inverse_pruned_us");
    for p in ps {
        let plan = FftPlan::new(p);
        let n = plan.grid_of_surface.len();
        let q: Vec<f64> = (0..3 * n).map(|i| ((i * 7919) % 1000) as f64 / 500.0 - 1.0).collect();
        let mut spec = vec![0.0; plan.spec_len()];
        let mut chk = vec![[0.0; 3]; n];
        let (mut work, mut line) = (Vec::new(), Vec::new());
        // about 50 ms per measurement at p 13: the CPU clock of schedstat advances in scheduler ticks
        let reps = (200_000 / (p * p * p)).max(20);
        let mut best = [f64::INFINITY; 4];
        for _ in 0..5 {
            for (k, b) in best.iter_mut().enumerate() {
                let c0 = cpu_ns();
                for _ in 0..reps {
                    match k {
                        0 => plan.forward_density_full(&q, &mut spec, &mut work, &mut line),
                        1 => plan.forward_density(&q, &mut spec, &mut work, &mut line),
                        2 => plan.inverse_add_full(&spec, 1e-3, &mut chk, &mut work, &mut line),
                        _ => plan.inverse_add(&spec, 1e-3, &mut chk, &mut work, &mut line),
                    }
                }
                *b = b.min((cpu_ns() - c0) as f64 * 1e-3 / reps as f64);
            }
        }
        println!("{p},{:.1},{:.1},{:.1},{:.1}", best[0], best[1], best[2], best[3]);
        let _ = chk[0];
    }
}
