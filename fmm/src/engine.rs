//! The KIFMM passes for one kernel type, level by level:
//!
//! * upward (deepest level first): the check potential of every box, P2M at leaves (sources
//!   evaluated on the check surface) and M2M at internal boxes (the children's equivalent
//!   densities through octant 0's kernel matrix and its mirrors, [`crate::ops::Translations`],
//!   for a homogeneous far kernel, else by kernel evaluation, see `stored_translations`), then
//!   the check-to-equivalent pseudo-inverse;
//! * downward (coarsest first): M2L (V list, FFT Hadamard products, targets in groups of
//!   `M2L_GROUP` and frequencies in runs, see [`crate::fftm2l`]; the sources' spectra are made
//!   when a group first needs them and dropped after its last, see `Engine::m2l_level`), P2L (X list, kernel
//!   evaluations) and L2L from the parent (kernel matrix or kernel evaluation, like M2M) into the
//!   downward check potential, then its check-to-equivalent;
//! * leaves: L2P and M2P (W list) by kernel evaluation, P2P (U list) with the full kernel, each
//!   pair of neighbouring leaves evaluated once for both when sources are the targets.
//!
//! All dense operators are applied to a whole level at once as blocked matrix products in fixed
//! chunks ([`crate::ops::Pinv::apply_batch`], [`crate::ops::Dense::apply_batch`]). Kernel
//! evaluations use the kernels crate's vectorized `Kernel::accumulate`; the near field (P2P) uses
//! the full kernel, everything else the kernel's far field (`Kernel::far_kernel`: Oseen for the
//! regularized Stokeslet). Every sum runs serially in a fixed order and threads only split boxes,
//! frequency runs or fixed chunks, so results do not depend on the thread count (tested bitwise).

use crate::cache::{DiskCache, OpKind};
use crate::fftm2l::{build_tables, derive_tables, hadamard_run, representatives, tv_index, FftPlan, FREQ};
use crate::ops::{
    box_surface, c2e_for, disk_key, mirror_apply, translations_for, unit_surface, AxisBlocked, Dense, SetupStats,
    Translations, C2E, R_INNER, R_OUTER,
};
use crate::tree::{Tree, TreeParams};
use crate::{FmmError, Phases, Stats};
use lamina_kernels::Scaling;
use lamina_kernels::{Kernel, Sources, SourcesBuf, Vec3};
use rayon::prelude::*;
use std::collections::HashMap;
use std::sync::Arc;
use std::time::Instant;

/// Equivalent densities of all boxes: positions fixed by the tree, densities per evaluation.
#[derive(Default)]
struct EqSet {
    buf: SourcesBuf,
    /// The same densities point-major (`3 n` per box), the operand of the blocked translations.
    dens: Vec<f64>,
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
        self.dens = vec![0.0; nb * 3 * n];
    }
    fn slice(&self, b: usize, n: usize) -> Sources<'_> {
        self.buf.view().slice(b * n..(b + 1) * n)
    }
    /// Densities `eq` (`3 n` per box, point-major) of the boxes `bs`.
    fn store(&mut self, bs: &[usize], eq: &[f64], n: usize) {
        for (i, &b) in bs.iter().enumerate() {
            let d = &eq[i * 3 * n..(i + 1) * 3 * n];
            self.dens[b * 3 * n..(b + 1) * 3 * n].copy_from_slice(d);
            for j in 0..n {
                self.buf.fx[b * n + j] = d[3 * j];
                self.buf.fy[b * n + j] = d[3 * j + 1];
                self.buf.fz[b * n + j] = d[3 * j + 2];
            }
            self.has[b] = true;
        }
    }
}

/// A level's translations through octant 0's kernel matrix `k0` ([`Translations`], applied in
/// its axis-permutation blocks, [`AxisBlocked`]):
/// `chk[i] += s P_o k0 P_o dens[src]` for every `(i, o, src)` in `cols` (fields of `3n` reals;
/// `P_o` the mirror of octant `o`, [`mirror_apply`]), as one blocked product; the sums into `chk`
/// run in `cols`' order, so the result does not depend on the thread count.
fn translate_add(
    tr: &Translations,
    k0: &AxisBlocked,
    dense: Option<&Dense>,
    cols: &[(usize, usize, usize)],
    dens: &[f64],
    s: f64,
    chk: &mut [f64],
) {
    let len = k0.n3;
    let mut x = vec![0.0; cols.len() * len];
    x.par_chunks_mut(len)
        .zip(cols)
        .for_each(|(xj, &(_, o, c))| mirror_apply(&dens[c * len..(c + 1) * len], &tr.perms[o], o, xj));
    let mut y = vec![0.0; x.len()];
    match dense {
        Some(d) => d.apply_batch(&x, s, &mut y, false),
        None => k0.apply_batch(&x, s, &mut y),
    }
    let mut z = vec![0.0; len];
    for (j, &(i, o, _)) in cols.iter().enumerate() {
        mirror_apply(&y[j * len..(j + 1) * len], &tr.perms[o], o, &mut z);
        chk[i * len..(i + 1) * len].iter_mut().zip(&z).for_each(|(e, v)| *e += v);
    }
}

/// One leaf's results: far field (target order), own P2P sums and the shares of higher-numbered
/// neighbours from mutual P2P (source order), P2P pair count.
struct LeafOut {
    b: usize,
    far: Vec<Vec3>,
    own: Vec<Vec3>,
    shares: Vec<(usize, Vec<Vec3>)>,
    pairs: usize,
    /// Thread time of the far field (L2P, M2P) and of the P2P, seconds.
    t_far: f64,
    t_p2p: f64,
}

/// Smallest leaf (points, of the smaller of the two) whose P2P with a neighbour runs two-way.
/// Measured on whole evaluations (`validation/fmm/p2p_scan.csv`, 1e5 disc points, loaded
/// machine; leaf-pass speed-up of two-way over one-way): leaves of 54 points on average 0.75x
/// and 0.88x (two runs), 126 points 1.21x and 1.00x, 212 points 1.15x and 1.16x, 463 points 1.39x
/// and 1.24x. Between two leaves of 54 points the two-way path's per-call work outweighs the
/// kernel evaluations it saves.
const TWO_WAY_MIN: usize = 128;

/// Points per block of a leaf's P2P with itself ([`self_two_way`]): blocks against themselves
/// one-way, pairs of blocks two-way. The two-way loop's own block of its second set
/// (`lamina_kernels` `MUTUAL_BLOCK`) has the same size.
const SELF_BLOCK: usize = 128;

/// A leaf's P2P with itself, `q[i] += sum_j G(a_i - a_j) f_j`, from one kernel evaluation per
/// pair where it pays: the leaf in blocks of [`SELF_BLOCK`] points; each block with itself by the
/// one-way sum, each pair of blocks `(i < j)` by [`Kernel::accumulate_mutual`], in a fixed order
/// (block `i`, then its pairs with `j = i + 1, ...`), so the result depends on the inputs only.
fn self_two_way<K: Kernel>(k: &K, pa: &[Vec3], sa: Sources<'_>, q: &mut [Vec3]) {
    let n = pa.len();
    let nb = n.div_ceil(SELF_BLOCK);
    let range = |i: usize| i * SELF_BLOCK..((i + 1) * SELF_BLOCK).min(n);
    for i in 0..nb {
        let ri = range(i);
        k.accumulate(&pa[ri.clone()], sa.slice(ri.clone()), &mut q[ri.clone()]);
        for j in i + 1..nb {
            let rj = range(j);
            let (lo, hi) = q.split_at_mut(rj.start);
            k.accumulate_mutual(sa.slice(ri.clone()), sa.slice(rj.clone()), &mut lo[ri.clone()], &mut hi[..rj.len()]);
        }
    }
}

/// Whether M2M and L2L go through stored kernel matrices ([`Translations`]: a homogeneous far
/// kernel, one pair for every level and octant), or run by kernel evaluation (a kernel with a
/// length scale: children's equivalent densities evaluated on the parent's check surface, the
/// parent's on the children's, as in Ying, Biros & Zorin 2004; a set per box size would be 2
/// matrices of 54 MB per level at p 13). Either way the box's check-to-equivalent product follows.
/// By evaluation M2M and L2L cost `n^2` kernel pairs per child per evaluation (`n = 6 (p - 1)^2 +
/// 2`): measured at 1e5 disc points and p 9, about 1.5x the time of the upward and downward
/// passes with stored matrices (2026-12-17, three runs each, loaded machine).
fn stored_translations<K: Kernel>(far: &K) -> bool {
    matches!(far.scaling(), Scaling::Homogeneous { .. })
}

/// Target boxes per M2L group (fixed: results do not depend on the thread count).
const M2L_GROUP: usize = 32;

/// While frozen ([`Engine::set_frozen`]), how far a point may lie outside its leaf box, in units
/// of the leaf's half-width. The upward equivalent surface sits at 1.05 half-widths, so a source
/// up to 0.05 outside is still enclosed by it; 0.02 keeps a margin. A finite-difference step
/// moves points by far less.
pub const FROZEN_SLACK: f64 = 0.02;

/// The V-list transfer vectors (offsets in `[-3, 3]^3` outside `[-1, 1]^3`): 316 of 343.
fn all_transfer_vectors() -> Vec<usize> {
    (0..343usize).filter(|&i| [i / 49, (i / 7) % 7, i % 7].iter().any(|&v| v.abs_diff(3) > 1)).collect()
}

pub struct Engine<K: Kernel> {
    pub kernel: K,
    far: K::Far,
    pub p: usize,
    pub params: TreeParams,
    unit: Vec<Vec3>,
    tree: Option<Tree>,
    same_points: bool,
    /// (operators, output scale) per level; levels 0 and 1 have no far field and none
    c2e: Vec<Option<(Arc<C2E>, f64)>>,
    /// parent-child translation matrices; `None` when M2M and L2L run by kernel evaluation
    /// ([`stored_translations`])
    trans: Option<Arc<Translations>>,
    up: EqSet,
    dn: EqSet,
    src: SourcesBuf,
    tgt: Vec<Vec3>,
    src_orig: SourcesBuf,
    tgt_orig: Vec<Vec3>,
    shift: Vec3,
    plan: FftPlan,
    /// M2L kernel tables: key 0 for a homogeneous far kernel (unit box), else the box half-width
    /// bits; 343 slots indexed by [`tv_index`].
    tables: HashMap<u64, Vec<Option<Vec<f64>>>>,
    /// Operator sets are also kept here, when given.
    disk: Option<DiskCache>,
    /// Keep the tree whatever the points do (up to [`FROZEN_SLACK`]).
    frozen: bool,
    /// Sources = targets: P2P from one kernel evaluation per pair (default); else one-way sums.
    two_way: bool,
}

impl<K: Kernel> Engine<K> {
    pub fn new(kernel: K, p: usize, params: TreeParams, disk: Option<DiskCache>) -> Self {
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
            trans: None,
            up: EqSet::default(),
            dn: EqSet::default(),
            src: SourcesBuf::default(),
            tgt: Vec::new(),
            src_orig: SourcesBuf::default(),
            tgt_orig: Vec::new(),
            shift: [0.0; 3],
            plan: FftPlan::new(p),
            tables: HashMap::new(),
            disk,
            frozen: false,
            two_way: true,
        }
    }

    /// Freeze the tree: while frozen, evaluations keep the current tree, leaf assignment and
    /// operators even when points left their leaf boxes (by at most [`FROZEN_SLACK`] leaf
    /// half-widths; beyond that, and for another point count, an error). So the FMM is one fixed
    /// linear map of smooth kernel evaluations, and `(M(x + eps v) F - M(x) F) / eps` is a smooth
    /// difference quotient. Unfreezing lets the next evaluation rebuild as usual.
    pub fn set_frozen(&mut self, frozen: bool) {
        self.frozen = frozen;
    }

    pub fn tree(&self) -> Option<&Tree> {
        self.tree.as_ref()
    }

    /// Sources = targets: evaluate each P2P pair once for both points (default, `true`) or run
    /// one-way sums per leaf (`false`, the reference the two-way pass is measured and tested
    /// against). Both are deterministic; they differ by round-off.
    pub fn set_p2p_two_way(&mut self, on: bool) {
        self.two_way = on;
    }

    /// Drop the cached tree (the next evaluation builds a fresh one).
    pub fn reset(&mut self) {
        self.tree = None;
    }

    /// Build the M2L kernel tables for every transfer vector in the current tree's V lists (with
    /// a disk cache: all 316 of a box size, loaded or built and stored; 16 evaluated, the rest
    /// derived from the cube's symmetries, [`build_tables`]).
    fn prepare_tables(&mut self, st: &mut SetupStats) {
        let t0 = Instant::now();
        let tree = self.tree.as_ref().unwrap();
        let homog = matches!(self.far.scaling(), Scaling::Homogeneous { .. });
        let (tl, disk) = (self.plan.table_len(), self.disk.as_ref());
        for l in 2..tree.depth() {
            let r = tree.level_range(l);
            if r.is_empty() {
                continue;
            }
            let hw = tree.nodes[r.start].half;
            let key = if homog { 0 } else { hw.to_bits() };
            let kh = if homog { 1.0 } else { hw };
            let fresh = !self.tables.contains_key(&key);
            let slots = self.tables.entry(key).or_insert_with(|| vec![None; 343]);
            let dk = disk_key(OpKind::M2L, &self.far, self.p, kh);
            if fresh && disk.is_some() {
                // the file holds the representatives under the cube's symmetries only
                if let Some(d) = disk_load_tables(disk, &dk, tl, st) {
                    let all = all_transfer_vectors();
                    let reps_ok = d.iter().map(|e| e.0).eq(representatives(&all));
                    match if reps_ok { derive_tables(&self.plan, &d, &all) } else { None } {
                        Some(derived) => {
                            for (i, t) in derived {
                                slots[i] = Some(t);
                            }
                            st.loaded += 1;
                            continue;
                        }
                        _ => {
                            st.notes.push(format!("{}: not the representative M2L tables; recomputed", dk.file_name()))
                        }
                    }
                }
            }
            let needed: Vec<usize> = if fresh && disk.is_some() {
                all_transfer_vectors()
            } else {
                let mut needed = vec![false; 343];
                for b in r {
                    for &v in &tree.lists.v[b] {
                        let (bn, vn) = (&tree.nodes[b], &tree.nodes[v as usize]);
                        let t = [0, 1, 2].map(|d| bn.anchor[d] as i32 - vn.anchor[d] as i32);
                        let i = tv_index(t);
                        if slots[i].is_none() {
                            needed[i] = true;
                        }
                    }
                }
                (0..343).filter(|&i| needed[i]).collect()
            };
            if needed.is_empty() {
                continue;
            }
            let built = build_tables(&self.plan, &self.far, &needed, kh, R_INNER);
            st.computed += 1;
            for (i, t) in built {
                slots[i] = Some(t);
            }
            if fresh && disk.is_some() {
                // only the representatives (16 of 316): the others are derived on load, as here
                // (a representative's table is its evaluated table, bit for bit)
                let reps = representatives(&needed);
                let mut pl = Vec::with_capacity(2 + reps.len() * (1 + tl));
                pl.push(tl as f64);
                pl.push(reps.len() as f64);
                for &i in &reps {
                    pl.push(i as f64);
                    pl.extend_from_slice(slots[i].as_ref().unwrap());
                }
                crate::ops::disk_store_pub(disk, &dk, &pl, st);
            }
        }
        st.t_m2l += t0.elapsed().as_secs_f64();
        // the tables of other box sizes (a previous tree) are kept: kernels with a length scale
        // get power-of-two root cubes (`TreeParams::pow2_side`), so a tree rebuilt after the
        // points moved usually meets the same sizes
        if !homog && self.tables.len() > 24 {
            self.tables.clear();
            self.prepare_tables(st);
        }
    }

    /// Set up for these points: reuse the tree (points still in their leaves, or frozen), else
    /// build a tree and get its operators. Returns the shifted sources and targets (targets empty
    /// when they are the sources), whether the tree was reused, and the operator statistics.
    #[allow(clippy::type_complexity)]
    fn setup(
        &mut self,
        sources: &[Vec3],
        targets: &[Vec3],
        same: bool,
    ) -> Result<(Vec<Vec3>, Vec<Vec3>, bool, SetupStats), FmmError> {
        // Work in coordinates relative to the root centre: kernels are translation invariant, and
        // surfaces far from the origin would otherwise lose digits.
        let shifted = |pts: &[Vec3], c: Vec3| -> Vec<Vec3> {
            pts.iter().map(|p| [p[0] - c[0], p[1] - c[1], p[2] - c[2]]).collect()
        };
        let mut reuse = false;
        let (mut xs, mut xt) = (Vec::new(), Vec::new());
        if let Some(t) = &self.tree {
            xs = shifted(sources, self.shift);
            xt = if same { Vec::new() } else { shifted(targets, self.shift) };
            let tg = if same { &xs } else { &xt };
            if self.frozen {
                if self.same_points != same {
                    return Err(FmmError::Frozen("the targets changed from the sources to others or back".into()));
                }
                match t.excursion(&xs, tg) {
                    None => {
                        return Err(FmmError::Frozen(format!(
                            "{} sources and {} targets, but the frozen tree holds {} and {}",
                            xs.len(),
                            tg.len(),
                            t.src_perm.len(),
                            t.tgt_perm.len()
                        )))
                    }
                    Some(e) if e > FROZEN_SLACK => {
                        return Err(FmmError::Frozen(format!(
                            "a point lies {e:.3e} leaf half-widths outside its leaf box (at most {FROZEN_SLACK} while \
                             frozen); unfreeze to rebuild"
                        )))
                    }
                    Some(_) => reuse = true,
                }
            } else {
                reuse = self.same_points == same && t.still_fits(&xs, tg);
            }
        }
        let mut st = SetupStats::default();
        if !reuse {
            let (lo, side) = crate::tree::root_cube(sources, targets);
            self.shift = [0, 1, 2].map(|d| lo[d] + 0.5 * side);
            xs = shifted(sources, self.shift);
            xt = if same { Vec::new() } else { shifted(targets, self.shift) };
            // drop the old tree first: should the operators fail, no half-updated state is kept
            self.tree = None;
            let tree = Tree::build(&xs, if same { &xs } else { &xt }, self.params);
            let disk = self.disk.as_ref();
            let hs: Vec<f64> = (0..tree.depth()).map(|l| 0.5 * tree.side / (1u64 << l) as f64).collect();
            // the passes use levels >= 2 only (no box of levels 0 and 1 is well separated from
            // another): a kernel with a length scale would pay an SVD for each of them
            self.c2e = hs
                .iter()
                .enumerate()
                .map(|(l, &h)| (l >= 2).then(|| c2e_for(&self.far, self.p, h, disk, &mut st)).transpose())
                .collect::<Result<_, _>>()?;
            self.trans =
                if stored_translations(&self.far) { Some(translations_for(&self.far, self.p, &mut st)?) } else { None };
            self.up.init(&tree, &self.unit, R_INNER);
            self.dn.init(&tree, &self.unit, R_OUTER);
            self.tree = Some(tree);
            self.same_points = same;
            self.prepare_tables(&mut st);
        }
        Ok((xs, xt, reuse, st))
    }

    /// `out[t] = sum_s G(targets[t] - sources[s]) forces[s]`; `targets` may be `sources` itself.
    pub fn evaluate(
        &mut self,
        sources: &[Vec3],
        forces: &[Vec3],
        targets: &[Vec3],
        out: &mut [Vec3],
    ) -> Result<Stats, FmmError> {
        self.evaluate_many(sources, &[forces], targets, &mut [out])
    }

    /// Several force vectors on the same points: one set-up (tree, shifted coordinates,
    /// operators), then the passes per force vector. Each result is bitwise the one a single
    /// [`Engine::evaluate`] gives. The statistics sum the passes over the force vectors.
    pub fn evaluate_many(
        &mut self,
        sources: &[Vec3],
        forces: &[&[Vec3]],
        targets: &[Vec3],
        outs: &mut [&mut [Vec3]],
    ) -> Result<Stats, FmmError> {
        let t0 = Instant::now();
        let same = std::ptr::eq(sources, targets);
        let (xs, xt, reuse, ops) = self.setup(sources, targets, same)?;
        let tree = self.tree.as_ref().unwrap();
        let (orig_sources, orig_targets) = (sources, targets);
        let targets: &[Vec3] = if same { &xs } else { &xt };
        self.tgt_orig.clear();
        self.tgt_orig.extend(tree.tgt_perm.iter().map(|&i| orig_targets[i]));
        self.tgt.clear();
        self.tgt.extend(tree.tgt_perm.iter().map(|&i| targets[i]));
        let t_setup = t0.elapsed().as_secs_f64();
        let mut stats = Stats { tree_reused: reuse, t_setup, ops, ..Default::default() };
        for (f, out) in forces.iter().zip(outs.iter_mut()) {
            let s = self.passes(orig_sources, &xs, f, out)?;
            stats.t_up += s.t_up;
            stats.t_down += s.t_down;
            stats.t_leaf += s.t_leaf;
            stats.phases.add(&s.phases);
            stats.m2l_pairs = s.m2l_pairs;
            stats.p2p_pairs = s.p2p_pairs;
            stats.levels = s.levels;
            stats.boxes = s.boxes;
            stats.leaves = s.leaves;
        }
        stats.n_sources = sources.len();
        stats.n_targets = targets.len();
        stats.order = self.p;
        stats.leaf_size = self.params.leaf_size;
        stats.t_total = t0.elapsed().as_secs_f64();
        Ok(stats)
    }

    /// The passes for one force vector on the set-up tree (`xs`: shifted sources): the upward
    /// pass ([`Engine::upward_level`], deepest level first), the downward pass
    /// ([`Engine::downward_level`], coarsest first) and the leaf pass ([`Engine::leaf_pass`]).
    fn passes(
        &mut self,
        orig_sources: &[Vec3],
        xs: &[Vec3],
        forces: &[Vec3],
        out: &mut [Vec3],
    ) -> Result<Stats, FmmError> {
        let sources = xs;
        let tree = self.tree.as_ref().unwrap();
        // P2P uses the caller's coordinates (exact differences for close pairs, whatever the
        // offset); the far field and the tree use the shifted ones.
        self.src_orig.set_permuted(orig_sources, forces, &tree.src_perm);
        // sorted sources (SoA)
        self.src.set_permuted(sources, forces, &tree.src_perm);
        let t0 = Instant::now();
        let nl = tree.depth();
        let (boxes, n_sources) = (tree.nodes.len(), sources.len());
        self.up.has.iter_mut().for_each(|h| *h = false);
        self.dn.has.iter_mut().for_each(|h| *h = false);

        // ---- upward pass: P2M at leaves, M2M at internal boxes, deepest level first (levels >= 2)
        let t1 = Instant::now();
        let mut ph = Phases::default();
        for l in (2..nl).rev() {
            self.upward_level(l, &mut ph);
        }
        let t_up = t1.elapsed().as_secs_f64();

        // ---- downward pass: L2L + M2L (V) + P2L (X) into the check potential, then one blocked
        // check-to-equivalent product per level
        let t2 = Instant::now();
        let mut m2l = 0usize;
        for l in 2..nl {
            m2l += self.downward_level(l, &mut ph);
        }
        let t_down = t2.elapsed().as_secs_f64();

        // ---- leaves: L2P + M2P (W) + P2P (U)
        let t3 = Instant::now();
        let (leaves, p2p_pairs) = self.leaf_pass(out, &mut ph);
        let t_leaf = t3.elapsed().as_secs_f64();
        // a safety net: far-field operators of absurd box sizes must fail loudly, not silently
        if let Some(index) = out.iter().position(|v| !v.iter().all(|x| x.is_finite())) {
            return Err(FmmError::NonFinite { what: "result", index });
        }
        Ok(Stats {
            n_sources,
            levels: nl,
            boxes,
            leaves,
            m2l_pairs: m2l,
            p2p_pairs,
            t_up,
            t_down,
            t_leaf,
            t_total: t0.elapsed().as_secs_f64(),
            phases: ph,
            ..Default::default()
        })
    }

    /// The upward pass at level `l`: check potentials box by box (P2M at leaves, sources on the
    /// check surface; M2M at internal boxes, their children's equivalent densities on the check
    /// surface, through the stored kernel matrix or by kernel evaluation, children in octant
    /// order), then one blocked check-to-equivalent product for the level, and the densities
    /// stored. (Their spectra for the FFT M2L are made in the downward pass, [`Engine::m2l_level`].)
    fn upward_level(&mut self, l: usize, ph: &mut Phases) {
        let tree = self.tree.as_ref().unwrap();
        let n = self.unit.len();
        let (far, unit) = (&self.far, &self.unit);
        let srcv = self.src.view();
        let (ops, scale) = self.c2e[l].as_ref().map(|(o, s)| (o, *s)).expect("operators for levels >= 2");
        let up = &self.up;
        let bs: Vec<usize> = tree.level_range(l).filter(|&b| tree.nodes[b].nsrc() > 0).collect();
        let mut eq = vec![0.0; bs.len() * 3 * n];
        let trans = self.trans.as_deref();
        if !bs.is_empty() {
            let t = Instant::now();
            let mut chk = vec![[0.0; 3]; bs.len() * n];
            chk.par_chunks_mut(n).zip(&bs).for_each_init(Vec::new, |pts, (chk, &b)| {
                let node = &tree.nodes[b];
                box_surface(unit, &node.center, R_OUTER, node.half, pts);
                if node.leaf {
                    far.accumulate(pts, srcv.slice(node.src.clone()), chk);
                } else if trans.is_none() {
                    for &c in node.children.iter().filter(|&&c| c != u32::MAX && up.has[c as usize]) {
                        far.accumulate(pts, up.slice(c as usize, n), chk);
                    }
                }
            });
            ph.p2m += t.elapsed().as_secs_f64();
            let t = Instant::now();
            if let (Some(tr), Scaling::Homogeneous { degree }) = (trans, far.scaling()) {
                let cols: Vec<(usize, usize, usize)> = (0..bs.len())
                    .filter(|&i| !tree.nodes[bs[i]].leaf)
                    .flat_map(|i| {
                        let node = &tree.nodes[bs[i]];
                        (0..8).filter_map(move |o| {
                            let c = node.children[o];
                            (c != u32::MAX && up.has[c as usize]).then_some((i, o, c as usize))
                        })
                    })
                    .collect();
                let hp = tree.nodes[tree.level_start[l]].half;
                translate_add(
                    tr,
                    &tr.m2m0,
                    tr.dense.as_ref().map(|d| &d.0),
                    &cols,
                    &up.dens,
                    hp.powi(degree),
                    chk.as_flattened_mut(),
                );
            }
            ph.m2m += t.elapsed().as_secs_f64();
            let t = Instant::now();
            ops.up.apply_batch(chk.as_flattened(), scale, &mut eq);
            ph.up_c2e += t.elapsed().as_secs_f64();
        }
        self.up.store(&bs, &eq, n);
    }

    /// The downward pass at level `l`: P2L (X list) by kernel evaluation, M2L (V list) by FFT
    /// ([`Engine::m2l_level`]) and L2L from the parent (stored kernel matrix, or by kernel
    /// evaluation) into the downward check potentials, then one blocked check-to-equivalent
    /// product for the boxes that have one, whose densities are stored. Returns the level's
    /// V-list pair count.
    fn downward_level(&mut self, l: usize, ph: &mut Phases) -> usize {
        let tree = self.tree.as_ref().unwrap();
        let n = self.unit.len();
        let (far, unit) = (&self.far, &self.unit);
        let srcv = self.src.view();
        let (ops, scale) = self.c2e[l].as_ref().map(|(o, s)| (o, *s)).expect("operators for levels >= 2");
        let dn = &self.dn;
        let hw = tree.nodes[tree.level_start[l]].half;
        let bs: Vec<usize> = tree.level_range(l).filter(|&b| tree.nodes[b].ntgt() > 0).collect();
        let mut chk = vec![[0.0; 3]; bs.len() * n];
        let mut any = vec![false; bs.len()];
        // P2L (X list) by kernel evaluation; without stored translations also L2L: the
        // parent's downward equivalent density on the check surface
        let trans = self.trans.as_deref();
        let t = Instant::now();
        chk.par_chunks_mut(n).zip(any.par_iter_mut()).zip(&bs).for_each_init(Vec::new, |pts, ((chk, any), &b)| {
            let node = &tree.nodes[b];
            box_surface(unit, &node.center, R_INNER, node.half, pts);
            for &a in &tree.lists.x[b] {
                let an = &tree.nodes[a as usize];
                if an.nsrc() > 0 {
                    far.accumulate(pts, srcv.slice(an.src.clone()), chk);
                    *any = true;
                }
            }
            let pa = node.parent as usize;
            if trans.is_none() && dn.has[pa] {
                far.accumulate(pts, dn.slice(pa, n), chk);
                *any = true;
            }
        });
        ph.p2l += t.elapsed().as_secs_f64();
        self.m2l_level(l, &bs, &mut chk, &mut any, ph);
        let t = Instant::now();
        // L2L through the stored kernel matrix: the parent's downward equivalent density on
        // the check surface, all boxes of the level as one blocked product
        let octant = |b: usize| -> usize {
            let a = tree.nodes[b].anchor;
            (((a[0] & 1) << 2) | ((a[1] & 1) << 1) | (a[2] & 1)) as usize
        };
        if let (Some(tr), Scaling::Homogeneous { degree }) = (trans, far.scaling()) {
            let cols: Vec<(usize, usize, usize)> = (0..bs.len())
                .filter_map(|i| {
                    let pa = tree.nodes[bs[i]].parent as usize;
                    dn.has[pa].then_some((i, octant(bs[i]), pa))
                })
                .collect();
            cols.iter().for_each(|&(i, _, _)| any[i] = true);
            translate_add(
                tr,
                &tr.l2l0,
                tr.dense.as_ref().map(|d| &d.1),
                &cols,
                &dn.dens,
                (2.0 * hw).powi(degree),
                chk.as_flattened_mut(),
            );
        }
        ph.l2l += t.elapsed().as_secs_f64();
        let t = Instant::now();
        // check-to-equivalent for the boxes with far-field check potentials
        let mut eq = vec![0.0; bs.len() * 3 * n];
        let fv: Vec<usize> = (0..bs.len()).filter(|&i| any[i]).collect();
        if !fv.is_empty() {
            let x: Vec<f64> = fv.iter().flat_map(|&i| chk[i * n..(i + 1) * n].as_flattened().iter().copied()).collect();
            let mut y = vec![0.0; x.len()];
            ops.down.apply_batch(&x, scale, &mut y);
            for (j, &i) in fv.iter().enumerate() {
                eq[i * 3 * n..(i + 1) * 3 * n].copy_from_slice(&y[j * 3 * n..(j + 1) * 3 * n]);
            }
        }
        drop(chk);
        let m2l = tree.level_range(l).map(|b| tree.lists.v[b].len()).sum::<usize>();
        let (bs, eq): (Vec<usize>, Vec<f64>) = if any.iter().all(|&a| a) {
            (bs, eq)
        } else {
            let keep: Vec<usize> = (0..bs.len()).filter(|&i| any[i]).collect();
            (
                keep.iter().map(|&i| bs[i]).collect(),
                keep.iter().flat_map(|&i| eq[i * 3 * n..(i + 1) * 3 * n].to_vec()).collect(),
            )
        };
        self.dn.store(&bs, &eq, n);
        ph.down_c2e += t.elapsed().as_secs_f64();
        m2l
    }

    /// M2L (V list) at level `l` by FFT into the check potentials `chk` of the boxes `bs` (`n`
    /// points each), marking in `any` the boxes that received one: targets in groups of
    /// [`M2L_GROUP`] (Morton order, so a group's sources overlap) and frequencies in runs of
    /// `FREQ`, so a run's kernel tables and source spectra are reused from cache across the group.
    ///
    /// The sources' spectra (one forward FFT of each upward density) are made when a group first
    /// needs them and dropped after the last group that uses them, so only a window of the
    /// level's spectra is held at a time (in Morton order the groups' sources move with the
    /// targets): at 1e6 disc points and p 13 the spectra of all boxes took 2 of the 3.3 GB. Each
    /// spectrum is still made once, from the same density, and the sums run in the same order,
    /// so the results are those of spectra made in the upward pass, bit for bit.
    fn m2l_level(&self, l: usize, bs: &[usize], chk: &mut [Vec3], any: &mut [bool], ph: &mut Phases) {
        let tree = self.tree.as_ref().unwrap();
        let n = self.unit.len();
        let (up, plan) = (&self.up, &self.plan);
        let hsz = plan.spec_len();
        let hw = tree.nodes[tree.level_start[l]].half;
        let range = tree.level_range(l);
        let (table, tscale) = match self.far.scaling() {
            Scaling::Homogeneous { degree } => (&self.tables[&0], hw.powi(degree)),
            Scaling::LengthScale { .. } => (&self.tables[&hw.to_bits()], 1.0),
        };
        let pairs_of = |b: usize| -> Vec<(usize, usize)> {
            let node = &tree.nodes[b];
            tree.lists.v[b]
                .iter()
                .map(|&v| v as usize)
                .filter(|&v| up.has[v])
                .map(|v| {
                    let vn = &tree.nodes[v];
                    let t = [0, 1, 2].map(|d| node.anchor[d] as i32 - vn.anchor[d] as i32);
                    (tv_index(t), v)
                })
                .collect()
        };
        let groups: Vec<Vec<Vec<(usize, usize)>>> =
            bs.chunks(M2L_GROUP).map(|g| g.iter().map(|&b| pairs_of(b)).collect()).collect();
        // each group's distinct sources, and the last group that needs each source's spectrum
        let srcs: Vec<Vec<usize>> = groups
            .iter()
            .map(|pg| {
                let mut s: Vec<usize> = pg.iter().flatten().map(|&(_, v)| v).collect();
                s.sort_unstable();
                s.dedup();
                s
            })
            .collect();
        let mut last = vec![0usize; range.len()];
        for (g, s) in srcs.iter().enumerate() {
            s.iter().for_each(|&v| last[v - range.start] = g);
        }
        let mut spec: Vec<Option<Vec<f64>>> = vec![None; range.len()];
        let mut spare: Vec<Vec<f64>> = Vec::new();
        let (nruns, rl, tl) = (plan.nruns, 6 * FREQ, 12 * FREQ);
        for (g, gbs) in bs.chunks(M2L_GROUP).enumerate() {
            let pairs = &groups[g];
            if pairs.iter().all(|p| p.is_empty()) {
                continue;
            }
            // forward transforms of the sources met for the first time
            let t = Instant::now();
            let mut fresh: Vec<(usize, Vec<f64>)> = srcs[g]
                .iter()
                .filter(|&&v| spec[v - range.start].is_none())
                .map(|&v| (v, spare.pop().unwrap_or_else(|| vec![0.0; hsz])))
                .collect();
            fresh.par_iter_mut().for_each_init(
                || (Vec::new(), Vec::new()),
                |(work, line), (v, sp)| plan.forward_density(&up.dens[*v * 3 * n..(*v + 1) * 3 * n], sp, work, line),
            );
            for (v, sp) in fresh {
                spec[v - range.start] = Some(sp);
            }
            ph.fft_fwd += t.elapsed().as_secs_f64();
            let t = Instant::now();
            let kts: Vec<Vec<(&[f64], &[f64])>> = pairs
                .iter()
                .map(|pl| {
                    pl.iter()
                        .map(|&(ti, v)| {
                            let kt = table[ti].as_ref().expect("M2L table built for every V-list transfer vector");
                            (kt.as_slice(), spec[v - range.start].as_deref().expect("spectrum made above"))
                        })
                        .collect()
                })
                .collect();
            let gn = gbs.len();
            // acc[run][box][6 FREQ]
            let mut acc = vec![0.0; nruns * gn * rl];
            acc.par_chunks_mut(gn * rl).enumerate().for_each(|(r, ar)| {
                for (i, pl) in kts.iter().enumerate() {
                    let a = &mut ar[i * rl..(i + 1) * rl];
                    for &(kt, sp) in pl {
                        hadamard_run(&kt[r * tl..(r + 1) * tl], &sp[r * rl..(r + 1) * rl], a);
                    }
                }
            });
            drop(kts);
            ph.m2l += t.elapsed().as_secs_f64();
            let t = Instant::now();
            let off = g * M2L_GROUP * n;
            chk[off..off + gn * n]
                .par_chunks_mut(n)
                .zip(any[g * M2L_GROUP..g * M2L_GROUP + gn].par_iter_mut())
                .enumerate()
                .for_each_init(
                    || (Vec::new(), Vec::new(), Vec::new()),
                    |(sum, work, line): &mut (Vec<f64>, _, _), (i, (chk, any))| {
                        if pairs[i].is_empty() {
                            return;
                        }
                        *any = true;
                        sum.resize(hsz, 0.0);
                        for r in 0..nruns {
                            sum[r * rl..(r + 1) * rl].copy_from_slice(&acc[(r * gn + i) * rl..(r * gn + i + 1) * rl]);
                        }
                        plan.inverse_add(sum, tscale, chk, work, line);
                    },
                );
            ph.fft_inv += t.elapsed().as_secs_f64();
            // spectra no later group needs
            for &v in &srcs[g] {
                if last[v - range.start] == g {
                    spare.extend(spec[v - range.start].take());
                }
            }
        }
    }

    /// The leaf pass: L2P and M2P (W list) by kernel evaluation, P2P (U list) with the full
    /// kernel ([`Engine::leaf_out`] per leaf, in parallel), written into `out` in the caller's
    /// order. Returns the leaf count and the P2P pair count.
    ///
    /// Sources = targets: each P2P pair of leaves (A, B) is evaluated once for both
    /// (`Kernel::accumulate_mutual`, by the lower-numbered leaf), a leaf with itself by
    /// `self_two_way`; B's share is kept and added after all leaves, in leaf order, so no two
    /// threads write one output and the sums' order is fixed. Separate targets (or two-way
    /// off): one-way sums per leaf.
    fn leaf_pass(&self, out: &mut [Vec3], ph: &mut Phases) -> (usize, usize) {
        let tree = self.tree.as_ref().unwrap();
        let leaves: Vec<usize> =
            (0..tree.nodes.len()).filter(|&b| tree.nodes[b].leaf && tree.nodes[b].ntgt() > 0).collect();
        let mutual = self.same_points && self.two_way;
        let res: Vec<LeafOut> = leaves.par_iter().map(|&b| self.leaf_out(b, mutual)).collect();
        let mut p2p_pairs = 0;
        for r in &res {
            let node = &tree.nodes[r.b];
            for (k, v) in r.far.iter().enumerate() {
                out[tree.tgt_perm[node.tgt.start + k]] = *v;
            }
            p2p_pairs += r.pairs;
            ph.leaf_far += r.t_far;
            ph.p2p += r.t_p2p;
        }
        if mutual {
            let mut add = |range: std::ops::Range<usize>, q: &[Vec3]| {
                for (k, v) in q.iter().enumerate() {
                    let o = &mut out[tree.src_perm[range.start + k]];
                    o[0] += v[0];
                    o[1] += v[1];
                    o[2] += v[2];
                }
            };
            for r in &res {
                add(tree.nodes[r.b].src.clone(), &r.own);
            }
            for r in &res {
                for (u, qb) in &r.shares {
                    add(tree.nodes[*u].src.clone(), qb);
                }
            }
        }
        (leaves.len(), p2p_pairs)
    }

    /// One leaf's far field (L2P, M2P) in target order and its P2P: `mutual` (sources = targets,
    /// two-way) its own sums and the shares of higher-numbered neighbours in source order, else
    /// one-way sums over its U list's merged source ranges into the far field.
    fn leaf_out(&self, b: usize, mutual: bool) -> LeafOut {
        let tree = self.tree.as_ref().unwrap();
        let n = self.unit.len();
        let (far, kernel) = (&self.far, &self.kernel);
        let (up, dn) = (&self.up, &self.dn);
        let src_orig = self.src_orig.view();
        let node = &tree.nodes[b];
        let tg = &self.tgt[node.tgt.clone()];
        let tgo = &self.tgt_orig[node.tgt.clone()];
        let t = Instant::now();
        let mut o = vec![[0.0; 3]; tg.len()];
        if dn.has[b] {
            far.accumulate(tg, dn.slice(b, n), &mut o);
        }
        for &w in &tree.lists.w[b] {
            if up.has[w as usize] {
                far.accumulate(tg, up.slice(w as usize, n), &mut o);
            }
        }
        let t_far = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let mut pairs = 0;
        if mutual {
            // in source order (src_perm): the far part above is in target order
            let sa = src_orig.slice(node.src.clone());
            let pa: Vec<Vec3> = (0..sa.len()).map(|i| [sa.x[i], sa.y[i], sa.z[i]]).collect();
            let mut q = vec![[0.0; 3]; sa.len()];
            let mut shares = Vec::new();
            for &u in &tree.lists.u[b] {
                let u = u as usize;
                let un = &tree.nodes[u];
                if un.nsrc() == 0 {
                    continue;
                }
                pairs += un.nsrc() * sa.len();
                if u == b {
                    self_two_way(kernel, &pa, sa, &mut q);
                } else if sa.len().min(un.nsrc()) < TWO_WAY_MIN {
                    // small leaves: each side one-way (the condition is symmetric, so
                    // the other leaf does the same)
                    kernel.accumulate(&pa, src_orig.slice(un.src.clone()), &mut q);
                } else if u > b {
                    let mut qb = vec![[0.0; 3]; un.nsrc()];
                    kernel.accumulate_mutual(sa, src_orig.slice(un.src.clone()), &mut q, &mut qb);
                    shares.push((u, qb));
                } else if !tree.lists.u[u].contains(&(b as u32)) {
                    // (U lists are symmetric; kept correct should one not be)
                    kernel.accumulate(&pa, src_orig.slice(un.src.clone()), &mut q);
                }
            }
            LeafOut { b, far: o, own: q, shares, pairs, t_far, t_p2p: t.elapsed().as_secs_f64() }
        } else {
            // the U list's source ranges, sorted and merged where they touch (Morton
            // order makes neighbours often contiguous): fewer, longer kernel calls
            let mut ranges: Vec<std::ops::Range<usize>> =
                tree.lists.u[b].iter().map(|&u| tree.nodes[u as usize].src.clone()).filter(|r| !r.is_empty()).collect();
            ranges.sort_by_key(|r| r.start);
            let mut merged: Vec<std::ops::Range<usize>> = Vec::with_capacity(ranges.len());
            for r in ranges {
                match merged.last_mut() {
                    Some(m) if m.end == r.start => m.end = r.end,
                    _ => merged.push(r),
                }
            }
            for r in merged {
                pairs += r.len() * tg.len();
                kernel.accumulate(tgo, src_orig.slice(r), &mut o);
            }
            LeafOut { b, far: o, own: Vec::new(), shares: Vec::new(), pairs, t_far, t_p2p: t.elapsed().as_secs_f64() }
        }
    }
}

/// Load a set of M2L tables from disk: `(slot, table)` pairs, checked for shape.
fn disk_load_tables(
    disk: Option<&DiskCache>,
    key: &crate::cache::OpKey,
    tl: usize,
    st: &mut SetupStats,
) -> Option<Vec<(usize, Vec<f64>)>> {
    let d = match disk?.load(key) {
        crate::cache::Load::Hit(d) => d,
        crate::cache::Load::Miss => return None,
        crate::cache::Load::Rejected(why) => {
            st.notes.push(why);
            return None;
        }
    };
    let parse = || -> Option<Vec<(usize, Vec<f64>)>> {
        if *d.first()? != tl as f64 {
            return None;
        }
        let cnt = *d.get(1)?;
        if !((0.0..=343.0).contains(&cnt) && cnt.fract() == 0.0) || d.len() != 2 + cnt as usize * (1 + tl) {
            return None;
        }
        let mut v = Vec::with_capacity(cnt as usize);
        for c in d[2..].chunks_exact(1 + tl) {
            let i = c[0];
            if !((0.0..343.0).contains(&i) && i.fract() == 0.0) {
                return None;
            }
            v.push((i as usize, c[1..].to_vec()));
        }
        Some(v)
    };
    let r = parse();
    if r.is_none() {
        st.notes.push(format!("{}: payload has the wrong shape; recomputed", key.file_name()));
    }
    r
}
