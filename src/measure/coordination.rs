//! Contact numbers: C* = M₄/N₄ over the particles with at least 4 contacts, f_NR = N₄/N and
//! C = M₄/N (= C*·f_NR), as the paper defines them (one pass); optionally the iterative
//! removal of rattlers, where contacts with removed particles stop counting; or the
//! force-carrying backbone found by force and torque balance (`RattlerRule::Balance`, the
//! frictional material's rule), where N₄ and M₄ are the backbone's particles and contacts.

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
    /// Remove, until none is left, the particles whose contacts with the others left cannot
    /// hold them in force and torque balance with every force inside its Coulomb cone
    /// (`balanced`). A frictional state's rule: a frictional sphere may carry load on two
    /// contacts, a frictionless one needs four (d + 1) not in one hemisphere.
    Balance,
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

/// The contact numbers of particles with radii `radii` (storage order) under `rule`; `mu` is
/// the Coulomb coefficient the balance rule judges by (0 without friction).
pub fn coordination(
    radii: &[f64],
    contacts: &[Contact],
    rule: RattlerRule,
    mu: f64,
) -> Coordination {
    let n = radii.len();
    if rule == RattlerRule::Balance {
        return among(n, contacts, &backbone(radii, contacts, mu));
    }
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
    numbers(n, contacts.len(), n4, m4)
}

fn numbers(n: usize, contacts: usize, n4: usize, m4: usize) -> Coordination {
    Coordination {
        n,
        contacts,
        n4,
        m4,
        c_star: (n4 > 0).then(|| m4 as f64 / n4 as f64),
        f_nr: n4 as f64 / n as f64,
        c: m4 as f64 / n as f64,
        z: 2.0 * contacts as f64 / n as f64,
    }
}

/// The numbers of the particles marked `alive`, counting only contacts between two of them.
fn among(n: usize, contacts: &[Contact], alive: &[bool]) -> Coordination {
    let m4 = 2 * contacts.iter().filter(|c| alive[c.i] && alive[c.j]).count();
    numbers(n, contacts.len(), alive.iter().filter(|&&a| a).count(), m4)
}

/// The force-carrying backbone: `true` for the particles left once every particle whose
/// contacts with the others left cannot balance it (`balanced`) has been removed, again and
/// again until none is.
pub fn backbone(radii: &[f64], contacts: &[Contact], mu: f64) -> Vec<bool> {
    let n = radii.len();
    // Each particle's contacts: the partner, the inward unit direction (contact point →
    // centre) and the lever arm r − δ/2.
    let mut seen: Vec<Vec<(usize, V3, f64)>> = vec![Vec::new(); n];
    for c in contacts {
        let m = V3::from(c.branch).normalize();
        seen[c.i].push((c.j, m, radii[c.i] - 0.5 * c.overlap));
        seen[c.j].push((c.i, -m, radii[c.j] - 0.5 * c.overlap));
    }
    let mut alive = vec![true; n];
    let mut dirs = Vec::new();
    let mut arms = Vec::new();
    loop {
        let mut changed = false;
        for i in 0..n {
            if !alive[i] {
                continue;
            }
            dirs.clear();
            arms.clear();
            for &(j, m, a) in &seen[i] {
                if alive[j] {
                    dirs.push(m);
                    arms.push(a);
                }
            }
            if !balanced(&dirs, &arms, mu) {
                alive[i] = false;
                changed = true;
            }
        }
        if !changed {
            return alive;
        }
    }
}

type V3 = nalgebra::Vector3<f64>;

/// Whether forces at contacts with inward unit directions `dirs` (contact point → centre) and
/// lever arms `arms` can hold a sphere in force and torque balance, each force inside its
/// Coulomb cone (half-angle θ = atan μ about the inward direction), not all zero.
///
/// - Force balance fails exactly when one direction v has v·f > 0 for every admissible
///   force f, i.e. when all inward directions fit in an open cap of angular radius π/2 − θ
///   (without friction: in one open hemisphere) — `in_cap`.
/// - Torque: without friction every force is central. With friction and two contacts the
///   balance f₁ = −f₂, (p₁ − p₂) × f₁ = 0 puts both forces on the chord between the contact
///   points, which must lie inside both cones. With three or more the torque condition is
///   not tested (for spheres in general position it is met once the forces balance; a
///   linear program would decide it exactly).
/// - Without friction fewer than d + 1 = 4 contacts never hold (only in measure-zero
///   coplanar arrangements, which no finite-rate state keeps).
pub fn balanced(dirs: &[V3], arms: &[f64], mu: f64) -> bool {
    let k = dirs.len();
    if k < 2 || (mu == 0.0 && k < 4) {
        return false;
    }
    let theta = mu.atan();
    if in_cap(dirs, theta.sin()) {
        return false;
    }
    if k == 2 {
        // Contact points relative to the centre are p = −arm·m; f₀ = λu, f₁ = −λu on the
        // chord u, λ of either sign.
        let u = (dirs[1] * arms[1] - dirs[0] * arms[0]).normalize();
        let cos = theta.cos();
        let (a, b) = (u.dot(&dirs[0]), -u.dot(&dirs[1]));
        return (a >= cos && b >= cos) || (-a >= cos && -b >= cos);
    }
    true
}

/// Whether one unit v has v·m > s for every m of `dirs` (unit vectors): they fit in an open
/// cap of angular radius acos s. The largest min_m v·m is reached at the centre of the
/// smallest cap holding them all, fixed by one, two or three of them on its rim; those
/// centres are the candidates (a quick pass first: two directions further apart than the
/// cap's diameter fit in no cap).
fn in_cap(dirs: &[V3], s: f64) -> bool {
    const EPS: f64 = 1e-12;
    let k = dirs.len();
    // Further apart than 2·acos(s): m_a·m_b < cos(2·acos s) = 2s² − 1.
    let apart = 2.0 * s * s - 1.0;
    for a in 0..k {
        for b in a + 1..k {
            if dirs[a].dot(&dirs[b]) < apart - EPS {
                return false;
            }
        }
    }
    let holds = |v: V3| dirs.iter().all(|m| v.dot(m) > s + EPS);
    for a in 0..k {
        if holds(dirs[a]) {
            return true;
        }
        for b in a + 1..k {
            let mid = dirs[a] + dirs[b];
            if mid.norm() > EPS && holds(mid.normalize()) {
                return true;
            }
            for c in b + 1..k {
                let nrm = (dirs[b] - dirs[a]).cross(&(dirs[c] - dirs[a]));
                if nrm.norm() > EPS {
                    let v = nrm.normalize();
                    if holds(v) || holds(-v) {
                        return true;
                    }
                }
            }
        }
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    fn polar(theta_deg: f64, phi_deg: f64) -> V3 {
        let (t, p) = (theta_deg.to_radians(), phi_deg.to_radians());
        V3::new(t.sin() * p.cos(), t.sin() * p.sin(), t.cos())
    }

    #[test]
    fn two_contacts_hold_a_frictional_sphere_when_their_chord_is_inside_both_cones() {
        let arms = [1.0, 1.0];
        // Diametric contacts: the chord is the normal; any friction holds, none does not
        // (two frictionless contacts never make d + 1).
        let opposite = [polar(0.0, 0.0), polar(180.0, 0.0)];
        assert!(balanced(&opposite, &arms, 0.1));
        assert!(!balanced(&opposite, &arms, 0.0));
        // Inward directions 150° apart: with equal arms the chord makes 15° with each
        // normal, so μ = tan 15° = 0.2679 is the threshold.
        let bent = [polar(0.0, 0.0), polar(150.0, 40.0)];
        assert!(balanced(&bent, &arms, 0.27));
        assert!(!balanced(&bent, &arms, 0.26));
        // Unequal arms tilt the chord: with the second arm half the first, the chord makes
        // 9.9° with the first normal and 20.1° with the second, so 0.27 no longer holds.
        assert!(!balanced(&bent, &[1.0, 0.5], 0.27));
        // One contact never holds.
        assert!(!balanced(&opposite[..1], &arms[..1], 1e6));
    }

    #[test]
    fn force_balance_fails_when_the_contacts_fit_in_a_cap() {
        // Three inward directions 30° off one axis fit in a cap of radius 30°: the cones
        // (half-angle atan μ) reach the opposite side only when 30° ≥ 90° − atan μ, i.e.
        // μ ≥ tan 60° = 1.732.
        let three = [polar(30.0, 0.0), polar(30.0, 120.0), polar(30.0, 240.0)];
        let arms = [1.0; 4];
        assert!(!balanced(&three, &arms[..3], 1.7));
        assert!(balanced(&three, &arms[..3], 1.75));
        // Frictionless: a regular tetrahedron's directions balance; squashed into one
        // hemisphere (all 80° or less from the pole) they do not, though there are four.
        let t = 109.4712206;
        let tetra = [
            polar(0.0, 0.0),
            polar(t, 0.0),
            polar(t, 120.0),
            polar(t, 240.0),
        ];
        assert!(balanced(&tetra, &arms, 0.0));
        let squashed = [
            polar(0.0, 0.0),
            polar(80.0, 0.0),
            polar(80.0, 120.0),
            polar(80.0, 240.0),
        ];
        assert!(!balanced(&squashed, &arms, 0.0));
        // Four on the equator lie in a closed hemisphere but in no open one: their forces
        // balance (in the plane). Two of them lifted off it, they fit in an open one.
        let wide = [
            polar(90.0, 0.0),
            polar(90.0, 90.0),
            polar(90.0, 180.0),
            polar(90.0, 270.0),
        ];
        assert!(balanced(&wide, &arms, 0.0));
        let mut cap = wide;
        cap[2] = polar(80.0, 180.0);
        cap[3] = polar(80.0, 270.0);
        assert!(!balanced(&cap, &arms, 0.0));
    }

    fn contact(i: usize, j: usize, branch: V3) -> Contact {
        Contact {
            i,
            j,
            branch: [branch.x, branch.y, branch.z],
            overlap: 0.0,
            fnorm: 1.0,
            force: [0.0; 3],
            sliding: false,
        }
    }

    #[test]
    fn the_backbone_loses_what_leaned_on_its_rattlers() {
        // 0 sits between 1 and 2 (diametric contacts: balanced with friction), but 1 and 2
        // have one contact each: they go, and then 0 goes.
        let z = V3::new(0.0, 0.0, 2.0);
        let cs = [contact(0, 1, z), contact(2, 0, z)];
        assert_eq!(backbone(&[1.0; 3], &cs, 0.5), vec![false; 3]);
        let c = coordination(&[1.0; 3], &cs, RattlerRule::Balance, 0.5);
        assert_eq!((c.n4, c.m4, c.c_star, c.contacts), (0, 0, None, 2));
        // A ring of four, each touching its two neighbours diametrically through the
        // periodic image (branch ±z): every one balanced, all contacts count.
        let ring = [
            contact(0, 1, z),
            contact(1, 2, z),
            contact(2, 3, z),
            contact(3, 0, z),
        ];
        assert_eq!(backbone(&[1.0; 4], &ring, 0.5), vec![true; 4]);
        let c = coordination(&[1.0; 4], &ring, RattlerRule::Balance, 0.5);
        assert_eq!((c.n4, c.m4, c.c_star), (4, 8, Some(2.0)));
        // The paper's count calls them all rattlers.
        assert_eq!(
            coordination(&[1.0; 4], &ring, RattlerRule::Single, 0.5).n4,
            0
        );
    }
}
