//! The passes with 256-bit AVX (and the same code with AVX-512VL's 32 registers). The
//! arithmetic is the generic code of `contact`, `lanes` and the parent module instantiated
//! with [`F64x4`]; what is here is loading, storing and reducing.

use super::lanes::{dot3, min_image, Lanes};
use super::{
    acceleration, scalar_friction_pass, scalar_pass, Drift, DriftLanes, DriftReport, FrictionIn,
    Gather, PairParams,
};
use crate::dem::contact::{kick, normal, Edges};
use crate::dem::friction::{frictional, Sides, StepOut};
use crate::dem::neighbor::NEGATED;
use std::arch::x86_64::*;
use std::ops::{Add, Div, Mul, Sub};

/// Four `f64` lanes in an AVX register. Only the `target_feature` functions of this module
/// make or use one (the type is private to it), so a value's existence means the processor
/// has AVX: that is what makes the safe trait methods below sound.
#[derive(Clone, Copy)]
struct F64x4(__m256d);

/// A comparison result: all ones or all zeros per lane.
#[derive(Clone, Copy)]
pub(super) struct M64x4(__m256d);

macro_rules! binary {
    ($tr:ident, $f:ident, $intr:ident) => {
        impl $tr for F64x4 {
            type Output = F64x4;
            #[inline(always)]
            fn $f(self, o: F64x4) -> F64x4 {
                // SAFETY: an F64x4 exists only where AVX does (see the type).
                F64x4(unsafe { $intr(self.0, o.0) })
            }
        }
    };
}
binary!(Add, add, _mm256_add_pd);
binary!(Sub, sub, _mm256_sub_pd);
binary!(Mul, mul, _mm256_mul_pd);
binary!(Div, div, _mm256_div_pd);

macro_rules! compare {
    ($f:ident, $pred:ident) => {
        #[inline(always)]
        fn $f(self, o: F64x4) -> M64x4 {
            M64x4(unsafe { _mm256_cmp_pd(self.0, o.0, $pred) })
        }
    };
}

// SAFETY (every method): an F64x4 or M64x4 exists only where AVX does (see the type).
impl Lanes for F64x4 {
    type Mask = M64x4;

    #[inline(always)]
    fn splat(x: f64) -> F64x4 {
        F64x4(unsafe { _mm256_set1_pd(x) })
    }
    #[inline(always)]
    fn sqrt(self) -> F64x4 {
        F64x4(unsafe { _mm256_sqrt_pd(self.0) })
    }
    #[inline(always)]
    fn abs(self) -> F64x4 {
        F64x4(unsafe { _mm256_andnot_pd(_mm256_set1_pd(-0.0), self.0) })
    }
    #[inline(always)]
    fn flip(self) -> F64x4 {
        F64x4(unsafe { _mm256_xor_pd(self.0, _mm256_set1_pd(-0.0)) })
    }
    #[inline(always)]
    fn max(self, o: F64x4) -> F64x4 {
        // maxpd returns its second operand when one is NaN: f64::max for a non-NaN `o`.
        F64x4(unsafe { _mm256_max_pd(self.0, o.0) })
    }
    #[inline(always)]
    fn min(self, o: F64x4) -> F64x4 {
        F64x4(unsafe { _mm256_min_pd(self.0, o.0) })
    }
    compare!(gt, _CMP_GT_OQ);
    compare!(ge, _CMP_GE_OQ);
    compare!(lt, _CMP_LT_OQ);
    compare!(ne, _CMP_NEQ_UQ);
    compare!(not_le, _CMP_NLE_UQ);
    #[inline(always)]
    fn not_finite(self) -> M64x4 {
        let finite = self.abs().lt(F64x4::splat(f64::INFINITY));
        M64x4(unsafe { _mm256_xor_pd(finite.0, _mm256_castsi256_pd(_mm256_set1_epi64x(-1))) })
    }
    #[inline(always)]
    fn or(a: M64x4, b: M64x4) -> M64x4 {
        M64x4(unsafe { _mm256_or_pd(a.0, b.0) })
    }
    #[inline(always)]
    fn select(m: M64x4, yes: F64x4, no: F64x4) -> F64x4 {
        F64x4(unsafe { _mm256_blendv_pd(no.0, yes.0, m.0) })
    }
    #[inline(always)]
    fn keep(m: M64x4, x: F64x4) -> F64x4 {
        F64x4(unsafe { _mm256_and_pd(m.0, x.0) })
    }
    #[inline(always)]
    fn any(m: M64x4) -> bool {
        unsafe { _mm256_movemask_pd(m.0) != 0 }
    }
}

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
    drift_body(pos, vel, acc, vest, reference, d)
}

#[target_feature(enable = "avx,avx2")]
pub(super) unsafe fn drift_pass_avx2(
    pos: &mut [[f64; 4]],
    vel: &mut [[f64; 3]],
    acc: &[[f64; 3]],
    vest: &mut [[f64; 4]],
    reference: Option<&[[f64; 3]]>,
    d: &Drift,
) -> DriftReport {
    drift_body(pos, vel, acc, vest, reference, d)
}

/// Compiled once per instruction set, inlined into its `target_feature` wrapper.
#[inline(always)]
unsafe fn drift_body(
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
    // Lane 3 of a position is the radius: dx = 0 there, scale 1 and an infinite edge
    // leave it exact.
    let l = d.bx.l;
    let step = DriftLanes {
        dt: F64x4(_mm256_set_pd(d.dt[2], d.dt[2], d.dt[1], d.dt[0])),
        h: F64x4::splat(d.h),
        h_est: F64x4::splat(d.h_est),
        scale: F64x4(_mm256_set_pd(1.0, d.scale[2], d.scale[1], d.scale[0])),
        edge: F64x4(_mm256_set_pd(f64::INFINITY, l[2], l[1], l[0])),
    };
    let edge3 = F64x4(_mm256_set_pd(0.0, l[2], l[1], l[0]));
    let half = F64x4(_mm256_set_pd(0.0, 0.5 * l[2], 0.5 * l[1], 0.5 * l[0]));
    let neg_half = F64x4(_mm256_set_pd(0.0, -0.5 * l[2], -0.5 * l[1], -0.5 * l[0]));
    let max_move = F64x4::splat(d.max_move);
    let mut bad = _mm256_setzero_pd();
    let mut v2max = _mm_setzero_pd();
    let mut d2max = _mm_setzero_pd();
    let mut dxmax = _mm256_setzero_pd();
    for k in 0..n {
        let a = F64x4(load3(&acc[k]));
        let x0 = F64x4(_mm256_loadu_pd(pos[k].as_ptr()));
        let (v, dx, x, ve) = step.step(x0, F64x4(load3(&vel[k])), a);
        let adx = dx.abs();
        bad = _mm256_or_pd(bad, adx.not_le(max_move).0);
        // NaN goes to `bad`; the maximum only needs to be right when all is finite.
        dxmax = _mm256_max_pd(adx.0, dxmax);
        store3(&mut vel[k], v.0);
        _mm256_storeu_pd(vest[k].as_mut_ptr(), ve.0);
        v2max = max_into(v2max, norm2_xyz(ve.0));
        _mm256_storeu_pd(pos[k].as_mut_ptr(), x.0);
        if let Some(r) = reference {
            let s0 = F64x4(load3(&r[k]));
            let dd = min_image(x - s0 * edge3, edge3, half, neg_half);
            d2max = max_into(d2max, norm2_xyz(dd.0));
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
pub(super) unsafe fn gather_pass(
    g: &Gather,
    first: usize,
    acc: &mut [[f64; 3]],
    vel: &mut [[f64; 3]],
) -> bool {
    gather_body(g, first, acc, vel)
}

#[target_feature(enable = "avx,avx2")]
pub(super) unsafe fn gather_pass_avx2(
    g: &Gather,
    first: usize,
    acc: &mut [[f64; 3]],
    vel: &mut [[f64; 3]],
) -> bool {
    gather_body(g, first, acc, vel)
}

/// Compiled once per instruction set, inlined into its `target_feature` wrapper.
#[inline(always)]
unsafe fn gather_body(
    g: &Gather,
    first: usize,
    acc: &mut [[f64; 3]],
    vel: &mut [[f64; 3]],
) -> bool {
    let (off, entry_pair, pair_force, vest, c) =
        (g.off, g.entry_pair, g.pair_force, g.vest, &g.closing);
    // Sign masks indexed by the entry's NEGATED bit: a load instead of a move from a
    // general register.
    const _: () = assert!(NEGATED == 1 << 31);
    let signs: [[f64; 4]; 2] = [[0.0; 4], [-0.0; 4]];
    // Rows are three wide: the fourth lane is neither read nor summed (it stays 0).
    let xyz = _mm256_set_epi64x(0, -1, -1, -1);
    let gamma_b = F64x4::splat(c.gamma_b);
    let mut ok = true;
    for (kk, (a_out, v_out)) in acc.iter_mut().zip(vel.iter_mut()).enumerate() {
        let i = first + kk;
        let mut f = _mm256_setzero_pd();
        for &e in &entry_pair[off[i] as usize..off[i + 1] as usize] {
            let fc = _mm256_maskload_pd(pair_force[(e & !NEGATED) as usize].as_ptr(), xyz);
            let s = _mm256_loadu_pd(signs[(e >> 31) as usize].as_ptr());
            f = _mm256_add_pd(f, _mm256_xor_pd(fc, s));
        }
        let v = F64x4(_mm256_loadu_pd(vest[i].as_ptr()));
        let a = acceleration(F64x4(f), v, gamma_b, F64x4::splat(g.inv_mass[i]));
        let mut out = [0.0; 4];
        _mm256_storeu_pd(out.as_mut_ptr(), a.0);
        ok &= c.close([out[0], out[1], out[2]], a_out, v_out);
    }
    ok
}

/// [`super::torque_pass`]: a torque row's three components in one register, summed in
/// list order from +0 as the scalar sum is.
#[target_feature(enable = "avx")]
pub(super) unsafe fn torque_pass(
    off: &[u32],
    entry_pair: &[u32],
    torque: [&[[f64; 3]]; 2],
    first: usize,
    out: &mut [[f64; 3]],
) {
    let xyz = _mm256_set_epi64x(0, -1, -1, -1);
    for (kk, t_out) in out.iter_mut().enumerate() {
        let i = first + kk;
        let mut t = _mm256_setzero_pd();
        for &e in &entry_pair[off[i] as usize..off[i + 1] as usize] {
            let row = &torque[(e >> 31) as usize][(e & !NEGATED) as usize];
            t = _mm256_add_pd(t, _mm256_maskload_pd(row.as_ptr(), xyz));
        }
        store3(t_out, t);
    }
}

/// Pointers to four rows. Safety: every `idx` < `a.len()`.
#[inline(always)]
unsafe fn rows4<const W: usize>(a: &[[f64; W]], idx: [usize; 4]) -> [*const f64; 4] {
    // No closures here: a closure is a function of its own, without this caller's
    // target features, and an unoptimised (test-profile) build then calls every
    // intrinsic inside it (3× slower engine in `cargo test`).
    [
        a.get_unchecked(idx[0]).as_ptr(),
        a.get_unchecked(idx[1]).as_ptr(),
        a.get_unchecked(idx[2]).as_ptr(),
        a.get_unchecked(idx[3]).as_ptr(),
    ]
}

/// [row0[k..k+2], row2[k..k+2]], [row1[k..k+2], row3[k..k+2]]: the row halves go in with
/// 128-bit loads and inserts (load ports), so that only the unpacks that follow use the
/// shuffle port. Safety: every row holds k + 2 values.
#[inline(always)]
unsafe fn halves2(p: [*const f64; 4], k: usize) -> [__m256d; 2] {
    [
        _mm256_insertf128_pd(
            _mm256_castpd128_pd256(_mm_loadu_pd(p[0].add(k))),
            _mm_loadu_pd(p[2].add(k)),
            1,
        ),
        _mm256_insertf128_pd(
            _mm256_castpd128_pd256(_mm_loadu_pd(p[1].add(k))),
            _mm_loadu_pd(p[3].add(k)),
            1,
        ),
    ]
}

/// [row0.xy, row2.xy], [row1.xy, row3.xy], [row0.zw, row2.zw], [row1.zw, row3.zw].
/// Safety: every `idx` < `a.len()`.
#[inline(always)]
unsafe fn halves4(a: &[[f64; 4]], idx: [usize; 4]) -> [__m256d; 4] {
    let p = rows4(a, idx);
    let [xy02, xy13] = halves2(p, 0);
    let [zw02, zw13] = halves2(p, 2);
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

/// Four `[f64; 3]` rows as three columns (no read past a row). Safety: every `idx` <
/// `a.len()`.
#[inline(always)]
unsafe fn load4_3(a: &[[f64; 3]], idx: [usize; 4]) -> [__m256d; 3] {
    let p = rows4(a, idx);
    let [xy02, xy13] = halves2(p, 0);
    let z = _mm256_set_pd(*p[3].add(2), *p[2].add(2), *p[1].add(2), *p[0].add(2));
    [
        _mm256_unpacklo_pd(xy02, xy13),
        _mm256_unpackhi_pd(xy02, xy13),
        z,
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

#[target_feature(enable = "avx,avx2")]
pub(super) unsafe fn pair_pass_avx2(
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
    let edges = Edges::<F64x4>::of(&p.bx);
    let law = p.law.splat::<F64x4>();
    let mut bad = M64x4(_mm256_setzero_pd());
    let mut q = 0;
    while q < body {
        let ii: [usize; 4] = std::array::from_fn(|t| pairs.get_unchecked(q + t)[0] as usize);
        let jj: [usize; 4] = std::array::from_fn(|t| pairs.get_unchecked(q + t)[1] as usize);
        let [x0, x1, x2, x3] = load4(pos, ii);
        let [y0, y1, y2, y3] = load4(pos, jj);
        let [u0, u1, u2] = load4_xyz(vel, ii);
        let [w0, w1, w2] = load4_xyz(vel, jj);
        let (f, bad_here) = kick(
            [F64x4(x0), F64x4(x1), F64x4(x2), F64x4(x3)],
            [F64x4(y0), F64x4(y1), F64x4(y2), F64x4(y3)],
            [F64x4(u0), F64x4(u1), F64x4(u2)],
            [F64x4(w0), F64x4(w1), F64x4(w2)],
            &edges,
            &law,
        );
        bad = F64x4::or(bad, bad_here);
        store4(&mut out[q..q + 4], [f[0].0, f[1].0, f[2].0]);
        q += 4;
    }
    let ok_body = !F64x4::any(bad);
    let ok_tail = scalar_pass(&pairs[body..n], pos, vel, &mut out[body..n], p);
    ok_body && ok_tail
}

#[target_feature(enable = "avx")]
pub(super) unsafe fn friction_pass(pairs: &[[u32; 2]], f: &FrictionIn, out: StepOut) -> bool {
    friction_pass_body(pairs, f, out)
}

#[target_feature(enable = "avx,avx2")]
pub(super) unsafe fn friction_pass_avx2(pairs: &[[u32; 2]], f: &FrictionIn, out: StepOut) -> bool {
    friction_pass_body(pairs, f, out)
}

#[target_feature(enable = "avx,avx2,avx512f,avx512vl")]
pub(super) unsafe fn friction_pass_512(pairs: &[[u32; 2]], f: &FrictionIn, out: StepOut) -> bool {
    friction_pass_body(pairs, f, out)
}

/// The frictional Hooke pair pass, four pairs a register: `contact::normal` and
/// `friction::frictional` over [`F64x4`], the tail by the scalar pass. Compiled once per
/// instruction set, inlined into its `target_feature` wrapper.
#[inline(always)]
unsafe fn friction_pass_body(pairs: &[[u32; 2]], f: &FrictionIn, out: StepOut) -> bool {
    let n = pairs.len();
    let v = f.v;
    assert!(
        [
            out.force.len(),
            out.torque_i.len(),
            out.torque_j.len(),
            out.xi.len()
        ]
        .iter()
        .all(|&l| l == n)
            && (!f.t.update || out.touching.len() == n),
        "{n} pairs, outputs of other lengths"
    );
    let body = n / 4 * 4;
    let top = pairs.iter().flatten().fold(0, |m: u32, &x| m.max(x));
    let rows = [
        f.pos.len(),
        v.est.len(),
        v.half.len(),
        v.omega_half.len(),
        v.omega_est.len(),
    ];
    assert!(
        n == 0 || rows.iter().all(|&l| (top as usize) < l),
        "pair index {top} out of range"
    );
    let edges = Edges::<F64x4>::of(&f.bx);
    let law = f.law.splat::<F64x4>();
    let t = f.t.splat::<F64x4>();
    let mut bad = M64x4(_mm256_setzero_pd());
    let mut q = 0;
    while q < body {
        let ii: [usize; 4] = std::array::from_fn(|k| pairs.get_unchecked(q + k)[0] as usize);
        let jj: [usize; 4] = std::array::from_fn(|k| pairs.get_unchecked(q + k)[1] as usize);
        let x = load4(f.pos, ii).map(F64x4);
        let y = load4(f.pos, jj).map(F64x4);
        let vi = load4_xyz(v.est, ii).map(F64x4);
        let vj = load4_xyz(v.est, jj).map(F64x4);
        let d = edges.separation(x, y);
        let c = normal(d, dot3(d, d), x[3] + y[3], vi, vj, &law);
        let sides = Sides {
            r: [x[3], y[3]],
            v_half: [
                load4_3(v.half, ii).map(F64x4),
                load4_3(v.half, jj).map(F64x4),
            ],
            v_est: [vi, vj],
            w_half: [
                load4_3(v.omega_half, ii).map(F64x4),
                load4_3(v.omega_half, jj).map(F64x4),
            ],
            w_est: [
                load4_3(v.omega_est, ii).map(F64x4),
                load4_3(v.omega_est, jj).map(F64x4),
            ],
        };
        let old = load4_3(out.xi, [q, q + 1, q + 2, q + 3]).map(F64x4);
        let r = frictional(d, &c, law.gamma, law.rate, &sides, old, &t);
        bad = F64x4::or(bad, c.overlap.gt(x[3].min(y[3])));
        for k in 0..3 {
            bad = F64x4::or(bad, r.force[k].not_finite());
        }
        store4(&mut out.force[q..q + 4], r.force.map(|x| x.0));
        store4(&mut out.torque_i[q..q + 4], r.torque[0].map(|x| x.0));
        store4(&mut out.torque_j[q..q + 4], r.torque[1].map(|x| x.0));
        if f.t.update {
            store4(&mut out.xi[q..q + 4], r.spring.map(|x| x.0));
            let m = _mm256_movemask_pd(r.touching.0);
            for k in 0..4 {
                *out.touching.get_unchecked_mut(q + k) = m & (1 << k) != 0;
            }
        }
        q += 4;
    }
    let ok_body = !F64x4::any(bad);
    let tail = StepOut {
        force: &mut out.force[body..],
        torque_i: &mut out.torque_i[body..],
        torque_j: &mut out.torque_j[body..],
        xi: &mut out.xi[body..],
        touching: if f.t.update {
            &mut out.touching[body..]
        } else {
            &mut []
        },
    };
    let ok_tail = scalar_friction_pass(&pairs[body..], f, tail);
    ok_body && ok_tail
}
