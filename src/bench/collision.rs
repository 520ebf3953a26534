//! A head-on binary collision against the linear spring-dashpot's analytic contact time and
//! restitution: the check every time step is held to (tests and `bench stability`).

use crate::dem::pbox::PeriodicBox;
use crate::dem::{state_from_particles, Engine, EngineConfig};
use crate::material::Material;

/// Head-on collision of radii r1, r2 approaching at relative speed `v`, the contact starting
/// `shift` further away (a phase within the step): the measured contact duration (overlap
/// zero crossings, linearly interpolated), restitution and largest overlap.
pub fn collide(m: &Material, r1: f64, r2: f64, v: f64, shift: f64) -> Result<Collision, String> {
    let l = 20e-3;
    let gap = 0.002 * m.r_min() + shift;
    let x1 = 0.5 * l - 0.5 * (r1 + r2 + gap);
    let x2 = x1 + r1 + r2 + gap;
    let st = state_from_particles(
        m.clone(),
        PeriodicBox::cube(l),
        vec![[x1, 0.5 * l, 0.5 * l, r1], [x2, 0.5 * l, 0.5 * l, r2]],
        vec![[0.5 * v, 0.0, 0.0], [-0.5 * v, 0.0, 0.0]],
        0,
    );
    let mut e = Engine::new(st, EngineConfig::default()).map_err(|x| x.to_string())?;
    let dt = e.dt();
    let overlap = |e: &Engine| {
        let p = &e.state().pos;
        p[0][3] + p[1][3] - (p[1][0] - p[0][0])
    };
    let rel_v = |e: &Engine| e.state().vel[0][0] - e.state().vel[1][0];
    let v_before = rel_v(&e);
    let (mut t_on, mut t_off) = (None, None);
    let mut prev = overlap(&e);
    let mut largest: f64 = 0.0;
    let l0 = e.state().pbox.l;
    for _ in 0..100_000 {
        e.step_to(l0).map_err(|x| x.to_string())?;
        let now = overlap(&e);
        largest = largest.max(now);
        let t = e.state().time;
        if prev <= 0.0 && now > 0.0 && t_on.is_none() {
            t_on = Some(t - dt * now / (now - prev));
        }
        if prev > 0.0 && now <= 0.0 && t_on.is_some() {
            t_off = Some(t - dt * now / (now - prev));
            break;
        }
        prev = now;
    }
    // The last kick window may reach past the end of the contact: let it close.
    for _ in 0..3 {
        e.step_to(l0).map_err(|x| x.to_string())?;
    }
    let (Some(on), Some(off)) = (t_on, t_off) else {
        return Err("the particles never separated within 10⁵ steps".into());
    };
    Ok(Collision {
        contact_time: off - on,
        restitution: -rel_v(&e) / v_before,
        largest_overlap: largest,
    })
}

#[derive(Clone, Copy, Debug)]
pub struct Collision {
    pub contact_time: f64,
    pub restitution: f64,
    pub largest_overlap: f64,
}

/// Worst relative errors of contact time, restitution and largest overlap (against the
/// undamped amplitude bound v/ω, which the damped overlap stays below) over several phases of
/// the contact start within a step.
pub fn worst_errors(m: &Material, r1: f64, r2: f64, v: f64) -> Result<CollisionErrors, String> {
    let (m1, m2) = (m.mass(r1), m.mass(r2));
    let m_red = m1 * m2 / (m1 + m2);
    let (tc0, e0) = (m.contact_time_for(m_red), m.restitution_for(m_red));
    let mut w = CollisionErrors::default();
    for phase in [0.0, 0.25, 0.5, 0.75] {
        let c = collide(m, r1, r2, v, phase * v * m.dt())?;
        w.contact_time = w.contact_time.max((c.contact_time / tc0 - 1.0).abs());
        w.restitution = w.restitution.max((c.restitution / e0 - 1.0).abs());
        w.overlap_over_bound = w
            .overlap_over_bound
            .max(c.largest_overlap / (v * (m_red / m.k).sqrt()));
    }
    Ok(w)
}

#[derive(Clone, Copy, Debug, Default)]
pub struct CollisionErrors {
    pub contact_time: f64,
    pub restitution: f64,
    /// Largest overlap / (v·√(m_red/k)), the undamped spring's amplitude: below 1.
    pub overlap_over_bound: f64,
}
