//! Adaptive octree with the U, V, W, X interaction lists of the adaptive KIFMM
//! (Ying, Biros & Zorin 2004, Sec. 3).
//!
//! * Points are sorted by Morton key (21 levels per dimension, relative to the root cube), so
//!   every box owns a contiguous range of the sorted sources and of the sorted targets.
//! * A box is split when it holds more than `leaf_size` points (sources + targets), it is above
//!   `max_depth`, its children would be at least `min_width` wide (the regularized-Stokeslet
//!   near-field guarantee, see [`TreeParams::min_width`]) and its points are not all coincident.
//!   Only non-empty children are created, so a sheet (a 2-D set) gets ~4^level boxes, not 8^level.
//! * Lists, for a box `B` (adjacent = closed cubes touch or overlap):
//!   - `U(B)` (leaves only): all leaves adjacent to `B`, `B` included -> P2P;
//!   - `V(B)`: children of the neighbours of `B`'s parent, same level as `B`, not adjacent -> M2L;
//!   - `W(B)` (leaves only): descendants of `B`'s colleagues, not adjacent to `B`, parent adjacent
//!     -> M2P (their upward equivalent density evaluated at `B`'s targets);
//!   - `X(B)`: the dual of W: leaves `A` with `B` in `W(A)` -> P2L (`A`'s sources evaluated on
//!     `B`'s downward check surface).
//!
//! Every far-field interaction (V, W, X) is between boxes separated by a gap of at least the width
//! of the smaller box. With all boxes at least `min_width` wide, no pair closer than `min_width`
//! is ever left to the far field.

use lamina_kernels::Vec3;
use rayon::prelude::*;

/// Morton levels per dimension.
pub const KEY_LEVELS: u32 = 21;
const NONE: u32 = u32::MAX;

/// Tree-building parameters.
#[derive(Clone, Copy, Debug)]
pub struct TreeParams {
    /// Split a box holding more than this many points (sources + targets).
    pub leaf_size: usize,
    /// Deepest level (root = 0), at most [`KEY_LEVELS`].
    pub max_depth: u32,
    /// Do not create boxes narrower than this (0: no limit). For the regularized Stokeslet it is
    /// the radius beyond which the regularized kernel equals the Oseen tensor to the tolerance.
    pub min_width: f64,
    /// Round the root cube's side up to a power of two. Kernels with a length scale (Brinkman)
    /// need operators per box size; with power-of-two sizes, trees rebuilt as the points move
    /// (a simulation) keep meeting the same few sizes, so their cached operators are reused
    /// instead of rebuilt (and accumulated) at every rebuild.
    pub pow2_side: bool,
}

/// One box of the octree.
#[derive(Clone, Debug)]
pub struct Node {
    pub level: u32,
    pub anchor: [u32; 3],
    pub parent: u32,
    /// Children indices (`NONE` where the octant is empty).
    pub children: [u32; 8],
    pub leaf: bool,
    pub src: std::ops::Range<usize>,
    pub tgt: std::ops::Range<usize>,
    pub center: Vec3,
    pub half: f64,
}

impl Node {
    pub fn child_iter(&self) -> impl Iterator<Item = usize> + '_ {
        self.children.iter().filter(|&&c| c != NONE).map(|&c| c as usize)
    }
    pub fn nsrc(&self) -> usize {
        self.src.len()
    }
    pub fn ntgt(&self) -> usize {
        self.tgt.len()
    }
}

/// Compressed lists (one `Vec<u32>` per box).
#[derive(Clone, Debug, Default)]
pub struct Lists {
    pub u: Vec<Vec<u32>>,
    pub v: Vec<Vec<u32>>,
    pub w: Vec<Vec<u32>>,
    pub x: Vec<Vec<u32>>,
}

/// The octree over a set of sources and a set of targets.
#[derive(Clone, Debug)]
pub struct Tree {
    pub lo: Vec3,
    pub side: f64,
    pub nodes: Vec<Node>,
    /// `nodes[level_start[l]..level_start[l + 1]]` are the boxes of level `l`.
    pub level_start: Vec<usize>,
    /// Sorted position -> original index.
    pub src_perm: Vec<usize>,
    pub tgt_perm: Vec<usize>,
    /// Sorted source -> its leaf; sorted target -> its leaf.
    pub src_leaf: Vec<u32>,
    pub tgt_leaf: Vec<u32>,
    pub lists: Lists,
    pub params: TreeParams,
}

/// The root cube: bounding box of all points, made cubic, padded by a small margin so that points
/// moving a little stay inside. Degenerate sets (one point, all coincident) get side 1.
pub fn root_cube(a: &[Vec3], b: &[Vec3]) -> (Vec3, f64) {
    let mut mn = [f64::INFINITY; 3];
    let mut mx = [f64::NEG_INFINITY; 3];
    for p in a.iter().chain(b) {
        for d in 0..3 {
            mn[d] = mn[d].min(p[d]);
            mx[d] = mx[d].max(p[d]);
        }
    }
    let ext = (0..3).map(|d| mx[d] - mn[d]).fold(0.0, f64::max);
    let scale = (0..3).map(|d| mx[d].abs().max(mn[d].abs())).fold(0.0, f64::max);
    let side = if ext > 1e-300 && ext > 1e-12 * scale { ext * (1.0 + 1.0 / 64.0) } else { scale.max(1.0) * 1e-3 };
    let lo = [0, 1, 2].map(|d| 0.5 * (mn[d] + mx[d]) - 0.5 * side);
    (lo, side)
}

#[inline]
fn quantize(p: &Vec3, lo: &Vec3, side: f64) -> [u32; 3] {
    let m = (1u64 << KEY_LEVELS) as f64;
    [0, 1, 2].map(|d| {
        let q = ((p[d] - lo[d]) / side * m).floor();
        q.clamp(0.0, m - 1.0) as u32
    })
}

#[inline]
fn morton(q: [u32; 3]) -> u64 {
    let mut k = 0u64;
    for b in (0..KEY_LEVELS).rev() {
        let digit = (((q[0] >> b) & 1) << 2) | (((q[1] >> b) & 1) << 1) | ((q[2] >> b) & 1);
        k = (k << 3) | digit as u64;
    }
    k
}

/// The Morton key of a point relative to a root cube.
pub fn key_of(p: &Vec3, lo: &Vec3, side: f64) -> u64 {
    morton(quantize(p, lo, side))
}

#[inline]
fn digit(key: u64, level: u32) -> usize {
    ((key >> (3 * (KEY_LEVELS - level))) & 7) as usize
}

fn sorted_keys(pts: &[Vec3], lo: &Vec3, side: f64) -> (Vec<u64>, Vec<usize>) {
    let mut kp: Vec<(u64, usize)> = pts.par_iter().enumerate().map(|(i, p)| (key_of(p, lo, side), i)).collect();
    kp.par_sort_unstable(); // (key, index) pairs are distinct: the order is deterministic
    (kp.iter().map(|x| x.0).collect(), kp.iter().map(|x| x.1).collect())
}

/// Closed cubes touch or overlap.
pub fn adjacent(a: &Node, b: &Node) -> bool {
    (0..3).all(|d| {
        let (la, lb) = (KEY_LEVELS - a.level, KEY_LEVELS - b.level);
        let alo = (a.anchor[d] as u64) << la;
        let ahi = (a.anchor[d] as u64 + 1) << la;
        let blo = (b.anchor[d] as u64) << lb;
        let bhi = (b.anchor[d] as u64 + 1) << lb;
        alo <= bhi && blo <= ahi
    })
}

impl Tree {
    /// Build the tree over `sources` and `targets` (they may be the same slice).
    pub fn build(sources: &[Vec3], targets: &[Vec3], params: TreeParams) -> Tree {
        let (lo, side) = root_cube(sources, targets);
        let (lo, side) = if params.pow2_side {
            let s2 = 2f64.powi(side.log2().ceil() as i32);
            ([0, 1, 2].map(|d| lo[d] + 0.5 * side - 0.5 * s2), s2)
        } else {
            (lo, side)
        };
        let (skeys, src_perm) = sorted_keys(sources, &lo, side);
        let (tkeys, tgt_perm) = if std::ptr::eq(sources, targets) {
            (skeys.clone(), src_perm.clone())
        } else {
            sorted_keys(targets, &lo, side)
        };
        let max_depth = params.max_depth.min(KEY_LEVELS);
        let mut nodes = vec![Node {
            level: 0,
            anchor: [0; 3],
            parent: NONE,
            children: [NONE; 8],
            leaf: true,
            src: 0..sources.len(),
            tgt: 0..targets.len(),
            center: [0, 1, 2].map(|d| lo[d] + 0.5 * side),
            half: 0.5 * side,
        }];
        let mut level_start = vec![0usize, 1];
        let mut level = 0u32;
        loop {
            let (a, b) = (level_start[level as usize], level_start[level as usize + 1]);
            let child_width = side / (1u64 << (level + 1)) as f64;
            let can_split = level < max_depth && child_width >= params.min_width;
            let mut new_nodes = Vec::new();
            for bi in a..b {
                let n = &nodes[bi];
                let np = n.nsrc() + n.ntgt();
                if !can_split || np <= params.leaf_size {
                    continue;
                }
                // all points coincident (same full key): splitting never separates them
                let first = if n.nsrc() > 0 { skeys[n.src.start] } else { tkeys[n.tgt.start] };
                let same = skeys[n.src.clone()].iter().all(|&k| k == first)
                    && tkeys[n.tgt.clone()].iter().all(|&k| k == first);
                if same {
                    continue;
                }
                let (mut s0, mut t0) = (n.src.start, n.tgt.start);
                let mut children = [NONE; 8];
                for o in 0..8 {
                    let s1 = s0 + skeys[s0..n.src.end].partition_point(|&k| digit(k, level + 1) <= o);
                    let t1 = t0 + tkeys[t0..n.tgt.end].partition_point(|&k| digit(k, level + 1) <= o);
                    if s1 > s0 || t1 > t0 {
                        let anchor = [0, 1, 2].map(|d| 2 * n.anchor[d] + ((o as u32 >> (2 - d)) & 1));
                        let half = 0.25 * side / (1u64 << level) as f64;
                        children[o] = (b + new_nodes.len()) as u32;
                        new_nodes.push(Node {
                            level: level + 1,
                            anchor,
                            parent: bi as u32,
                            children: [NONE; 8],
                            leaf: true,
                            src: s0..s1,
                            tgt: t0..t1,
                            center: [0, 1, 2].map(|d| lo[d] + (anchor[d] as f64 + 0.5) * 2.0 * half),
                            half,
                        });
                    }
                    s0 = s1;
                    t0 = t1;
                }
                nodes[bi].children = children;
                nodes[bi].leaf = false;
            }
            if new_nodes.is_empty() {
                break;
            }
            nodes.extend(new_nodes);
            level_start.push(nodes.len());
            level += 1;
        }
        let mut src_leaf = vec![0u32; sources.len()];
        let mut tgt_leaf = vec![0u32; targets.len()];
        for (i, n) in nodes.iter().enumerate() {
            if n.leaf {
                src_leaf[n.src.clone()].iter_mut().for_each(|l| *l = i as u32);
                tgt_leaf[n.tgt.clone()].iter_mut().for_each(|l| *l = i as u32);
            }
        }
        let lists = build_lists(&nodes, &level_start);
        Tree { lo, side, nodes, level_start, src_perm, tgt_perm, src_leaf, tgt_leaf, lists, params }
    }

    /// Number of levels (root included).
    pub fn depth(&self) -> usize {
        self.level_start.len() - 1
    }

    pub fn level_range(&self, l: usize) -> std::ops::Range<usize> {
        self.level_start[l]..self.level_start[l + 1]
    }

    /// How far the points lie outside their leaf boxes: the largest `max_d |p_d - c_d| / h - 1`
    /// over all points (`c`, `h`: the leaf's centre and half-width; at most 0 when every point is
    /// inside). `None` when the point counts differ from the tree's. An exact maximum, so the
    /// same for any thread count.
    pub fn excursion(&self, sources: &[Vec3], targets: &[Vec3]) -> Option<f64> {
        if sources.len() != self.src_perm.len() || targets.len() != self.tgt_perm.len() {
            return None;
        }
        let worst = |perm: &[usize], leaf: &[u32], pts: &[Vec3]| -> f64 {
            perm.par_iter()
                .zip(leaf.par_iter())
                .map(|(&i, &l)| {
                    let n = &self.nodes[l as usize];
                    let p = pts[i];
                    (0..3).map(|d| (p[d] - n.center[d]).abs() / n.half - 1.0).fold(f64::NEG_INFINITY, f64::max)
                })
                .reduce(|| f64::NEG_INFINITY, f64::max)
        };
        Some(worst(&self.src_perm, &self.src_leaf, sources).max(worst(&self.tgt_perm, &self.tgt_leaf, targets)))
    }

    /// True when every point (in the sorted order this tree assigned) is still inside the closed
    /// cube of its leaf: then the tree and its lists stay valid for the new positions.
    pub fn still_fits(&self, sources: &[Vec3], targets: &[Vec3]) -> bool {
        if sources.len() != self.src_perm.len() || targets.len() != self.tgt_perm.len() {
            return false;
        }
        let fits = |perm: &[usize], leaf: &[u32], pts: &[Vec3]| {
            perm.par_iter().zip(leaf.par_iter()).all(|(&i, &l)| {
                let n = &self.nodes[l as usize];
                let p = pts[i];
                // slack of a few ulps: a point on a box face (a flat sheet at z = 0 lies on the
                // level-1 split plane) is assigned by its quantized key, and `center +- half`
                // can miss it by rounding
                (0..3).all(|d| (p[d] - n.center[d]).abs() <= n.half * (1.0 + 1e-12))
            })
        };
        fits(&self.src_perm, &self.src_leaf, sources) && fits(&self.tgt_perm, &self.tgt_leaf, targets)
    }
}

fn build_lists(nodes: &[Node], level_start: &[usize]) -> Lists {
    let nb = nodes.len();
    // nbr[b]: boxes adjacent to b that are at b's level, or coarser leaves (b itself excluded)
    let mut nbr: Vec<Vec<u32>> = vec![Vec::new(); nb];
    let mut v: Vec<Vec<u32>> = vec![Vec::new(); nb];
    let mut x: Vec<Vec<u32>> = vec![Vec::new(); nb];
    for l in 1..level_start.len() - 1 {
        let range = level_start[l]..level_start[l + 1];
        let res: Vec<(Vec<u32>, Vec<u32>, Vec<u32>)> = range
            .clone()
            .into_par_iter()
            .map(|c| {
                let cn = &nodes[c];
                let par = cn.parent as usize;
                let mut cands: Vec<u32> = nodes[par].child_iter().filter(|&s| s != c).map(|s| s as u32).collect();
                for &a in &nbr[par] {
                    let an = &nodes[a as usize];
                    if an.leaf {
                        cands.push(a);
                    } else {
                        cands.extend(an.child_iter().map(|s| s as u32));
                    }
                }
                let (mut nn, mut vv, mut xx) = (Vec::new(), Vec::new(), Vec::new());
                for &a in &cands {
                    let an = &nodes[a as usize];
                    if adjacent(cn, an) {
                        nn.push(a);
                    } else if an.level == cn.level {
                        vv.push(a);
                    } else {
                        xx.push(a);
                    }
                }
                (nn, vv, xx)
            })
            .collect();
        for (c, (nn, vv, xx)) in range.zip(res) {
            nbr[c] = nn;
            v[c] = vv;
            x[c] = xx;
        }
    }
    let uw: Vec<(Vec<u32>, Vec<u32>)> = (0..nb)
        .into_par_iter()
        .map(|c| {
            let cn = &nodes[c];
            if !cn.leaf {
                return (Vec::new(), Vec::new());
            }
            let mut u = vec![c as u32];
            let mut w = Vec::new();
            let mut stack: Vec<u32> = Vec::new();
            for &a in &nbr[c] {
                let an = &nodes[a as usize];
                if an.leaf {
                    u.push(a);
                } else {
                    stack.clear();
                    stack.push(a);
                    while let Some(d) = stack.pop() {
                        for e in nodes[d as usize].child_iter() {
                            let en = &nodes[e];
                            if adjacent(cn, en) {
                                if en.leaf {
                                    u.push(e as u32);
                                } else {
                                    stack.push(e as u32);
                                }
                            } else {
                                w.push(e as u32);
                            }
                        }
                    }
                }
            }
            (u, w)
        })
        .collect();
    let (u, w): (Vec<_>, Vec<_>) = uw.into_iter().unzip();
    Lists { u, v, w, x }
}
