//! The material of the paper's §2: soft, frictionless, polydisperse spheres with a linear
//! visco-elastic normal contact and a background (viscous) damping.
//!
//! All quantities are SI. The defaults are the paper's: k = 1e8 kg/s², γ = 1 kg/s,
//! γ_b = 0.1 kg/s, ρ = 2000 kg/m³, ⟨r⟩ = 1 mm, w = r_max/r_min = 3, dt = t_c/50.

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Invalid material or derived time step.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MaterialError {
    #[error("material: {name} = {value} is invalid: {why}")]
    Invalid {
        name: &'static str,
        value: f64,
        why: &'static str,
    },
    #[error(
        "material: dt/t_c = {dt_over_tc} gives dt = {dt:.4e} s, above the stability limit \
         2/ω = {limit:.4e} s of the stiffest pair (dt/t_c must be below {max_ratio:.4})"
    )]
    Unstable {
        dt_over_tc: f64,
        dt: f64,
        limit: f64,
        max_ratio: f64,
    },
    #[error(
        "material: the contact of the smallest pair is overdamped (γ = {gamma} kg/s ≥ \
         2·sqrt(k·m_red) = {critical:.4e} kg/s): t_c is undefined"
    )]
    Overdamped { gamma: f64, critical: f64 },
}

/// Material parameters. `dt_over_tc` is the integration time step in units of the contact
/// time of the two smallest particles (the group's choice is 1/50).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Material {
    /// Normal contact stiffness k [kg/s²].
    pub k: f64,
    /// Normal contact viscosity γ [kg/s].
    pub gamma: f64,
    /// Background damping γ_b [kg/s] on each particle's velocity relative to the affine flow.
    pub gamma_b: f64,
    /// Particle material density ρ [kg/m³].
    pub rho: f64,
    /// Mean radius ⟨r⟩ [m].
    pub r_mean: f64,
    /// Polydispersity w = r_max / r_min (≥ 1), radii uniform in [r_min, r_max].
    pub w: f64,
    /// Time step as a fraction of t_c.
    pub dt_over_tc: f64,
    /// Coulomb friction with a tangential spring (the paper's spheres have none: its
    /// question (iv)). Absent, and not written, for the frictionless material, so its
    /// states and keys keep their bytes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub friction: Option<Friction>,
    /// The normal law: the paper's linear spring-dashpot (`"hooke"`, the default, not
    /// written, so its states and keys keep their bytes) or Hertz's (`{ hertz = { … } }`).
    #[serde(default, skip_serializing_if = "NormalLaw::is_hooke")]
    pub normal: NormalLaw,
}

/// The normal contact law.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase", deny_unknown_fields)]
pub enum NormalLaw {
    /// f = k·δ + γ·δ̇ (the paper's).
    #[default]
    Hooke,
    Hertz(Hertz),
}

impl NormalLaw {
    pub fn is_hooke(&self) -> bool {
        matches!(self, NormalLaw::Hooke)
    }

    /// α of the elastic force f ∝ δ^α: 1 for Hooke, 3/2 for Hertz (the power of the strain
    /// in the pressure near jamming, which the φ_J fit uses).
    pub fn force_exponent(&self) -> f64 {
        match self {
            NormalLaw::Hooke => 1.0,
            NormalLaw::Hertz(_) => 1.5,
        }
    }

    pub fn hertz(&self) -> Option<Hertz> {
        match self {
            NormalLaw::Hertz(h) => Some(*h),
            NormalLaw::Hooke => None,
        }
    }
}

/// Hertz's elastic spheres with the viscoelastic damping of Brilliantov et al. (1996), as
/// LAMMPS's `pair granular … hertz/material E η ν … damping viscoelastic`:
/// f = (4/3)E*·a·δ + η·m_eff·a·δ̇ with the contact radius a = √(R_eff·δ), E* = E/(2(1−ν²))
/// for two spheres of one material, R_eff = r_i r_j/(r_i + r_j), m_eff likewise. Its
/// restitution falls with the impact speed, as a viscoelastic sphere's does.
///
/// Its stiffness grows with the overlap, so the time step follows the contact time at the
/// largest overlap the user expects (`max_overlap`, as a fraction of r_min, for the two
/// smallest particles): t_c is the duration of their undamped collision that reaches it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Hertz {
    /// Young's modulus E [Pa].
    pub youngs: f64,
    /// Poisson's ratio ν.
    pub poisson: f64,
    /// The viscoelastic damping η [1/(m·s)] (LAMMPS's `damping viscoelastic` coefficient).
    #[serde(default)]
    pub damping: f64,
    /// The largest overlap expected, δ_max/r_min, at which t_c (so dt) is taken.
    pub max_overlap: f64,
}

/// t_c·v₀/δ_max of an undamped Hertz collision: 2∫₀¹ du/√(1 − u^{5/2}) = (4/5)·B(2/5, 1/2).
pub const HERTZ_DURATION: f64 = 2.943_275_184_324_705;

/// The tangential contact: a linear spring of stiffness k_t = `kt_over_kn`·k on the
/// accumulated tangential displacement ξ (kept per contact, rotated into the tangent plane
/// each step), a dashpot γ_t = `damping_t_over_n`·γ on the tangential velocity of the
/// contact point, and a Coulomb cap |f_t| ≤ μ·|f_n| (f_n with its dashpot). A sliding
/// contact's spring is reset to the cap, as LAMMPS's `tangential linear_history` does
/// (Luding 2008, eq. 17; LAMMPS `pair granular`). The moment of inertia is a solid
/// sphere's, 2/5·m·r².
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Friction {
    pub mu: f64,
    #[serde(default = "kt_over_kn")]
    pub kt_over_kn: f64,
    #[serde(default = "damping_t_over_n")]
    pub damping_t_over_n: f64,
}

/// k_t/k = 2/7: the tangential and normal oscillations of a sticking contact between
/// solid spheres then have the same period (Luding 2008), the common DEM choice.
fn kt_over_kn() -> f64 {
    2.0 / 7.0
}

fn damping_t_over_n() -> f64 {
    0.0
}

impl Default for Material {
    fn default() -> Self {
        Material {
            k: 1e8,
            gamma: 1.0,
            gamma_b: 0.1,
            rho: 2000.0,
            r_mean: 1e-3,
            w: 3.0,
            dt_over_tc: 1.0 / 50.0,
            friction: None,
            normal: NormalLaw::Hooke,
        }
    }
}

impl Material {
    /// Checks every parameter and the stability of the derived time step.
    pub fn validate(&self) -> Result<(), MaterialError> {
        let positive = |name: &'static str, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(MaterialError::Invalid {
                    name,
                    value,
                    why: "must be finite and positive",
                })
            }
        };
        let non_negative = |name: &'static str, value: f64| {
            if value.is_finite() && value >= 0.0 {
                Ok(())
            } else {
                Err(MaterialError::Invalid {
                    name,
                    value,
                    why: "must be finite and non-negative",
                })
            }
        };
        positive("k", self.k)?;
        non_negative("gamma", self.gamma)?;
        non_negative("gamma_b", self.gamma_b)?;
        positive("rho", self.rho)?;
        positive("r_mean", self.r_mean)?;
        positive("dt_over_tc", self.dt_over_tc)?;
        if !(self.w.is_finite() && self.w >= 1.0) {
            return Err(MaterialError::Invalid {
                name: "w",
                value: self.w,
                why: "polydispersity r_max/r_min must be finite and at least 1",
            });
        }
        if let Some(f) = &self.friction {
            f.validate()?;
        }
        if let Some(h) = self.normal.hertz() {
            h.validate()?;
            let d = Material::default();
            for (name, value, default) in [("k", self.k, d.k), ("gamma", self.gamma, d.gamma)] {
                if value != default {
                    return Err(MaterialError::Invalid {
                        name,
                        value,
                        why: "k and gamma are the Hooke contact's, whose contact time would set \
                              dt; a Hertz material's stiffness, damping and dt follow \
                              normal.hertz (youngs, poisson, damping, max_overlap): leave k and \
                              gamma out",
                    });
                }
            }
            return self.check_stable();
        }
        let m_red = self.reduced_mass_smallest();
        let critical = 2.0 * (self.k * m_red).sqrt();
        if self.gamma >= critical {
            return Err(MaterialError::Overdamped {
                gamma: self.gamma,
                critical,
            });
        }
        self.check_stable()
    }

    fn check_stable(&self) -> Result<(), MaterialError> {
        let limit = self.stability_limit();
        let dt = self.dt();
        if dt >= limit {
            return Err(MaterialError::Unstable {
                dt_over_tc: self.dt_over_tc,
                dt,
                limit,
                max_ratio: limit / self.contact_time(),
            });
        }
        Ok(())
    }

    pub fn r_min(&self) -> f64 {
        self.r_mean * 2.0 / (1.0 + self.w)
    }

    pub fn r_max(&self) -> f64 {
        self.r_mean * 2.0 * self.w / (1.0 + self.w)
    }

    pub fn mass(&self, r: f64) -> f64 {
        self.rho * 4.0 / 3.0 * PI * r * r * r
    }

    fn reduced_mass_smallest(&self) -> f64 {
        self.mass(self.r_min()) / 2.0
    }

    /// Contact time of the linear spring-dashpot for reduced mass `m_red`.
    pub fn contact_time_for(&self, m_red: f64) -> f64 {
        let omega0_sq = self.k / m_red;
        let eta = self.gamma / (2.0 * m_red);
        PI / (omega0_sq - eta * eta).sqrt()
    }

    /// Normal restitution coefficient of the linear spring-dashpot for reduced mass `m_red`.
    pub fn restitution_for(&self, m_red: f64) -> f64 {
        let eta = self.gamma / (2.0 * m_red);
        (-eta * self.contact_time_for(m_red)).exp()
    }

    /// The restitution of the two smallest particles: for Hertz (whose restitution falls
    /// with the impact speed) at the speed whose undamped collision reaches `max_overlap`,
    /// by integrating m_red·δ̈ = −K·δ^{3/2} − η·m_red·√R_eff·√δ·δ̇ (RK4, t_c/20000 steps).
    pub fn restitution_smallest(&self) -> f64 {
        let m_red = self.reduced_mass_smallest();
        let Some(h) = self.normal.hertz() else {
            return self.restitution_for(m_red);
        };
        let sqrt_r = (0.5 * self.r_min()).sqrt();
        let kk = h.stiffness() * sqrt_r;
        let d = h.max_overlap * self.r_min();
        let v0 = (0.8 * kk * d.powf(2.5) / m_red).sqrt();
        let acc = |x: f64, v: f64| {
            let x = x.max(0.0);
            -kk / m_red * x * x.sqrt() - h.damping * sqrt_r * x.sqrt() * v
        };
        let dt = self.contact_time() / 20000.0;
        let (mut x, mut v) = (0.0, v0);
        for _ in 0..200_000 {
            let (k1x, k1v) = (v, acc(x, v));
            let (k2x, k2v) = (
                v + 0.5 * dt * k1v,
                acc(x + 0.5 * dt * k1x, v + 0.5 * dt * k1v),
            );
            let (k3x, k3v) = (
                v + 0.5 * dt * k2v,
                acc(x + 0.5 * dt * k2x, v + 0.5 * dt * k2v),
            );
            let (k4x, k4v) = (v + dt * k3v, acc(x + dt * k3x, v + dt * k3v));
            x += dt / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
            v += dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
            if x <= 0.0 && v < 0.0 {
                return -v / v0;
            }
        }
        f64::NAN
    }

    /// t_c of the two smallest particles (0.2279 µs for the paper's material). For Hertz,
    /// the duration of their undamped collision whose overlap peaks at `max_overlap`·r_min:
    /// HERTZ_DURATION·δ_max/v₀ with ½m_red·v₀² = (2/5)·K·δ_max^{5/2}, K = (4/3)E*√R_eff.
    pub fn contact_time(&self) -> f64 {
        let m_red = self.reduced_mass_smallest();
        match self.normal.hertz() {
            None => self.contact_time_for(m_red),
            Some(h) => {
                let d = h.max_overlap * self.r_min();
                let kk = h.stiffness() * (0.5 * self.r_min()).sqrt();
                let v0 = (0.8 * kk * d.powf(2.5) / m_red).sqrt();
                HERTZ_DURATION * d / v0
            }
        }
    }

    /// The stiffness that sets the scales of stress and energy: k for Hooke; for Hertz
    /// dF/dδ of the two smallest particles at the largest expected overlap,
    /// (3/2)·K·√δ_max (the stiffness whose period bounds dt).
    pub fn stiffness(&self) -> f64 {
        match self.normal.hertz() {
            None => self.k,
            Some(h) => {
                let d = h.max_overlap * self.r_min();
                1.5 * h.stiffness() * (0.5 * self.r_min() * d).sqrt()
            }
        }
    }

    pub fn dt(&self) -> f64 {
        self.dt_over_tc * self.contact_time()
    }

    /// 2/ω of the stiffest mode of the smallest pair: the explicit integrator's stability
    /// limit. With friction the sticking contact's tangential mode, of stiffness k_t on the
    /// effective mass m_red/(1 + m_red·r²/I_red) = 2/7·m_red (solid spheres), can be the
    /// faster one.
    /// For Hertz, the normal mode at the largest expected overlap ([`Material::stiffness`]).
    pub fn stability_limit(&self) -> f64 {
        let m_red = self.reduced_mass_smallest();
        let k = self.stiffness();
        let tangential = self
            .friction
            .map_or(0.0, |f| f.kt_over_kn * k / (2.0 / 7.0 * m_red));
        2.0 / (k / m_red).max(tangential).sqrt()
    }

    /// The tangential spring's stiffness k_t = `kt_over_kn`·[`Material::stiffness`] (for
    /// Hertz a constant, as LAMMPS's `linear_history` keeps it).
    pub fn tangential_stiffness(&self) -> Option<f64> {
        self.friction.map(|f| f.kt_over_kn * self.stiffness())
    }

    /// The moment of inertia of a solid sphere of radius `r`, 2/5·m·r².
    pub fn inertia(&self, r: f64) -> f64 {
        0.4 * self.mass(r) * r * r
    }

    /// Radii uniform in [r_min, r_max] from `uniform` draws in [0, 1): one multiply-add per
    /// radius, no platform math functions, so a platform-independent stream (the engine's
    /// RNG) gives the same radii everywhere.
    pub fn sample_radii(&self, n: usize, mut uniform: impl FnMut() -> f64) -> Vec<f64> {
        let (lo, hi) = (self.r_min(), self.r_max());
        (0..n).map(|_| lo + (hi - lo) * uniform()).collect()
    }

    /// Expected particle volume ⟨4/3 π r³⟩ for radii uniform in [r_min, r_max].
    pub fn mean_particle_volume(&self) -> f64 {
        let (a, b) = (self.r_min(), self.r_max());
        let mean_r3 = if b > a {
            (b.powi(4) - a.powi(4)) / (4.0 * (b - a))
        } else {
            a * a * a
        };
        4.0 / 3.0 * PI * mean_r3
    }
}

impl Hertz {
    /// (4/3)·E* with E* = E/(2(1 − ν²)): the force is this times a·δ [Pa].
    pub fn stiffness(&self) -> f64 {
        4.0 / 3.0 * self.youngs / (2.0 * (1.0 - self.poisson * self.poisson))
    }

    pub fn validate(&self) -> Result<(), MaterialError> {
        let bad = |name, value, why| Err(MaterialError::Invalid { name, value, why });
        if !(self.youngs.is_finite() && self.youngs > 0.0) {
            return bad(
                "normal.hertz.youngs",
                self.youngs,
                "Young's modulus must be finite and positive",
            );
        }
        if !(self.poisson > -1.0 && self.poisson < 0.5) {
            return bad(
                "normal.hertz.poisson",
                self.poisson,
                "Poisson's ratio of an isotropic elastic solid lies in (-1, 0.5)",
            );
        }
        if !(self.damping.is_finite() && self.damping >= 0.0) {
            return bad(
                "normal.hertz.damping",
                self.damping,
                "the viscoelastic damping must be finite and non-negative",
            );
        }
        if !(self.max_overlap > 0.0 && self.max_overlap <= 0.5) {
            return bad(
                "normal.hertz.max_overlap",
                self.max_overlap,
                "the largest expected overlap δ_max/r_min, which sets t_c and dt, must lie in \
                 (0, 0.5]",
            );
        }
        Ok(())
    }
}

impl Friction {
    /// μ ≥ 0, k_t/k in (0, 1], γ_t/γ ≥ 0, each refused with the reason.
    pub fn validate(&self) -> Result<(), MaterialError> {
        if !(self.mu.is_finite() && self.mu >= 0.0) {
            return Err(MaterialError::Invalid {
                name: "friction.mu",
                value: self.mu,
                why: "the Coulomb coefficient must be finite and non-negative",
            });
        }
        if !(self.kt_over_kn > 0.0 && self.kt_over_kn <= 1.0) {
            return Err(MaterialError::Invalid {
                name: "friction.kt_over_kn",
                value: self.kt_over_kn,
                why: "the tangential stiffness ratio k_t/k must lie in (0, 1]",
            });
        }
        if !(self.damping_t_over_n.is_finite() && self.damping_t_over_n >= 0.0) {
            return Err(MaterialError::Invalid {
                name: "friction.damping_t_over_n",
                value: self.damping_t_over_n,
                why: "the tangential damping ratio γ_t/γ must be finite and non-negative",
            });
        }
        Ok(())
    }
}

/// The derived quantities of a material, for `memjam material`.
#[derive(Clone, Debug, Serialize)]
pub struct Derived {
    pub r_min: f64,
    pub r_max: f64,
    pub m_min: f64,
    pub m_max: f64,
    pub t_c: f64,
    pub dt: f64,
    pub dt_over_tc: f64,
    pub stability_limit_dt: f64,
    pub restitution_smallest_pair: f64,
}

impl Derived {
    pub fn of(m: &Material) -> Derived {
        let (r_min, r_max) = (m.r_min(), m.r_max());
        Derived {
            r_min,
            r_max,
            m_min: m.mass(r_min),
            m_max: m.mass(r_max),
            t_c: m.contact_time(),
            dt: m.dt(),
            dt_over_tc: m.dt_over_tc,
            stability_limit_dt: m.stability_limit(),
            restitution_smallest_pair: m.restitution_smallest(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::rng::Rng;

    #[test]
    fn paper_contact_time() {
        let m = Material::default();
        m.validate().unwrap();
        assert!((m.r_min() - 0.5e-3).abs() < 1e-15);
        assert!((m.r_max() - 1.5e-3).abs() < 1e-15);
        // The paper quotes t_c = 0.2279 µs.
        assert!(
            (m.contact_time() * 1e6 - 0.2279).abs() < 5e-5,
            "{}",
            m.contact_time()
        );
    }

    #[test]
    fn rejects_bad_values() {
        let bad = |f: fn(&mut Material)| {
            let mut m = Material::default();
            f(&mut m);
            m.validate().unwrap_err()
        };
        assert!(matches!(
            bad(|m| m.w = 0.5),
            MaterialError::Invalid { name: "w", .. }
        ));
        assert!(matches!(
            bad(|m| m.k = -1.0),
            MaterialError::Invalid { name: "k", .. }
        ));
        assert!(matches!(
            bad(|m| m.rho = 0.0),
            MaterialError::Invalid { name: "rho", .. }
        ));
        assert!(matches!(
            bad(|m| m.gamma = f64::NAN),
            MaterialError::Invalid { name: "gamma", .. }
        ));
        assert!(matches!(
            bad(|m| m.dt_over_tc = 0.7),
            MaterialError::Unstable { .. }
        ));
        assert!(matches!(
            bad(|m| m.gamma = 1e5),
            MaterialError::Overdamped { .. }
        ));
    }

    #[test]
    fn a_hertz_material_is_read_from_toml_and_its_bad_values_are_named() {
        let parse = |t: &str| toml::from_str::<Material>(t).map_err(|e| e.to_string());
        let ok = "normal = { hertz = { youngs = 1e9, poisson = 0.3, max_overlap = 0.05 } }";
        let m = parse(ok).unwrap();
        m.validate().unwrap();
        let h = m.normal.hertz().unwrap();
        assert_eq!(h.damping, 0.0);
        // Its t_c is the smallest pair's collision that peaks at δ_max, its stiffness the
        // slope there, and the step stays far inside the stability limit.
        assert!(m.contact_time() > 0.0 && m.dt() < 0.2 * m.stability_limit());
        let default_bytes = serde_json::to_string(&Material::default()).unwrap();
        assert!(!default_bytes.contains("normal"), "{default_bytes}");
        let refused = |t: &str, name: &str| {
            let e = parse(t)
                .and_then(|m| m.validate().map_err(|e| e.to_string()))
                .unwrap_err();
            assert!(e.contains(name), "{t}: {e}");
        };
        refused(&format!("k = 2e8\n{ok}"), "k = 200000000");
        refused(&format!("gamma = 3.0\n{ok}"), "gamma = 3");
        refused(
            "normal = { hertz = { youngs = 1e9, poisson = 0.5, max_overlap = 0.05 } }",
            "normal.hertz.poisson",
        );
        refused(
            "normal = { hertz = { youngs = -1.0, poisson = 0.3, max_overlap = 0.05 } }",
            "normal.hertz.youngs",
        );
        refused(
            "normal = { hertz = { youngs = 1e9, poisson = 0.3, max_overlap = 0.0 } }",
            "normal.hertz.max_overlap",
        );
        refused(
            "normal = { hertz = { youngs = 1e9, poisson = 0.3, damping = -1.0, max_overlap = 0.05 } }",
            "normal.hertz.damping",
        );
        refused(
            "normal = { hertz = { youngs = 1e9, poisson = 0.3 } }",
            "max_overlap",
        );
        refused(&format!("dt_over_tc = 0.7\n{ok}"), "stability limit");
        assert!(parse("normal = \"hooke\"").unwrap().normal.is_hooke());
        assert!(parse("normal = \"coulomb\"").is_err());
    }

    #[test]
    fn radii_in_range_and_reproducible() {
        let m = Material::default();
        let mut r7 = Rng::from_seed(7);
        let a = m.sample_radii(1000, || r7.uniform());
        let mut r7b = Rng::from_seed(7);
        let b = m.sample_radii(1000, || r7b.uniform());
        let mut r8 = Rng::from_seed(8);
        let c = m.sample_radii(1000, || r8.uniform());
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert!(a.iter().all(|&r| (m.r_min()..=m.r_max()).contains(&r)));
        let mean = a.iter().sum::<f64>() / a.len() as f64;
        assert!((mean - m.r_mean).abs() < 0.03 * m.r_mean, "{mean}");
    }
}
