//! Contact numbers: C* = M₄/N₄ over the particles with at least 4 contacts, f_NR = N₄/N and
//! C = M₄/N (= C*·f_NR), as the paper defines them (one pass); optionally the iterative
//! removal of rattlers, where contacts with removed particles stop counting.

use serde::{Deserialize, Serialize};

use crate::dem::Contact;

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RattlerRule {
    /// The paper's definition: one pass over the contact counts.
    #[default]
    Single,
    /// Remove particles with fewer than 4 contacts until none is left.
    Iterative,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Coordination {
    pub n: usize,
    pub contacts: usize,
    /// Particles with at least 4 contacts (non-rattlers).
    pub n4: usize,
    /// Contacts of the non-rattlers, each counted at both ends it has among them.
    pub m4: usize,
    /// C* = M₄/N₄, undefined (None) without non-rattlers.
    pub c_star: Option<f64>,
    pub f_nr: f64,
    /// C = M₄/N.
    pub c: f64,
    /// Mean contacts per particle over all particles, 2·contacts/N.
    pub z: f64,
}

/// Contact count of every particle (storage order).
pub fn counts(n: usize, contacts: &[Contact]) -> Vec<u32> {
    let mut k = vec![0u32; n];
    for c in contacts {
        k[c.i] += 1;
        k[c.j] += 1;
    }
    k
}

pub fn coordination(n: usize, contacts: &[Contact], rule: RattlerRule) -> Coordination {
    let mut k = counts(n, contacts);
    if rule == RattlerRule::Iterative {
        let mut alive = vec![true; n];
        loop {
            let mut changed = false;
            for i in 0..n {
                if alive[i] && k[i] < 4 {
                    alive[i] = false;
                    changed = true;
                }
            }
            if !changed {
                break;
            }
            k.iter_mut().for_each(|x| *x = 0);
            for c in contacts {
                if alive[c.i] && alive[c.j] {
                    k[c.i] += 1;
                    k[c.j] += 1;
                }
            }
            for i in 0..n {
                if !alive[i] {
                    k[i] = 0;
                }
            }
        }
    }
    let n4 = k.iter().filter(|&&x| x >= 4).count();
    let m4: usize = k.iter().filter(|&&x| x >= 4).map(|&x| x as usize).sum();
    Coordination {
        n,
        contacts: contacts.len(),
        n4,
        m4,
        c_star: (n4 > 0).then(|| m4 as f64 / n4 as f64),
        f_nr: n4 as f64 / n as f64,
        c: m4 as f64 / n as f64,
        z: 2.0 * contacts.len() as f64 / n as f64,
    }
}
