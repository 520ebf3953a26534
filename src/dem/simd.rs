//! The engine's three per-step passes, each with an AVX path: the drift (kick, drift,
//! remap, wrap and the list's displacement check; one particle's x, y, z in one register),
//! the pair pass (four pairs at a time) and the gather (one particle's force in one
//! register).
//!
//! Every lane performs exactly the IEEE operations of the scalar code ([`scalar_drift`],
//! [`contact::kick_force`], [`scalar_gather`]) in the same order (no fused multiply-add,
//! selects where the scalar code branches), so the vector and scalar paths give the same
//! bits; tests check it on random input. Machines without AVX use the scalar path.

use super::contact::kick_force;
use super::neighbor::NEGATED;
use super::pbox::{norm2, PeriodicBox};

/// Parameters of the pair pass shared by every pair.
#[derive(Clone, Copy)]
pub struct PairParams {
    pub bx: PeriodicBox,
    pub rate: [f64; 3],
    pub k: f64,
    pub gamma: f64,
    pub window: f64,
}

/// The instruction sets the kernels can use. Each gives the same bits; the choice is cost.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Isa {
    Scalar,
    /// 256-bit AVX.
    Avx,
    /// The same 256-bit code with AVX-512VL's 32 vector registers: the pair pass no longer
    /// spills to the stack.
    Avx512,
}

impl Isa {
    /// The best this machine runs.
    pub fn best() -> Isa {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::is_x86_feature_detected as has;
            if has!("avx") && has!("avx2") && has!("avx512f") && has!("avx512vl") {
                return Isa::Avx512;
            }
            if has!("avx") {
                return Isa::Avx;
            }
        }
        Isa::Scalar
    }

    /// Every instruction set this machine runs, scalar first (for tests).
    pub fn available() -> Vec<Isa> {
        [Isa::Scalar, Isa::Avx, Isa::Avx512]
            .into_iter()
            .filter(|&i| i <= Isa::best())
            .collect()
    }

    /// `self`, or the best this machine runs if that is less (so no caller can ask for an
    /// instruction the CPU lacks).
    fn supported(self) -> Isa {
        self.min(Isa::best())
    }
}

/// Forces of `pairs` into `out` (x, y, z per pair); false if some overlap exceeds the
/// smaller radius or a force is not finite.
pub fn pair_pass(
    pairs: &[[u32; 2]],
    pos: &[[f64; 4]],
    vel: &[[f64; 4]],
    out: &mut [[f64; 3]],
    p: &PairParams,
    isa: Isa,
) -> bool {
    // SAFETY: `supported` only returns what was detected at run time; the vector passes
    // check every index against the slices before the loop.
    #[cfg(target_arch = "x86_64")]
    match isa.supported() {
        Isa::Avx512 => return unsafe { avx::pair_pass_512(pairs, pos, vel, out, p) },
        Isa::Avx => return unsafe { avx::pair_pass(pairs, pos, vel, out, p) },
        Isa::Scalar => {}
    }
    let _ = isa;
    scalar_pass(pairs, pos, vel, out, p)
}

/// One drift: the opening half kick v ← v + h·a, x ← (x + dt·v)·scale (the box goes to
/// `bx`), wrap into `bx`, and the predicted velocity v̂ = v + h·a for the forces.
#[derive(Clone, Copy)]
pub struct Drift {
    pub dt: f64,
    pub h: f64,
    pub scale: [f64; 3],
    /// The largest displacement in one step that is not a blow-up.
    pub max_move: f64,
    pub bx: PeriodicBox,
}

/// What a drift found in its particles.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DriftReport {
    /// No particle moved more than `max_move` (nor by a non-finite amount).
    pub ok: bool,
    /// max |v̂|².
    pub v2max: f64,
    /// Max squared minimum-image displacement from the reference (0 without one).
    pub d2max: f64,
    /// The largest |dx| of any coordinate in this drift.
    pub dxmax: f64,
}

impl DriftReport {
    /// The report of no particles.
    pub const NONE: DriftReport = DriftReport {
        ok: true,
        v2max: 0.0,
        d2max: 0.0,
        dxmax: 0.0,
    };

    pub fn merge(self, o: DriftReport) -> DriftReport {
        DriftReport {
            ok: self.ok && o.ok,
            v2max: self.v2max.max(o.v2max),
            d2max: self.d2max.max(o.d2max),
            dxmax: self.dxmax.max(o.dxmax),
        }
    }
}

/// A chunk of particles: `reference`, when given, holds their fractional positions at the
/// last list build.
pub fn drift_pass(
    pos: &mut [[f64; 4]],
    vel: &mut [[f64; 3]],
    acc: &[[f64; 3]],
    vest: &mut [[f64; 4]],
    reference: Option<&[[f64; 3]]>,
    d: &Drift,
    isa: Isa,
) -> DriftReport {
    #[cfg(target_arch = "x86_64")]
    if isa.supported() >= Isa::Avx {
        // SAFETY: `supported` only returns what was detected at run time; every slice
        // access is bounds-checked.
        return unsafe { avx::drift_pass(pos, vel, acc, vest, reference, d) };
    }
    let _ = isa;
    scalar_drift(pos, vel, acc, vest, reference, d)
}

pub(crate) fn scalar_drift(
    pos: &mut [[f64; 4]],
    vel: &mut [[f64; 3]],
    acc: &[[f64; 3]],
    vest: &mut [[f64; 4]],
    reference: Option<&[[f64; 3]]>,
    d: &Drift,
) -> DriftReport {
    let (dt, h, bx) = (d.dt, d.h, &d.bx);
    let mut ok = true;
    let mut v2max: f64 = 0.0;
    let mut d2max: f64 = 0.0;
    let mut dxmax: f64 = 0.0;
    let n = pos.len().min(vel.len()).min(acc.len()).min(vest.len());
    for k in 0..n {
        let (x, vk, ak, ve) = (&mut pos[k], &mut vel[k], acc[k], &mut vest[k]);
        for c in 0..3 {
            vk[c] += h * ak[c];
            let dx = dt * vk[c];
            ok &= dx.abs() <= d.max_move;
            dxmax = dxmax.max(dx.abs());
            x[c] = (x[c] + dx) * d.scale[c];
            ve[c] = vk[c] + h * ak[c];
        }
        v2max = v2max.max(norm2([ve[0], ve[1], ve[2]]));
        bx.wrap(x);
        if let Some(r) = reference {
            let s0 = r[k];
            let dd = bx.min_image([
                x[0] - s0[0] * bx.l[0],
                x[1] - s0[1] * bx.l[1],
                x[2] - s0[2] * bx.l[2],
            ]);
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

/// What the gather needs besides the forces: the background damping γ_b and, when `kick`,
/// the closing half kick v ← v + h·a.
#[derive(Clone, Copy)]
pub struct Closing {
    pub gamma_b: f64,
    pub h: f64,
    pub kick: bool,
}

/// The particles `first .. first + acc.len()`: each sums the pair forces of its list entries
/// `entry_pair[off[i] .. off[i + 1]]` in list order (negated where flagged), subtracts the
/// background damping γ_b·v̂, stores a = f/m and applies the closing kick. False if some
/// acceleration is not finite.
#[allow(clippy::too_many_arguments)]
pub fn gather_pass(
    first: usize,
    off: &[u32],
    entry_pair: &[u32],
    pair_force: &[[f64; 3]],
    vest: &[[f64; 4]],
    inv_mass: &[f64],
    acc: &mut [[f64; 3]],
    vel: &mut [[f64; 3]],
    c: &Closing,
    isa: Isa,
) -> bool {
    #[cfg(target_arch = "x86_64")]
    if isa.supported() >= Isa::Avx {
        // SAFETY: `supported` only returns what was detected at run time; every slice
        // access is bounds-checked.
        return unsafe {
            avx::gather_pass(
                first, off, entry_pair, pair_force, vest, inv_mass, acc, vel, c,
            )
        };
    }
    let _ = isa;
    scalar_gather(
        first, off, entry_pair, pair_force, vest, inv_mass, acc, vel, c,
    )
}

impl Closing {
    /// Stores the acceleration and applies the closing kick; false if `a` is not finite.
    #[inline(always)]
    pub(crate) fn close(&self, a: [f64; 3], a_out: &mut [f64; 3], v_out: &mut [f64; 3]) -> bool {
        *a_out = a;
        if self.kick {
            for d in 0..3 {
                v_out[d] += self.h * a[d];
            }
        }
        a.iter().all(|x| x.is_finite())
    }
}

#[allow(clippy::too_many_arguments)]
pub(crate) fn scalar_gather(
    first: usize,
    off: &[u32],
    entry_pair: &[u32],
    pair_force: &[[f64; 3]],
    vest: &[[f64; 4]],
    inv_mass: &[f64],
    acc: &mut [[f64; 3]],
    vel: &mut [[f64; 3]],
    c: &Closing,
) -> bool {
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
        let vi = vest[i];
        for d in 0..3 {
            f[d] -= c.gamma_b * vi[d];
        }
        let im = inv_mass[i];
        ok &= c.close([f[0] * im, f[1] * im, f[2] * im], a_out, v_out);
    }
    ok
}

pub(crate) fn scalar_pass(
    pairs: &[[u32; 2]],
    pos: &[[f64; 4]],
    vel: &[[f64; 4]],
    out: &mut [[f64; 3]],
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
        *f = fc;
    }
    ok
}

#[cfg(target_arch = "x86_64")]
mod avx {
    use super::{scalar_pass, Closing, Drift, DriftReport, PairParams, NEGATED};
    use std::arch::x86_64::*;

    /// (a0·a0 + a1·a1) + a2·a2, the scalar `norm2`'s order, in lane 0.
    #[inline(always)]
    unsafe fn norm2_xyz(v: __m256d) -> __m128d {
        let sq = _mm256_mul_pd(v, v);
        let lo = _mm256_castpd256_pd128(sq);
        let hi = _mm256_extractf128_pd(sq, 1);
        _mm_add_sd(_mm_add_sd(lo, _mm_unpackhi_pd(lo, lo)), hi)
    }

    /// `f64::max(acc, x)` for an `acc` that is never NaN (maxsd returns its second operand
    /// when one is NaN), without the NaN fix-up that lengthens the loop-carried chain.
    #[inline(always)]
    unsafe fn max_into(acc: __m128d, x: __m128d) -> __m128d {
        _mm_max_sd(x, acc)
    }

    /// x, y, z into lanes 0–2, lane 3 = 0 (a masked load is slower here).
    #[inline(always)]
    unsafe fn load3(v: &[f64; 3]) -> __m256d {
        let p = v.as_ptr();
        _mm256_insertf128_pd(
            _mm256_castpd128_pd256(_mm_loadu_pd(p)),
            _mm_load_sd(p.add(2)),
            1,
        )
    }

    #[inline(always)]
    unsafe fn store3(v: &mut [f64; 3], x: __m256d) {
        let p = v.as_mut_ptr();
        _mm_storeu_pd(p, _mm256_castpd256_pd128(x));
        _mm_store_sd(p.add(2), _mm256_extractf128_pd(x, 1));
    }

    #[target_feature(enable = "avx")]
    pub(super) unsafe fn drift_pass(
        pos: &mut [[f64; 4]],
        vel: &mut [[f64; 3]],
        acc: &[[f64; 3]],
        vest: &mut [[f64; 4]],
        reference: Option<&[[f64; 3]]>,
        d: &Drift,
    ) -> DriftReport {
        let n = pos.len().min(vel.len()).min(acc.len()).min(vest.len());
        if let Some(r) = reference {
            assert!(r.len() >= n);
        }
        let (dt, h) = (_mm256_set1_pd(d.dt), _mm256_set1_pd(d.h));
        // Lane 3 of a position is the radius: dx = 0 there, scale 1 and an infinite edge
        // leave it exact.
        let scale = _mm256_set_pd(1.0, d.scale[2], d.scale[1], d.scale[0]);
        let l = d.bx.l;
        let edge = _mm256_set_pd(f64::INFINITY, l[2], l[1], l[0]);
        let edge3 = _mm256_set_pd(0.0, l[2], l[1], l[0]);
        let hi = _mm256_set_pd(0.0, 0.5 * l[2], 0.5 * l[1], 0.5 * l[0]);
        let lo = _mm256_set_pd(0.0, -0.5 * l[2], -0.5 * l[1], -0.5 * l[0]);
        let max_move = _mm256_set1_pd(d.max_move);
        let sign = _mm256_set1_pd(-0.0);
        let zero = _mm256_setzero_pd();
        let mut bad = _mm256_setzero_pd();
        let mut v2max = _mm_setzero_pd();
        let mut d2max = _mm_setzero_pd();
        let mut dxmax = _mm256_setzero_pd();
        for k in 0..n {
            let a = load3(&acc[k]);
            let mut v = load3(&vel[k]);
            v = _mm256_add_pd(v, _mm256_mul_pd(h, a));
            let dx = _mm256_mul_pd(dt, v);
            let adx = _mm256_andnot_pd(sign, dx);
            bad = _mm256_or_pd(bad, _mm256_cmp_pd(adx, max_move, _CMP_NLE_UQ));
            // NaN goes to `bad`; the maximum only needs to be right when all is finite.
            dxmax = _mm256_max_pd(adx, dxmax);
            let x0 = _mm256_loadu_pd(pos[k].as_ptr());
            let x1 = _mm256_mul_pd(_mm256_add_pd(x0, dx), scale);
            let ve = _mm256_add_pd(v, _mm256_mul_pd(h, a));
            store3(&mut vel[k], v);
            _mm256_storeu_pd(vest[k].as_mut_ptr(), ve);
            v2max = max_into(v2max, norm2_xyz(ve));
            // PeriodicBox::wrap as selects.
            let above = _mm256_cmp_pd(x1, edge, _CMP_GE_OQ);
            let down = _mm256_blendv_pd(x1, _mm256_sub_pd(x1, edge), above);
            let below = _mm256_cmp_pd(x1, zero, _CMP_LT_OQ);
            let up = _mm256_add_pd(x1, edge);
            let up = _mm256_blendv_pd(up, zero, _mm256_cmp_pd(up, edge, _CMP_GE_OQ));
            let x = _mm256_blendv_pd(down, up, below);
            _mm256_storeu_pd(pos[k].as_mut_ptr(), x);
            if let Some(r) = reference {
                let s0 = load3(&r[k]);
                let raw = _mm256_sub_pd(x, _mm256_mul_pd(s0, edge3));
                // PeriodicBox::min_image as selects.
                let above = _mm256_cmp_pd(raw, hi, _CMP_GT_OQ);
                let below = _mm256_cmp_pd(raw, lo, _CMP_LT_OQ);
                let dd = _mm256_blendv_pd(raw, _mm256_sub_pd(raw, edge3), above);
                let dd = _mm256_blendv_pd(dd, _mm256_add_pd(raw, edge3), below);
                d2max = max_into(d2max, norm2_xyz(dd));
            }
        }
        let mut lanes = [0.0; 4];
        _mm256_storeu_pd(lanes.as_mut_ptr(), dxmax);
        DriftReport {
            ok: _mm256_movemask_pd(bad) == 0,
            v2max: _mm_cvtsd_f64(v2max),
            d2max: _mm_cvtsd_f64(d2max),
            dxmax: lanes[0].max(lanes[1]).max(lanes[2]),
        }
    }

    #[target_feature(enable = "avx")]
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn gather_pass(
        first: usize,
        off: &[u32],
        entry_pair: &[u32],
        pair_force: &[[f64; 3]],
        vest: &[[f64; 4]],
        inv_mass: &[f64],
        acc: &mut [[f64; 3]],
        vel: &mut [[f64; 3]],
        c: &Closing,
    ) -> bool {
        // Sign masks indexed by the entry's NEGATED bit: a load instead of a move from a
        // general register.
        const _: () = assert!(NEGATED == 1 << 31);
        let signs: [[f64; 4]; 2] = [[0.0; 4], [-0.0; 4]];
        // Rows are three wide: the fourth lane is neither read nor summed (it stays 0).
        let xyz = _mm256_set_epi64x(0, -1, -1, -1);
        let gamma_b = _mm256_set1_pd(c.gamma_b);
        let mut ok = true;
        for (kk, (a_out, v_out)) in acc.iter_mut().zip(vel.iter_mut()).enumerate() {
            let i = first + kk;
            let mut f = _mm256_setzero_pd();
            for &e in &entry_pair[off[i] as usize..off[i + 1] as usize] {
                let fc = _mm256_maskload_pd(pair_force[(e & !NEGATED) as usize].as_ptr(), xyz);
                let s = _mm256_loadu_pd(signs[(e >> 31) as usize].as_ptr());
                f = _mm256_add_pd(f, _mm256_xor_pd(fc, s));
            }
            let v = _mm256_loadu_pd(vest[i].as_ptr());
            let im = _mm256_set1_pd(inv_mass[i]);
            let a = _mm256_mul_pd(_mm256_sub_pd(f, _mm256_mul_pd(gamma_b, v)), im);
            let mut out = [0.0; 4];
            _mm256_storeu_pd(out.as_mut_ptr(), a);
            ok &= c.close([out[0], out[1], out[2]], a_out, v_out);
        }
        ok
    }

    /// [row0.xy, row2.xy], [row1.xy, row3.xy], [row0.zw, row2.zw], [row1.zw, row3.zw]: the
    /// row halves go in with 128-bit loads and inserts (load ports), so that only the
    /// unpacks that follow use the shuffle port. Safety: every `idx` < `a.len()`.
    #[inline(always)]
    unsafe fn halves4(a: &[[f64; 4]], idx: [usize; 4]) -> [__m256d; 4] {
        // No closures here: a closure is a function of its own, without this caller's
        // target features, and an unoptimised (test-profile) build then calls every
        // intrinsic inside it (3× slower engine in `cargo test`).
        let p: [*const f64; 4] = [
            a.get_unchecked(idx[0]).as_ptr(),
            a.get_unchecked(idx[1]).as_ptr(),
            a.get_unchecked(idx[2]).as_ptr(),
            a.get_unchecked(idx[3]).as_ptr(),
        ];
        let xy02 = _mm256_insertf128_pd(
            _mm256_castpd128_pd256(_mm_loadu_pd(p[0])),
            _mm_loadu_pd(p[2]),
            1,
        );
        let xy13 = _mm256_insertf128_pd(
            _mm256_castpd128_pd256(_mm_loadu_pd(p[1])),
            _mm_loadu_pd(p[3]),
            1,
        );
        let zw02 = _mm256_insertf128_pd(
            _mm256_castpd128_pd256(_mm_loadu_pd(p[0].add(2))),
            _mm_loadu_pd(p[2].add(2)),
            1,
        );
        let zw13 = _mm256_insertf128_pd(
            _mm256_castpd128_pd256(_mm_loadu_pd(p[1].add(2))),
            _mm_loadu_pd(p[3].add(2)),
            1,
        );
        [xy02, xy13, zw02, zw13]
    }

    /// Lanes 0–3 of four rows as four columns. Safety: every `idx` < `a.len()`.
    #[inline(always)]
    unsafe fn load4(a: &[[f64; 4]], idx: [usize; 4]) -> [__m256d; 4] {
        let [xy02, xy13, zw02, zw13] = halves4(a, idx);
        [
            _mm256_unpacklo_pd(xy02, xy13),
            _mm256_unpackhi_pd(xy02, xy13),
            _mm256_unpacklo_pd(zw02, zw13),
            _mm256_unpackhi_pd(zw02, zw13),
        ]
    }

    /// Lanes 0–2 of four rows as three columns. Safety: every `idx` < `a.len()`.
    #[inline(always)]
    unsafe fn load4_xyz(a: &[[f64; 4]], idx: [usize; 4]) -> [__m256d; 3] {
        let [xy02, xy13, zw02, zw13] = halves4(a, idx);
        [
            _mm256_unpacklo_pd(xy02, xy13),
            _mm256_unpackhi_pd(xy02, xy13),
            _mm256_unpacklo_pd(zw02, zw13),
        ]
    }

    /// Columns x, y, z of four rows stored as rows (x, y, z).
    #[inline(always)]
    unsafe fn store4(out: &mut [[f64; 3]], f: [__m256d; 3]) {
        // [row0.xy, row2.xy], [row1.xy, row3.xy]; z of rows 0..4 in f[2]'s lanes.
        let xy02 = _mm256_unpacklo_pd(f[0], f[1]);
        let xy13 = _mm256_unpackhi_pd(f[0], f[1]);
        // z of row r in the low lane of z[r].
        let z01 = _mm256_castpd256_pd128(f[2]);
        let z23 = _mm256_extractf128_pd(f[2], 1);
        let z = [
            z01,
            _mm_unpackhi_pd(z01, z01),
            z23,
            _mm_unpackhi_pd(z23, z23),
        ];
        for (t, xy) in [(0, xy02), (1, xy13)] {
            let lo = out[t].as_mut_ptr();
            _mm_storeu_pd(lo, _mm256_castpd256_pd128(xy));
            _mm_store_sd(lo.add(2), z[t]);
            let hi = out[t + 2].as_mut_ptr();
            _mm_storeu_pd(hi, _mm256_extractf128_pd(xy, 1));
            _mm_store_sd(hi.add(2), z[t + 2]);
        }
    }

    #[target_feature(enable = "avx")]
    pub(super) unsafe fn pair_pass(
        pairs: &[[u32; 2]],
        pos: &[[f64; 4]],
        vel: &[[f64; 4]],
        out: &mut [[f64; 3]],
        p: &PairParams,
    ) -> bool {
        pair_pass_body(pairs, pos, vel, out, p)
    }

    #[target_feature(enable = "avx,avx2,avx512f,avx512vl")]
    pub(super) unsafe fn pair_pass_512(
        pairs: &[[u32; 2]],
        pos: &[[f64; 4]],
        vel: &[[f64; 4]],
        out: &mut [[f64; 3]],
        p: &PairParams,
    ) -> bool {
        pair_pass_body(pairs, pos, vel, out, p)
    }

    /// Compiled once per instruction set, inlined into its `target_feature` wrapper.
    #[inline(always)]
    unsafe fn pair_pass_body(
        pairs: &[[u32; 2]],
        pos: &[[f64; 4]],
        vel: &[[f64; 4]],
        out: &mut [[f64; 3]],
        p: &PairParams,
    ) -> bool {
        let n = pairs.len().min(out.len());
        let body = n / 4 * 4;
        // One check of every index up front (a streaming max over a chunk the loop then
        // reads from L1), instead of eight branches per group of four in the loop.
        let top = pairs[..n].iter().flatten().fold(0, |m: u32, &x| m.max(x));
        assert!(
            n == 0 || (top as usize) < pos.len().min(vel.len()),
            "pair index {top} out of range"
        );
        let bl = p.bx.l;
        let l = [
            _mm256_set1_pd(bl[0]),
            _mm256_set1_pd(bl[1]),
            _mm256_set1_pd(bl[2]),
        ];
        let hi = [
            _mm256_set1_pd(0.5 * bl[0]),
            _mm256_set1_pd(0.5 * bl[1]),
            _mm256_set1_pd(0.5 * bl[2]),
        ];
        let lo = [
            _mm256_set1_pd(-0.5 * bl[0]),
            _mm256_set1_pd(-0.5 * bl[1]),
            _mm256_set1_pd(-0.5 * bl[2]),
        ];
        let rate = [
            _mm256_set1_pd(p.rate[0]),
            _mm256_set1_pd(p.rate[1]),
            _mm256_set1_pd(p.rate[2]),
        ];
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
            let ii: [usize; 4] = std::array::from_fn(|t| pairs.get_unchecked(q + t)[0] as usize);
            let jj: [usize; 4] = std::array::from_fn(|t| pairs.get_unchecked(q + t)[1] as usize);
            let xi = load4(pos, ii);
            let xj = load4(pos, jj);
            let vi = load4_xyz(vel, ii);
            let vj = load4_xyz(vel, jj);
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
            store4(&mut out[q..q + 4], f);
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
        let mut a = vec![[0.0; 3]; pairs.len()];
        let mut b = vec![[0.0; 3]; pairs.len()];
        let ok_a = scalar_pass(&pairs, &pos, &vel, &mut a, &p);
        let bits = |v: &[f64; 3]| v.map(f64::to_bits);
        let straddling = pairs.iter().zip(&a).filter(|(_, f)| f[0] != 0.0).count();
        assert!(straddling > 100, "the test must exercise interacting pairs");
        for isa in Isa::available() {
            let ok_b = pair_pass(&pairs, &pos, &vel, &mut b, &p, isa);
            assert_eq!(ok_a, ok_b);
            for (t, (x, y)) in a.iter().zip(&b).enumerate() {
                assert_eq!(bits(x), bits(y), "{isa:?} pair {t}: {:?}", pairs[t]);
            }
        }
        // An index past the particles is refused, never read.
        let mut wrong = pairs.clone();
        wrong[5][1] = n as u32;
        for isa in Isa::available() {
            let r = std::panic::catch_unwind(|| {
                let mut out = vec![[0.0; 3]; wrong.len()];
                pair_pass(&wrong, &pos, &vel, &mut out, &p, isa)
            });
            assert!(r.is_err(), "{isa:?}");
        }
    }

    #[test]
    fn vector_and_scalar_gathers_give_the_same_bits() {
        let mut rng = Rng::from_seed(23);
        let n = 300;
        let npair = 2000;
        // Forces over many magnitudes (rounding in the sums matters), some exactly zero.
        let pair_force: Vec<[f64; 3]> = (0..npair)
            .map(|t| {
                if t % 7 == 0 {
                    return [0.0; 3];
                }
                let s = 10f64.powf(rng.range(-8.0, 2.0));
                [
                    s * rng.range(-1.0, 1.0),
                    s * rng.range(-1.0, 1.0),
                    s * rng.range(-1.0, 1.0),
                ]
            })
            .collect();
        let mut off = vec![0u32];
        let mut entry_pair = Vec::new();
        for _ in 0..n {
            for _ in 0..rng.below(20) {
                let e = rng.below(npair as u64) as u32;
                entry_pair.push(if rng.below(2) == 1 { e | NEGATED } else { e });
            }
            off.push(entry_pair.len() as u32);
        }
        let vest: Vec<[f64; 4]> = (0..n)
            .map(|_| std::array::from_fn(|d| if d < 3 { rng.range(-1.0, 1.0) } else { 0.0 }))
            .collect();
        let inv_mass: Vec<f64> = (0..n).map(|_| rng.range(1e5, 3e6)).collect();
        let vel0: Vec<[f64; 3]> = (0..n)
            .map(|_| std::array::from_fn(|_| rng.range(-1.0, 1.0)))
            .collect();
        for kick in [false, true] {
            let c = Closing {
                gamma_b: 0.1,
                h: 1e-9,
                kick,
            };
            let run = |simd: Isa| {
                let (mut acc, mut vel) = (vec![[0.0; 3]; n], vel0.clone());
                // Two chunks, the second starting mid-way, as the engine calls it.
                let (a0, a1) = acc.split_at_mut(100);
                let (v0, v1) = vel.split_at_mut(100);
                let p = &pair_force;
                let ok0 = gather_pass(0, &off, &entry_pair, p, &vest, &inv_mass, a0, v0, &c, simd);
                let ok1 = gather_pass(
                    100,
                    &off,
                    &entry_pair,
                    p,
                    &vest,
                    &inv_mass,
                    a1,
                    v1,
                    &c,
                    simd,
                );
                (ok0 && ok1, acc, vel)
            };
            let (ok_a, acc_a, vel_a) = run(Isa::Scalar);
            assert!(ok_a);
            assert_eq!(vel_a == vel0, !kick);
            let bits = |v: &[[f64; 3]]| v.iter().map(|x| x.map(f64::to_bits)).collect::<Vec<_>>();
            for isa in Isa::available() {
                let (ok_b, acc_b, vel_b) = run(isa);
                assert!(ok_b);
                assert_eq!(bits(&acc_a), bits(&acc_b), "{isa:?} kick {kick}");
                assert_eq!(bits(&vel_a), bits(&vel_b), "{isa:?} kick {kick}");
            }
        }
        // A non-finite force is reported by both.
        let mut bad = pair_force.clone();
        bad[entry_pair[0] as usize & !(NEGATED as usize)][1] = f64::NAN;
        let c = Closing {
            gamma_b: 0.1,
            h: 1e-9,
            kick: false,
        };
        for simd in Isa::available() {
            let (mut acc, mut vel) = (vec![[0.0; 3]; n], vel0.clone());
            let ok = gather_pass(
                0,
                &off,
                &entry_pair,
                &bad,
                &vest,
                &inv_mass,
                &mut acc,
                &mut vel,
                &c,
                simd,
            );
            assert!(!ok, "{simd:?}");
        }
    }

    #[test]
    fn vector_and_scalar_drifts_give_the_same_bits() {
        let mut rng = Rng::from_seed(29);
        let n = 500;
        let bx = PeriodicBox {
            l: [1e-2, 1.2e-2, 0.8e-2],
        };
        let dt = 4e-9;
        // Positions anywhere in the box and on its edges (the wrap's special cases: exactly
        // 0, tiny negative, just below L), velocities large enough to cross the boundary.
        let pos0: Vec<[f64; 4]> = (0..n)
            .map(|t| {
                let mut x: [f64; 4] = std::array::from_fn(|a| {
                    if a < 3 {
                        rng.range(0.0, bx.l[a])
                    } else {
                        rng.range(0.5e-3, 1.5e-3)
                    }
                });
                match t % 5 {
                    0 => x[0] = 0.0,
                    1 => x[1] = bx.l[1] * (1.0 - 1e-16),
                    2 => x[2] = 1e-300,
                    _ => {}
                }
                x
            })
            .collect();
        let vel0: Vec<[f64; 3]> = (0..n)
            .map(|_| std::array::from_fn(|_| rng.range(-1e5, 1e5)))
            .collect();
        let acc: Vec<[f64; 3]> = (0..n)
            .map(|_| std::array::from_fn(|_| rng.range(-1e9, 1e9)))
            .collect();
        let reference: Vec<[f64; 3]> = (0..n)
            .map(|_| std::array::from_fn(|_| rng.range(0.0, 1.0)))
            .collect();
        for (scale, with_ref) in [([1.0; 3], false), ([1.0001, 0.9999, 1.0], true)] {
            let d = Drift {
                dt,
                h: 0.5 * dt,
                scale,
                max_move: 1e-3,
                bx,
            };
            let run = |simd: Isa, vel0: &[[f64; 3]]| {
                let (mut pos, mut vel) = (pos0.clone(), vel0.to_vec());
                let mut vest = vec![[0.0; 4]; n];
                let r = with_ref.then_some(&reference[..]);
                let out = drift_pass(&mut pos, &mut vel, &acc, &mut vest, r, &d, simd);
                (out, pos, vel, vest)
            };
            let bits4 = |v: &[[f64; 4]]| v.iter().map(|x| x.map(f64::to_bits)).collect::<Vec<_>>();
            let bits3 = |v: &[[f64; 3]]| v.iter().map(|x| x.map(f64::to_bits)).collect::<Vec<_>>();
            let (oa, pa, va, ea) = run(Isa::Scalar, &vel0);
            assert!(oa.ok);
            assert_eq!(with_ref, oa.d2max > 0.0);
            let moves = vel0
                .iter()
                .zip(&acc)
                .flat_map(|(v, a)| (0..3).map(move |c| (dt * (v[c] + 0.5 * dt * a[c])).abs()));
            assert_eq!(oa.dxmax, moves.fold(0.0, f64::max));
            for isa in Isa::available() {
                let (ob, pb, vb, eb) = run(isa, &vel0);
                assert!(ob.ok);
                assert_eq!(oa.v2max.to_bits(), ob.v2max.to_bits(), "{isa:?}");
                assert_eq!(oa.d2max.to_bits(), ob.d2max.to_bits(), "{isa:?}");
                assert_eq!(oa.dxmax.to_bits(), ob.dxmax.to_bits(), "{isa:?}");
                assert_eq!(bits4(&pa), bits4(&pb), "{isa:?}");
                assert_eq!(bits3(&va), bits3(&vb), "{isa:?}");
                assert_eq!(bits4(&ea), bits4(&eb), "{isa:?}");
            }
            for (x, x0) in pa.iter().zip(&pos0) {
                assert!((0..3).all(|a| (0.0..bx.l[a]).contains(&x[a])), "{x:?}");
                assert_eq!(x[3], x0[3], "the radius is not a coordinate");
            }
            // A particle that moves too far, or a NaN, is reported by both.
            for bad in [1e12, f64::NAN] {
                let mut v = vel0.clone();
                v[n - 3][2] = bad;
                for isa in Isa::available() {
                    assert!(!run(isa, &v).0.ok, "{isa:?} {bad}");
                }
            }
        }
    }
}
