//! Linked cells plus a full Verlet list with a skin.
//!
//! Each particle owns the sorted list of every particle within r_i + r_j + skin of it
//! (a *full* list: each pair appears twice). The force loop then sums each particle's
//! contacts in increasing storage index, an order that does not depend on when the list was
//! built or on how the work is split between threads, so the bits are the same on any
//! thread count and after a restart.
//!
//! Rebuild criterion (the box deforms too): with D the largest peculiar displacement since
//! the build and s the largest relative change of a box edge since the build, a pair that was
//! farther apart than r_i + r_j + skin is still not in contact while
//! 2·D + s·(2·r_max + skin) ≤ skin.

use rayon::prelude::*;

use super::pbox::{norm2, PeriodicBox};
use super::EngineError;

/// Particles per parallel work item.
pub(crate) const CHUNK: usize = 256;

#[derive(Clone, Debug, Default)]
pub struct NeighborList {
    /// CSR offsets: the neighbours of i are `nbr[off[i]..off[i + 1]]`.
    pub off: Vec<u32>,
    pub nbr: Vec<u32>,
    /// Each pair once (i < j), in (i, j) order: the force loop computes these.
    pub pairs: Vec<[u32; 2]>,

    /// For each full-list entry, the index of its pair in `pairs`, with the top bit set when
    /// the entry is the pair's (j, i) side and takes the negated force.
    pub entry_pair: Vec<u32>,
    /// Fractional positions x/L at the build.
    ref_frac: Vec<[f64; 3]>,
    /// Box lengths at the build.
    ref_l: [f64; 3],
    pub skin: f64,
    r_max: f64,
    pub builds: u64,
    valid: bool,
}

impl NeighborList {
    /// The range of `pairs` of particle chunk `c` (the pairs (i, j) with i in it): pairs are
    /// sorted by i, so each chunk's are contiguous, and the chunks' ranges do not overlap.
    pub(crate) fn chunk_pairs(&self, c: usize) -> std::ops::Range<usize> {
        let start = |c: usize| self.pairs.partition_point(|p| (p[0] as usize) < c * CHUNK);
        start(c)..start(c + 1)
    }

    pub fn new(skin: f64) -> NeighborList {
        NeighborList {
            skin,
            ..Default::default()
        }
    }

    pub fn invalidate(&mut self) {
        self.valid = false;
    }

    pub fn is_valid(&self) -> bool {
        self.valid
    }

    #[inline]
    pub fn neighbors(&self, i: usize) -> &[u32] {
        &self.nbr[self.off[i] as usize..self.off[i + 1] as usize]
    }

    /// The largest peculiar displacement since the build, counted as the rebuild criterion
    /// needs it: `2·D + s·(2 r_max + skin)` (compare with the skin).
    pub fn staleness(&self, pos: &[[f64; 4]], bx: &PeriodicBox) -> f64 {
        self.staleness_given(self.max_displacement2(pos, bx), bx)
    }

    /// [`staleness`](Self::staleness) from a measured (or bounded) squared displacement.
    fn staleness_given(&self, d2max: f64, bx: &PeriodicBox) -> f64 {
        if !self.valid {
            return f64::INFINITY;
        }
        let mut strain: f64 = 0.0;
        for a in 0..3 {
            strain = strain.max((bx.l[a] / self.ref_l[a] - 1.0).abs());
        }
        2.0 * d2max.sqrt() + strain * (2.0 * self.r_max + self.skin)
    }

    /// The largest squared minimum-image peculiar displacement since the build (0 without a
    /// valid list).
    pub fn max_displacement2(&self, pos: &[[f64; 4]], bx: &PeriodicBox) -> f64 {
        if !self.valid {
            return 0.0;
        }
        let l = bx.l;
        pos.par_chunks(CHUNK)
            .zip(self.ref_frac.par_chunks(CHUNK))
            .map(|(p, r)| {
                let mut m: f64 = 0.0;
                for (x, s) in p.iter().zip(r) {
                    let d =
                        bx.min_image([x[0] - s[0] * l[0], x[1] - s[1] * l[1], x[2] - s[2] * l[2]]);
                    m = m.max(norm2(d));
                }
                m
            })
            .reduce(|| 0.0, f64::max)
    }

    /// `margin`: pairs up to this far apart must also be in the list.
    pub fn needs_rebuild(&self, pos: &[[f64; 4]], bx: &PeriodicBox, margin: f64) -> bool {
        !self.valid || self.staleness(pos, bx) > self.skin - margin
    }

    /// As [`needs_rebuild`](Self::needs_rebuild) with the largest squared peculiar
    /// displacement already measured (the drift pass does it on the fly).
    pub fn needs_rebuild_given(&self, d2max: f64, bx: &PeriodicBox, margin: f64) -> bool {
        self.staleness_given(d2max, bx) > self.skin - margin
    }

    /// Fractional positions at the build, if the list is valid (for the drift pass).
    pub fn reference(&self) -> Option<&[[f64; 3]]> {
        self.valid.then_some(&self.ref_frac[..])
    }

    /// Builds the list from scratch: linked cells when at least three cells fit along every
    /// axis, all pairs otherwise (small systems).
    pub fn build(&mut self, pos: &[[f64; 4]], bx: &PeriodicBox) -> Result<(), EngineError> {
        let n = pos.len();
        let r_max = pos.iter().map(|p| p[3]).fold(0.0, f64::max);
        let range = 2.0 * r_max + self.skin;
        for a in 0..3 {
            if n > 1 && bx.l[a] < 2.0 * range {
                return Err(EngineError::BoxTooSmall {
                    axis: a,
                    length: bx.l[a],
                    needed: 2.0 * range,
                });
            }
        }
        let ncell: [usize; 3] =
            std::array::from_fn(|a| ((bx.l[a] / range).floor() as usize).max(1));
        // Each pair is tested once, from its lower index: per particle the sorted upper
        // neighbours j > i, which concatenate into the half list in (i, j) order.
        let lists: Vec<(Vec<u32>, Vec<u32>)> = if ncell.iter().all(|&c| c >= 3) {
            let cells = CellGrid::new(pos, bx, ncell);
            (0..n)
                .into_par_iter()
                .chunks(CHUNK)
                .map(|idx| {
                    let mut lens = Vec::with_capacity(idx.len());
                    let mut data = Vec::with_capacity(idx.len() * 8);
                    for i in idx {
                        let start = data.len();
                        cells.for_each_candidate(i, pos, |j| {
                            if j > i && within(pos, bx, i, j, self.skin) {
                                data.push(j as u32);
                            }
                        });
                        data[start..].sort_unstable();
                        lens.push((data.len() - start) as u32);
                    }
                    (lens, data)
                })
                .collect()
        } else {
            (0..n)
                .into_par_iter()
                .chunks(CHUNK)
                .map(|idx| {
                    let mut lens = Vec::with_capacity(idx.len());
                    let mut data = Vec::new();
                    for i in idx {
                        let start = data.len();
                        for j in i + 1..n {
                            if within(pos, bx, i, j, self.skin) {
                                data.push(j as u32);
                            }
                        }
                        lens.push((data.len() - start) as u32);
                    }
                    (lens, data)
                })
                .collect()
        };
        self.pairs.clear();
        let mut upper = Vec::with_capacity(n);
        let mut i = 0u32;
        for (lens, data) in &lists {
            let mut at = 0;
            for &len in lens {
                upper.push(len);
                for &j in &data[at..at + len as usize] {
                    self.pairs.push([i, j]);
                }
                at += len as usize;
                i += 1;
            }
        }
        self.expand_full_list(&upper);
        self.ref_frac.clear();
        self.ref_frac.extend(
            pos.iter()
                .map(|p| [p[0] / bx.l[0], p[1] / bx.l[1], p[2] / bx.l[2]]),
        );
        self.ref_l = bx.l;
        self.r_max = r_max;
        self.builds += 1;
        self.valid = true;
        Ok(())
    }
}

impl NeighborList {
    /// The full list (each particle's neighbours sorted) and the entry → pair map, from the
    /// half list in (i, j) order: a particle's lower neighbours h < i come first, filled in
    /// increasing h while the pairs are walked in order, then its upper ones.
    fn expand_full_list(&mut self, upper: &[u32]) {
        let n = upper.len();
        let mut deg: Vec<u32> = upper.to_vec();
        for &[_, j] in &self.pairs {
            deg[j as usize] += 1;
        }
        self.off.clear();
        self.off.reserve(n + 1);
        self.off.push(0);
        let mut total = 0u32;
        for &d in &deg {
            total += d;
            self.off.push(total);
        }
        let mut lower_at: Vec<u32> = self.off[..n].to_vec();
        let mut upper_at: Vec<u32> = (0..n).map(|i| self.off[i + 1] - upper[i]).collect();
        self.nbr.clear();
        self.nbr.resize(total as usize, 0);
        self.entry_pair.clear();
        self.entry_pair.resize(total as usize, 0);
        for (k, &[i, j]) in self.pairs.iter().enumerate() {
            let (i, j) = (i as usize, j as usize);
            let e = upper_at[i] as usize;
            self.nbr[e] = j as u32;
            self.entry_pair[e] = k as u32;
            upper_at[i] += 1;
            let e = lower_at[j] as usize;
            self.nbr[e] = i as u32;
            self.entry_pair[e] = k as u32 | NEGATED;
            lower_at[j] += 1;
        }
    }
}

/// Top bit of an `entry_pair` value: the entry takes the pair force with a minus sign.
pub const NEGATED: u32 = 1 << 31;

#[inline(always)]
fn within(pos: &[[f64; 4]], bx: &PeriodicBox, i: usize, j: usize, skin: f64) -> bool {
    let (p, q) = (pos[i], pos[j]);
    let d = bx.min_image([p[0] - q[0], p[1] - q[1], p[2] - q[2]]);
    let cut = p[3] + q[3] + skin;
    norm2(d) < cut * cut
}

/// Particles binned into cells of edge ≥ 2 r_max + skin (counting sort, CSR layout).
pub(crate) struct CellGrid {
    n: [usize; 3],
    start: Vec<u32>,
    members: Vec<u32>,
    cell_of: Vec<u32>,
}

impl CellGrid {
    pub(crate) fn new(pos: &[[f64; 4]], bx: &PeriodicBox, n: [usize; 3]) -> CellGrid {
        let ncells = n[0] * n[1] * n[2];
        let cell_of: Vec<u32> = pos
            .iter()
            .map(|p| {
                let c: [usize; 3] = std::array::from_fn(|a| {
                    (((p[a] / bx.l[a]) * n[a] as f64) as usize).min(n[a] - 1)
                });
                ((c[2] * n[1] + c[1]) * n[0] + c[0]) as u32
            })
            .collect();
        let mut start = vec![0u32; ncells + 1];
        for &c in &cell_of {
            start[c as usize + 1] += 1;
        }
        for c in 0..ncells {
            start[c + 1] += start[c];
        }
        let mut fill = start.clone();
        let mut members = vec![0u32; pos.len()];
        for (i, &c) in cell_of.iter().enumerate() {
            members[fill[c as usize] as usize] = i as u32;
            fill[c as usize] += 1;
        }
        CellGrid {
            n,
            start,
            members,
            cell_of,
        }
    }

    /// Linear cell index of each particle (z-major), the order used to reorder storage.
    pub(crate) fn cell_of(&self) -> &[u32] {
        &self.cell_of
    }

    fn for_each_candidate(&self, i: usize, _pos: &[[f64; 4]], mut f: impl FnMut(usize)) {
        let n = self.n;
        let c = self.cell_of[i] as usize;
        let cx = c % n[0];
        let cy = (c / n[0]) % n[1];
        let cz = c / (n[0] * n[1]);
        // The neighbouring cell rows, each a run of consecutive cells (x − 1, x, x + 1),
        // or cell by cell where the row wraps around the box; no division in the loop (27
        // integer divisions per particle were a fifth of the build).
        let wrap = |c: usize, d: usize, n: usize| if c + d >= n { c + d - n } else { c + d };
        let xs = [wrap(cx, n[0] - 1, n[0]), cx, wrap(cx, 1, n[0])];
        for dz in [n[2] - 1, 0, 1] {
            let z = wrap(cz, dz, n[2]);
            for dy in [n[1] - 1, 0, 1] {
                let row = (z * n[1] + wrap(cy, dy, n[1])) * n[0];
                let members = |a: usize, b: usize| {
                    &self.members[self.start[row + a] as usize..self.start[row + b + 1] as usize]
                };
                // Candidates in the same order as cell by cell (x − 1, x, x + 1).
                let runs: [&[u32]; 3] = if xs[0] + 2 == xs[2] {
                    [members(xs[0], xs[2]), &[], &[]]
                } else {
                    [
                        members(xs[0], xs[0]),
                        members(xs[1], xs[1]),
                        members(xs[2], xs[2]),
                    ]
                };
                for run in runs {
                    for &j in run {
                        f(j as usize);
                    }
                }
            }
        }
    }
}
