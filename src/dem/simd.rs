//! The pair pass, four pairs at a time with AVX.
//!
//! Every lane performs exactly the IEEE operations of [`contact::kick_force`] in the same
//! order (no fused multiply-add, selects where the scalar code branches), so the vector and
//! scalar paths give the same bits; a test checks it on random pairs. Machines without AVX
//! use the scalar path.

use super::contact::kick_force;
use super::pbox::PeriodicBox;

/// Parameters of the pair pass shared by every pair.
#[derive(Clone, Copy)]
pub struct PairParams {
    pub bx: PeriodicBox,
    pub rate: [f64; 3],
    pub k: f64,
    pub gamma: f64,
    pub window: f64,
}

/// Forces of `pairs` into `out` (x, y, z, 0 per pair); false if some overlap exceeds the
/// smaller radius or a force is not finite.
pub fn pair_pass(
    pairs: &[[u32; 2]],
    pos: &[[f64; 4]],
    vel: &[[f64; 4]],
    out: &mut [[f64; 4]],
    p: &PairParams,
    use_simd: bool,
) -> bool {
    #[cfg(target_arch = "x86_64")]
    if use_simd {
        // SAFETY: callers pass use_simd only when AVX was detected at run time; every
        // index is bounds-checked before its load.
        return unsafe { avx::pair_pass(pairs, pos, vel, out, p) };
    }
    let _ = use_simd;
    scalar_pass(pairs, pos, vel, out, p)
}

pub fn simd_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

pub(crate) fn scalar_pass(
    pairs: &[[u32; 2]],
    pos: &[[f64; 4]],
    vel: &[[f64; 4]],
    out: &mut [[f64; 4]],
    p: &PairParams,
) -> bool {
    let mut ok = true;
    for (f, &[i, j]) in out.iter_mut().zip(pairs) {
        let (xi, xj) = (pos[i as usize], pos[j as usize]);
        let (vi, vj) = (vel[i as usize], vel[j as usize]);
        let (fc, overlap) = kick_force(
            &p.bx,
            xi,
            xj,
            [vi[0], vi[1], vi[2]],
            [vj[0], vj[1], vj[2]],
            p.rate,
            p.k,
            p.gamma,
            p.window,
        );
        ok &= overlap <= xi[3].min(xj[3]);
        ok &= fc.iter().all(|x| x.is_finite());
        *f = [fc[0], fc[1], fc[2], 0.0];
    }
    ok
}

#[cfg(target_arch = "x86_64")]
mod avx {
    use super::{scalar_pass, PairParams};
    use std::arch::x86_64::*;

    #[inline(always)]
    unsafe fn transpose(r: [__m256d; 4]) -> [__m256d; 4] {
        let t0 = _mm256_unpacklo_pd(r[0], r[1]);
        let t1 = _mm256_unpackhi_pd(r[0], r[1]);
        let t2 = _mm256_unpacklo_pd(r[2], r[3]);
        let t3 = _mm256_unpackhi_pd(r[2], r[3]);
        [
            _mm256_permute2f128_pd(t0, t2, 0x20),
            _mm256_permute2f128_pd(t1, t3, 0x20),
            _mm256_permute2f128_pd(t0, t2, 0x31),
            _mm256_permute2f128_pd(t1, t3, 0x31),
        ]
    }

    #[inline(always)]
    unsafe fn load4(a: &[[f64; 4]], idx: [usize; 4]) -> [__m256d; 4] {
        transpose([
            _mm256_loadu_pd(a[idx[0]].as_ptr()),
            _mm256_loadu_pd(a[idx[1]].as_ptr()),
            _mm256_loadu_pd(a[idx[2]].as_ptr()),
            _mm256_loadu_pd(a[idx[3]].as_ptr()),
        ])
    }

    #[target_feature(enable = "avx")]
    pub(super) unsafe fn pair_pass(
        pairs: &[[u32; 2]],
        pos: &[[f64; 4]],
        vel: &[[f64; 4]],
        out: &mut [[f64; 4]],
        p: &PairParams,
    ) -> bool {
        let n = pairs.len().min(out.len());
        let body = n / 4 * 4;
        let l: [__m256d; 3] = std::array::from_fn(|a| _mm256_set1_pd(p.bx.l[a]));
        let hi: [__m256d; 3] = std::array::from_fn(|a| _mm256_set1_pd(0.5 * p.bx.l[a]));
        let lo: [__m256d; 3] = std::array::from_fn(|a| _mm256_set1_pd(-0.5 * p.bx.l[a]));
        let rate: [__m256d; 3] = std::array::from_fn(|a| _mm256_set1_pd(p.rate[a]));
        let (k, gamma, window) = (
            _mm256_set1_pd(p.k),
            _mm256_set1_pd(p.gamma),
            _mm256_set1_pd(p.window),
        );
        let (zero, one, half) = (
            _mm256_setzero_pd(),
            _mm256_set1_pd(1.0),
            _mm256_set1_pd(0.5),
        );
        let sign = _mm256_set1_pd(-0.0);
        let inf = _mm256_set1_pd(f64::INFINITY);
        let mut bad = _mm256_setzero_pd();
        let mut q = 0;
        while q < body {
            let ii: [usize; 4] = std::array::from_fn(|t| pairs[q + t][0] as usize);
            let jj: [usize; 4] = std::array::from_fn(|t| pairs[q + t][1] as usize);
            assert!(ii
                .iter()
                .chain(&jj)
                .all(|&x| x < pos.len() && x < vel.len()));
            let xi = load4(pos, ii);
            let xj = load4(pos, jj);
            let vi = load4(vel, ii);
            let vj = load4(vel, jj);
            let mut d = [zero; 3];
            for a in 0..3 {
                let raw = _mm256_sub_pd(xi[a], xj[a]);
                let above = _mm256_cmp_pd(raw, hi[a], _CMP_GT_OQ);
                let below = _mm256_cmp_pd(raw, lo[a], _CMP_LT_OQ);
                let v = _mm256_blendv_pd(raw, _mm256_sub_pd(raw, l[a]), above);
                d[a] = _mm256_blendv_pd(v, _mm256_add_pd(raw, l[a]), below);
            }
            let r2 = _mm256_add_pd(
                _mm256_add_pd(_mm256_mul_pd(d[0], d[0]), _mm256_mul_pd(d[1], d[1])),
                _mm256_mul_pd(d[2], d[2]),
            );
            let dist = _mm256_sqrt_pd(r2);
            let inv = _mm256_div_pd(one, dist);
            let overlap = _mm256_sub_pd(_mm256_add_pd(xi[3], xj[3]), dist);
            let mut vr = [zero; 3];
            for a in 0..3 {
                vr[a] = _mm256_add_pd(_mm256_sub_pd(vi[a], vj[a]), _mm256_mul_pd(rate[a], d[a]));
            }
            let dot = _mm256_add_pd(
                _mm256_add_pd(_mm256_mul_pd(vr[0], d[0]), _mm256_mul_pd(vr[1], d[1])),
                _mm256_mul_pd(vr[2], d[2]),
            );
            let od = _mm256_mul_pd(_mm256_xor_pd(dot, sign), inv);
            let a = _mm256_mul_pd(_mm256_andnot_pd(sign, od), window);
            let w0 = _mm256_and_pd(_mm256_cmp_pd(overlap, zero, _CMP_GT_OQ), one);
            let straddle = _mm256_cmp_pd(
                _mm256_andnot_pd(sign, overlap),
                _mm256_mul_pd(half, a),
                _CMP_LT_OQ,
            );
            // Only a pair whose contact starts or ends in this kick window needs the
            // division; most groups of four have none.
            let w = if _mm256_movemask_pd(straddle) != 0 {
                let wt = _mm256_add_pd(half, _mm256_div_pd(overlap, a));
                _mm256_blendv_pd(w0, wt, straddle)
            } else {
                w0
            };
            let fnorm = _mm256_add_pd(
                _mm256_mul_pd(k, _mm256_max_pd(overlap, zero)),
                _mm256_mul_pd(_mm256_mul_pd(gamma, od), w),
            );
            let s = _mm256_mul_pd(fnorm, inv);
            let f = [
                _mm256_mul_pd(s, d[0]),
                _mm256_mul_pd(s, d[1]),
                _mm256_mul_pd(s, d[2]),
            ];
            // Lanes where the overlap exceeds the smaller radius, or any value is NaN or ±∞.
            let too_deep = _mm256_cmp_pd(overlap, _mm256_min_pd(xi[3], xj[3]), _CMP_NLE_UQ);
            bad = _mm256_or_pd(bad, too_deep);
            for c in f {
                let finite = _mm256_cmp_pd(_mm256_andnot_pd(sign, c), inf, _CMP_LT_OQ);
                bad = _mm256_or_pd(
                    bad,
                    _mm256_xor_pd(finite, _mm256_castsi256_pd(_mm256_set1_epi64x(-1))),
                );
            }
            let rows = super::avx::transpose([f[0], f[1], f[2], zero]);
            for t in 0..4 {
                _mm256_storeu_pd(out[q + t].as_mut_ptr(), rows[t]);
            }
            q += 4;
        }
        let ok_body = _mm256_movemask_pd(bad) == 0;
        let ok_tail = scalar_pass(&pairs[body..n], pos, vel, &mut out[body..n], p);
        ok_body && ok_tail
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::rng::Rng;

    #[test]
    fn vector_and_scalar_passes_give_the_same_bits() {
        if !simd_available() {
            return;
        }
        let mut rng = Rng::from_seed(17);
        let l = 12e-3;
        let n = 400;
        // Radii large enough that many random pairs overlap, cross the boundary, or have a
        // contact edge inside the kick window.
        let pos: Vec<[f64; 4]> = (0..n)
            .map(|_| {
                [
                    rng.range(0.0, l),
                    rng.range(0.0, l),
                    rng.range(0.0, l),
                    rng.range(0.5e-3, 1.5e-3),
                ]
            })
            .collect();
        let vel: Vec<[f64; 4]> = (0..n)
            .map(|_| {
                [
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                    0.0,
                ]
            })
            .collect();
        let mut pairs = Vec::new();
        for _ in 0..4001 {
            let i = rng.below(n as u64) as u32;
            let j = (i + 1 + rng.below(n as u64 - 1) as u32) % n as u32;
            pairs.push([i.min(j), i.max(j)]);
        }
        let p = PairParams {
            bx: PeriodicBox {
                l: [l, 1.1 * l, 0.9 * l],
            },
            rate: [3e3, -2e3, 1e3],
            k: 1e8,
            gamma: 1.0,
            window: 4.6e-5,
        };
        pairs.sort_unstable();
        let mut a = vec![[0.0; 4]; pairs.len()];
        let mut b = vec![[0.0; 4]; pairs.len()];
        let ok_a = scalar_pass(&pairs, &pos, &vel, &mut a, &p);
        let ok_b = pair_pass(&pairs, &pos, &vel, &mut b, &p, true);
        assert_eq!(ok_a, ok_b);
        let bits = |v: &[f64; 4]| v.map(f64::to_bits);
        let straddling = pairs.iter().zip(&a).filter(|(_, f)| f[0] != 0.0).count();
        assert!(straddling > 100, "the test must exercise interacting pairs");
        for (t, (x, y)) in a.iter().zip(&b).enumerate() {
            assert_eq!(bits(x), bits(y), "pair {t}: {:?}", pairs[t]);
        }
    }
}
