//! The passes one `f64` at a time: the reference the vector paths are tested against, the
//! tails of the vector pair pass, and the whole engine on machines without AVX.

use super::lanes::min_image;
use super::{acceleration, Closing, Drift, DriftLanes, DriftReport, Gather, PairParams};
use crate::dem::contact::{kick, Edges, Law};
use crate::dem::neighbor::NEGATED;
use crate::dem::pbox::norm2;

pub(crate) fn scalar_drift(
    pos: &mut [[f64; 4]],
    vel: &mut [[f64; 3]],
    acc: &[[f64; 3]],
    vest: &mut [[f64; 4]],
    reference: Option<&[[f64; 3]]>,
    d: &Drift,
) -> DriftReport {
    let bx = &d.bx;
    let lanes: [DriftLanes<f64>; 3] = std::array::from_fn(|c| DriftLanes {
        dt: d.dt[c],
        h: d.h,
        h_est: d.h_est,
        scale: d.scale[c],
        edge: bx.l[c],
    });
    let mut ok = true;
    let mut v2max: f64 = 0.0;
    let mut d2max: f64 = 0.0;
    let mut dxmax: f64 = 0.0;
    let n = pos.len().min(vel.len()).min(acc.len()).min(vest.len());
    for k in 0..n {
        let (x, vk, ak, ve) = (&mut pos[k], &mut vel[k], acc[k], &mut vest[k]);
        for c in 0..3 {
            let (v, dx, xc, vc) = lanes[c].step(x[c], vk[c], ak[c]);
            ok &= dx.abs() <= d.max_move;
            dxmax = dxmax.max(dx.abs());
            (vk[c], x[c], ve[c]) = (v, xc, vc);
        }
        v2max = v2max.max(norm2([ve[0], ve[1], ve[2]]));
        if let Some(r) = reference {
            let s0 = r[k];
            let mut dd = [0.0; 3];
            for c in 0..3 {
                let l = bx.l[c];
                dd[c] = min_image(x[c] - s0[c] * l, l, 0.5 * l, -0.5 * l);
            }
            d2max = d2max.max(norm2(dd));
        }
    }
    DriftReport {
        ok,
        v2max,
        d2max,
        dxmax,
    }
}

/// The end of a particle's force loop: the acceleration from its summed pair force `f`
/// and the closing kick; false if the acceleration is not finite.
#[inline(always)]
pub(crate) fn finish_particle(
    f: [f64; 3],
    vest: [f64; 4],
    inv_mass: f64,
    c: &Closing,
    a_out: &mut [f64; 3],
    v_out: &mut [f64; 3],
) -> bool {
    let a = std::array::from_fn(|d| acceleration(f[d], vest[d], c.gamma_b, inv_mass));
    c.close(a, a_out, v_out)
}

pub(crate) fn scalar_gather(
    g: &Gather,
    first: usize,
    acc: &mut [[f64; 3]],
    vel: &mut [[f64; 3]],
) -> bool {
    let (off, entry_pair, pair_force) = (g.off, g.entry_pair, g.pair_force);
    let mut ok = true;
    for (kk, (a_out, v_out)) in acc.iter_mut().zip(vel.iter_mut()).enumerate() {
        let i = first + kk;
        let mut f = [0.0; 3];
        for &e in &entry_pair[off[i] as usize..off[i + 1] as usize] {
            let fc = pair_force[(e & !NEGATED) as usize];
            // Negation by flipping the sign bit: no branch, same bits.
            let flip = ((e & NEGATED) as u64) << 32;
            for d in 0..3 {
                f[d] += f64::from_bits(fc[d].to_bits() ^ flip);
            }
        }
        ok &= finish_particle(f, g.vest[i], g.inv_mass[i], &g.closing, a_out, v_out);
    }
    ok
}

/// One pair's force on i by the force loop's law ([`kick`]); false where it failed.
#[inline(always)]
pub(crate) fn pair_kick(
    xi: [f64; 4],
    xj: [f64; 4],
    vi: [f64; 4],
    vj: [f64; 4],
    edges: &Edges<f64>,
    law: &Law<f64>,
) -> ([f64; 3], bool) {
    let (f, bad) = kick(
        xi,
        xj,
        [vi[0], vi[1], vi[2]],
        [vj[0], vj[1], vj[2]],
        edges,
        law,
    );
    (f, !bad)
}

pub(crate) fn scalar_pass(
    pairs: &[[u32; 2]],
    pos: &[[f64; 4]],
    vel: &[[f64; 4]],
    out: &mut [[f64; 3]],
    p: &PairParams,
) -> bool {
    let edges = Edges::of(&p.bx);
    let mut ok = true;
    for (f, &[i, j]) in out.iter_mut().zip(pairs) {
        let (i, j) = (i as usize, j as usize);
        let (fc, good) = pair_kick(pos[i], pos[j], vel[i], vel[j], &edges, &p.law);
        ok &= good;
        *f = fc;
    }
    ok
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lanes_min_image_and_wrap_are_the_boxs() {
        // The box's own methods are the generic ones at one lane; their edge cases.
        let l = 2.0;
        assert_eq!(min_image(1.5, l, 1.0, -1.0), -0.5);
        assert_eq!(min_image(-1.5, l, 1.0, -1.0), 0.5);
        assert_eq!(min_image(1.0, l, 1.0, -1.0), 1.0);
        assert_eq!(super::super::lanes::wrap(-1e-17, l), 0.0);
        assert_eq!(super::super::lanes::wrap(2.0, l), 0.0);
        assert_eq!(super::super::lanes::wrap(-0.5, l), 1.5);
        assert!(super::super::lanes::wrap(f64::NAN, l).is_nan());
    }
}
