//! The KIFMM passes for one kernel type: P2M, M2M (upward); M2L, P2L, L2L (downward, into the
//! downward check potential, then one check-to-equivalent solve per box); L2P, M2P, P2P (leaves).
//!
//! Every translation is a kernel evaluation between point sets (equivalent densities are just
//! sources), done by the kernels crate's vectorized `Kernel::accumulate`, followed by a dense
//! check-to-equivalent matrix-vector product. The near field (P2P, U list) uses the full kernel;
//! everything else the kernel's far field (`Kernel::far_kernel`: Oseen for the regularized
//! Stokeslet). Each box's sums run serially in a fixed order; threads only split boxes, so results
//! do not depend on the thread count.

use crate::ops::{box_surface, c2e_for, unit_surface, C2E, R_INNER, R_OUTER};
use crate::tree::{Tree, TreeParams};
use crate::Stats;
use lamina_kernels::{Kernel, Sources, SourcesBuf, Vec3};
use rayon::prelude::*;
use std::sync::Arc;
use std::time::Instant;

/// Equivalent densities of all boxes: positions fixed by the tree, densities per evaluation.
#[derive(Default)]
struct EqSet {
    buf: SourcesBuf,
    has: Vec<bool>,
}

impl EqSet {
    fn init(&mut self, tree: &Tree, unit: &[Vec3], r: f64) {
        let n = unit.len();
        let nb = tree.nodes.len();
        let b = &mut self.buf;
        for v in [&mut b.x, &mut b.y, &mut b.z, &mut b.fx, &mut b.fy, &mut b.fz] {
            v.clear();
            v.resize(nb * n, 0.0);
        }
        let mut pts = Vec::new();
        for (i, node) in tree.nodes.iter().enumerate() {
            box_surface(unit, &node.center, r, node.half, &mut pts);
            for (j, p) in pts.iter().enumerate() {
                b.x[i * n + j] = p[0];
                b.y[i * n + j] = p[1];
                b.z[i * n + j] = p[2];
            }
        }
        self.has = vec![false; nb];
    }
    fn slice(&self, b: usize, n: usize) -> Sources<'_> {
        self.buf.view().slice(b * n..(b + 1) * n)
    }
    fn store(&mut self, results: Vec<(usize, Vec<f64>)>, n: usize) {
        for (b, d) in results {
            for j in 0..n {
                self.buf.fx[b * n + j] = d[3 * j];
                self.buf.fy[b * n + j] = d[3 * j + 1];
                self.buf.fz[b * n + j] = d[3 * j + 2];
            }
            self.has[b] = true;
        }
    }
}

pub struct Engine<K: Kernel> {
    pub kernel: K,
    far: K::Far,
    pub p: usize,
    pub params: TreeParams,
    unit: Vec<Vec3>,
    tree: Option<Tree>,
    same_points: bool,
    /// (operators, output scale) per level
    c2e: Vec<(Arc<C2E>, f64)>,
    up: EqSet,
    dn: EqSet,
    src: SourcesBuf,
    tgt: Vec<Vec3>,
}

impl<K: Kernel> Engine<K> {
    pub fn new(kernel: K, p: usize, params: TreeParams) -> Self {
        let far = kernel.far_kernel();
        Engine {
            kernel,
            far,
            p,
            params,
            unit: unit_surface(p),
            tree: None,
            same_points: false,
            c2e: Vec::new(),
            up: EqSet::default(),
            dn: EqSet::default(),
            src: SourcesBuf::default(),
            tgt: Vec::new(),
        }
    }

    pub fn tree(&self) -> Option<&Tree> {
        self.tree.as_ref()
    }

    /// Drop the cached tree (the next evaluation builds a fresh one).
    pub fn reset(&mut self) {
        self.tree = None;
    }

    /// `out[t] = sum_s G(targets[t] - sources[s]) forces[s]`; `targets` may be `sources` itself.
    pub fn evaluate(&mut self, sources: &[Vec3], forces: &[Vec3], targets: &[Vec3], out: &mut [Vec3]) -> Stats {
        let t0 = Instant::now();
        let same = std::ptr::eq(sources, targets);
        let reuse = match &self.tree {
            Some(t) => self.same_points == same && t.still_fits(sources, targets),
            None => false,
        };
        if !reuse {
            let tree = Tree::build(sources, if same { sources } else { targets }, self.params);
            self.c2e = (0..tree.depth())
                .map(|l| {
                    let h = 0.5 * tree.side / (1u64 << l) as f64;
                    c2e_for(&self.far, self.p, h)
                })
                .collect();
            self.up.init(&tree, &self.unit, R_INNER);
            self.dn.init(&tree, &self.unit, R_OUTER);
            self.tree = Some(tree);
            self.same_points = same;
        }
        let tree = self.tree.as_ref().unwrap();
        // sorted sources (SoA) and targets
        let s = &mut self.src;
        for v in [&mut s.x, &mut s.y, &mut s.z, &mut s.fx, &mut s.fy, &mut s.fz] {
            v.clear();
        }
        for &i in &tree.src_perm {
            let (p, f) = (sources[i], forces[i]);
            s.x.push(p[0]);
            s.y.push(p[1]);
            s.z.push(p[2]);
            s.fx.push(f[0]);
            s.fy.push(f[1]);
            s.fz.push(f[2]);
        }
        self.tgt.clear();
        self.tgt.extend(tree.tgt_perm.iter().map(|&i| targets[i]));
        let t_tree = t0.elapsed().as_secs_f64();

        let n = self.unit.len();
        let nl = tree.depth();
        let far = &self.far;
        let unit = &self.unit;
        let srcv = self.src.view();
        self.up.has.iter_mut().for_each(|h| *h = false);
        self.dn.has.iter_mut().for_each(|h| *h = false);

        // ---- upward pass: P2M at leaves, M2M at internal boxes, deepest level first (levels >= 2)
        let t1 = Instant::now();
        for l in (2..nl).rev() {
            let (ops, scale) = (&self.c2e[l].0, self.c2e[l].1);
            let up = &self.up;
            let res: Vec<(usize, Vec<f64>)> = tree
                .level_range(l)
                .into_par_iter()
                .filter(|&b| tree.nodes[b].nsrc() > 0)
                .map_init(
                    || (Vec::new(), Vec::new()),
                    |(pts, chk): &mut (Vec<Vec3>, Vec<Vec3>), b| {
                        let node = &tree.nodes[b];
                        box_surface(unit, &node.center, R_OUTER, node.half, pts);
                        chk.clear();
                        chk.resize(n, [0.0; 3]);
                        if node.leaf {
                            far.accumulate(pts, srcv.slice(node.src.clone()), chk);
                        } else {
                            for c in node.child_iter() {
                                if up.has[c] {
                                    far.accumulate(pts, up.slice(c, n), chk);
                                }
                            }
                        }
                        let mut eq = vec![0.0; 3 * n];
                        ops.up.matvec(chk.as_flattened(), scale, &mut eq);
                        (b, eq)
                    },
                )
                .collect();
            self.up.store(res, n);
        }
        let t_up = t1.elapsed().as_secs_f64();

        // ---- downward pass: L2L + M2L (V) + P2L (X) into the check potential, then solve
        let t2 = Instant::now();
        let mut m2l = 0usize;
        for l in 2..nl {
            let (ops, scale) = (&self.c2e[l].0, self.c2e[l].1);
            let (up, dn) = (&self.up, &self.dn);
            let res: Vec<(usize, Vec<f64>)> = tree
                .level_range(l)
                .into_par_iter()
                .filter(|&b| tree.nodes[b].ntgt() > 0)
                .filter_map(|b| {
                    let node = &tree.nodes[b];
                    let mut pts = Vec::new();
                    box_surface(unit, &node.center, R_INNER, node.half, &mut pts);
                    let mut chk = vec![[0.0; 3]; n];
                    let mut any = false;
                    let pa = node.parent as usize;
                    if dn.has[pa] {
                        far.accumulate(&pts, dn.slice(pa, n), &mut chk);
                        any = true;
                    }
                    for &v in &tree.lists.v[b] {
                        if up.has[v as usize] {
                            far.accumulate(&pts, up.slice(v as usize, n), &mut chk);
                            any = true;
                        }
                    }
                    for &a in &tree.lists.x[b] {
                        let an = &tree.nodes[a as usize];
                        if an.nsrc() > 0 {
                            far.accumulate(&pts, srcv.slice(an.src.clone()), &mut chk);
                            any = true;
                        }
                    }
                    if !any {
                        return None;
                    }
                    let mut eq = vec![0.0; 3 * n];
                    ops.down.matvec(chk.as_flattened(), scale, &mut eq);
                    Some((b, eq))
                })
                .collect();
            m2l += tree.level_range(l).map(|b| tree.lists.v[b].len()).sum::<usize>();
            self.dn.store(res, n);
        }
        let t_down = t2.elapsed().as_secs_f64();

        // ---- leaves: L2P + M2P (W) + P2P (U)
        let t3 = Instant::now();
        let kernel = &self.kernel;
        let (up, dn) = (&self.up, &self.dn);
        let tgt = &self.tgt;
        let leaves: Vec<usize> = (0..tree.nodes.len()).filter(|&b| tree.nodes[b].leaf && tree.nodes[b].ntgt() > 0).collect();
        let res: Vec<(usize, Vec<Vec3>, usize)> = leaves
            .par_iter()
            .map(|&b| {
                let node = &tree.nodes[b];
                let tg = &tgt[node.tgt.clone()];
                let mut o = vec![[0.0; 3]; tg.len()];
                if dn.has[b] {
                    far.accumulate(tg, dn.slice(b, n), &mut o);
                }
                for &w in &tree.lists.w[b] {
                    if up.has[w as usize] {
                        far.accumulate(tg, up.slice(w as usize, n), &mut o);
                    }
                }
                let mut pairs = 0;
                for &u in &tree.lists.u[b] {
                    let un = &tree.nodes[u as usize];
                    if un.nsrc() > 0 {
                        kernel.accumulate(tg, srcv.slice(un.src.clone()), &mut o);
                        pairs += un.nsrc() * tg.len();
                    }
                }
                (b, o, pairs)
            })
            .collect();
        let mut p2p_pairs = 0;
        for (b, o, pairs) in res {
            let node = &tree.nodes[b];
            for (k, v) in o.into_iter().enumerate() {
                out[tree.tgt_perm[node.tgt.start + k]] = v;
            }
            p2p_pairs += pairs;
        }
        let t_leaf = t3.elapsed().as_secs_f64();
        Stats {
            n_sources: sources.len(),
            n_targets: targets.len(),
            order: self.p,
            leaf_size: self.params.leaf_size,
            levels: nl,
            boxes: tree.nodes.len(),
            leaves: leaves.len(),
            m2l_pairs: m2l,
            p2p_pairs,
            tree_reused: reuse,
            t_setup: t_tree,
            t_up,
            t_down,
            t_leaf,
            t_total: t0.elapsed().as_secs_f64(),
        }
    }
}
