//! The passes' cheaper operators against the ones they replace: the pruned M2L transforms
//! against the full 3-D transforms (bit for bit), and the axis-permutation blocks of octant 0's
//! M2M and L2L kernel matrices against the dense matrices (to round-off).

use lamina_fmm::fftm2l::FftPlan;
use lamina_fmm::ops::{axis_basis, l2l_kernel_matrix, m2m_kernel_matrix, unit_surface, AxisBlocked, SparseCol};
use lamina_kernels::Oseen;

/// Deterministic numbers in [-1, 1).
fn lcg(state: &mut u64) -> f64 {
    *state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    (*state >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

/// The pruned forward and inverse transforms against the full ones (`FftPlan::fft3` on every
/// line): equal value for value (`==`, so a zero's sign may differ), for even and odd orders and
/// through reused scratch; a wrong line index fails it.
#[test]
fn pruned_transforms_equal_the_full_ones() {
    let mut seed = 5u64;
    for p in [2, 3, 6, 9] {
        let plan = FftPlan::new(p);
        let n = plan.grid_of_surface.len();
        let q: Vec<f64> = (0..3 * n).map(|_| lcg(&mut seed)).collect();
        let (mut a, mut b) = (vec![1.0; plan.spec_len()], vec![0.0; plan.spec_len()]);
        let (mut work, mut line) = (Vec::new(), Vec::new());
        let (mut w2, mut l2) = (Vec::new(), Vec::new());
        plan.forward_density(&q, &mut a, &mut work, &mut line);
        plan.forward_density_full(&q, &mut b, &mut w2, &mut l2);
        assert!(a == b, "p {p}: forward spectra differ");
        plan.forward_density(&q, &mut a, &mut work, &mut line);
        assert!(a == b, "p {p}: forward spectra differ on reuse");
        let spec: Vec<f64> = (0..plan.spec_len()).map(|_| lcg(&mut seed)).collect();
        let (mut ca, mut cb) = (vec![[0.5; 3]; n], vec![[0.5; 3]; n]);
        plan.inverse_add(&spec, 1.7, &mut ca, &mut work, &mut line);
        plan.inverse_add_full(&spec, 1.7, &mut cb, &mut w2, &mut l2);
        assert!(ca == cb, "p {p}: inverse results differ");
    }
}

/// The axis-permutation blocks of octant 0's M2M and L2L kernel matrices: the basis is
/// orthonormal and complete, and the blocked product equals the dense one to round-off; a
/// matrix without the symmetry (octant 1's M2M) is not reproduced.
#[test]
fn axis_blocks_reproduce_octant_zero() {
    for p in [4, 7] {
        let n3 = 3 * unit_surface(p).len();
        let basis = axis_basis(p);
        assert_eq!(basis.iter().map(|b| b.len()).sum::<usize>(), n3, "p {p}: basis size");
        let cols: Vec<&SparseCol> = basis.iter().flatten().collect();
        let dot = |a: &SparseCol, b: &SparseCol| -> f64 {
            a.iter().map(|&(i, x)| b.iter().filter(|e| e.0 == i).map(|e| e.1 * x).sum::<f64>()).sum()
        };
        for (i, a) in cols.iter().enumerate().step_by(7) {
            for (j, b) in cols.iter().enumerate() {
                let d = dot(a, b) - if i == j { 1.0 } else { 0.0 };
                assert!(d.abs() < 1e-13, "p {p}: columns {i}, {j}: Gram entry off by {d:e}");
            }
        }
        let mut seed = 3u64;
        let x: Vec<f64> = (0..2 * n3).map(|_| lcg(&mut seed)).collect();
        let mats = [
            (true, m2m_kernel_matrix(&Oseen, p, 1.0, 0)),
            (true, l2l_kernel_matrix(&Oseen, p, 1.0, 0)),
            (false, m2m_kernel_matrix(&Oseen, p, 1.0, 1)),
        ];
        for (symmetric, m) in mats {
            let blk = AxisBlocked::new(&m, p);
            let mut y = vec![0.0; 2 * n3];
            blk.apply_batch(&x, 1.5, &mut y);
            let mut z = vec![0.0; 2 * n3];
            m.apply_batch(&x, 1.5, &mut z, false);
            let d = y.iter().zip(&z).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt();
            let zn = z.iter().map(|v| v * v).sum::<f64>().sqrt();
            if symmetric {
                assert!(d <= 1e-13 * zn, "p {p}: blocked product off by {d:e} of {zn:e}");
            } else {
                assert!(d > 1e-3 * zn, "p {p}: octant 1's matrix has no axis symmetry, yet {d:e} of {zn:e}");
            }
        }
    }
}
