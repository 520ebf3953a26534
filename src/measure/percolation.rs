//! The strong-force network (contacts with f ≥ κ·⟨f⟩), its largest cluster, the cluster's
//! extent ξ/L per axis and whether it percolates (wraps around the periodic box) along each
//! axis.
//!
//! Wrapping (Machta et al.): while a cluster is grown breadth-first, every particle gets an
//! unwrapped position, its parent's minus the contact's branch vector. A contact that closes
//! a loop between two particles whose unwrapped positions disagree by a non-zero multiple of
//! a box edge closes a loop around the torus along that axis: the cluster wraps there. A
//! cluster that merely spans most of the box never does.

use serde::{Deserialize, Serialize};

use crate::dem::{Contact, State};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JamClass {
    /// The strong network percolates along no axis.
    Unjammed,
    /// Along one or two axes.
    Fragile,
    /// Along all three.
    ShearJammed,
}

impl JamClass {
    pub fn as_str(self) -> &'static str {
        match self {
            JamClass::Unjammed => "unjammed",
            JamClass::Fragile => "fragile",
            JamClass::ShearJammed => "shear_jammed",
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Percolation {
    pub kappa: f64,
    /// Mean normal force over all contacts [N].
    pub mean_force: f64,
    pub strong_contacts: usize,
    /// Particles in the largest strong cluster.
    pub cluster_size: usize,
    /// ξ/L per axis: 1 where the cluster wraps, else the span of its particle centres
    /// (unwrapped) over the box edge.
    pub extent: [f64; 3],
    pub wraps: [bool; 3],
    pub class: JamClass,
}

pub fn percolation(s: &State, contacts: &[Contact], kappa: f64) -> Percolation {
    let n = s.len();
    let mean_force = if contacts.is_empty() {
        0.0
    } else {
        contacts.iter().map(|c| c.fnorm).sum::<f64>() / contacts.len() as f64
    };
    let strong: Vec<&Contact> = if contacts.is_empty() {
        Vec::new()
    } else {
        contacts
            .iter()
            .filter(|c| c.fnorm >= kappa * mean_force)
            .collect()
    };
    // Strong-contact adjacency (CSR); an edge stores the branch vector from the neighbour
    // to the particle: u[neighbour] = u[particle] − branch.
    let mut deg = vec![0u32; n + 1];
    for c in &strong {
        deg[c.i + 1] += 1;
        deg[c.j + 1] += 1;
    }
    for i in 0..n {
        deg[i + 1] += deg[i];
    }
    let mut fill = deg.clone();
    let mut adj = vec![(0u32, [0.0; 3]); 2 * strong.len()];
    for c in &strong {
        adj[fill[c.i] as usize] = (c.j as u32, c.branch);
        fill[c.i] += 1;
        adj[fill[c.j] as usize] = (c.i as u32, c.branch.map(|x| -x));
        fill[c.j] += 1;
    }
    let l = s.pbox.l;
    let mut seen = vec![false; n];
    let mut u = vec![[0.0; 3]; n];
    let mut best = (0usize, [0.0; 3], [false; 3]);
    let mut queue = Vec::new();
    for root in 0..n {
        if seen[root] || deg[root] == deg[root + 1] {
            continue;
        }
        seen[root] = true;
        u[root] = [s.pos[root][0], s.pos[root][1], s.pos[root][2]];
        queue.clear();
        queue.push(root);
        let mut head = 0;
        let mut wraps = [false; 3];
        let (mut lo, mut hi) = (u[root], u[root]);
        while head < queue.len() {
            let i = queue[head];
            head += 1;
            for &(j, b) in &adj[deg[i] as usize..deg[i + 1] as usize] {
                let j = j as usize;
                let want = [u[i][0] - b[0], u[i][1] - b[1], u[i][2] - b[2]];
                if seen[j] {
                    for a in 0..3 {
                        if ((want[a] - u[j][a]) / l[a]).round() != 0.0 {
                            wraps[a] = true;
                        }
                    }
                } else {
                    seen[j] = true;
                    u[j] = want;
                    for a in 0..3 {
                        lo[a] = lo[a].min(want[a]);
                        hi[a] = hi[a].max(want[a]);
                    }
                    queue.push(j);
                }
            }
        }
        if queue.len() > best.0 {
            let extent = std::array::from_fn(|a| {
                if wraps[a] {
                    1.0
                } else {
                    ((hi[a] - lo[a]) / l[a]).min(1.0)
                }
            });
            best = (queue.len(), extent, wraps);
        }
    }
    let (cluster_size, extent, wraps) = best;
    let class = match wraps.iter().filter(|&&w| w).count() {
        0 => JamClass::Unjammed,
        3 => JamClass::ShearJammed,
        _ => JamClass::Fragile,
    };
    Percolation {
        kappa,
        mean_force,
        strong_contacts: strong.len(),
        cluster_size,
        extent,
        wraps,
        class,
    }
}
