//! Four f64 lanes with elementwise arithmetic, for the pair loops: small
//! fixed loops the compiler turns into one AVX2 (or two SSE2) instruction
//! each. Every lane rounds exactly as the scalar operation would.

use std::ops::{Add, AddAssign, Div, Mul, Sub};

/// Lane count.
pub(crate) const LANES: usize = 4;

/// True when the AVX2 builds of the pair loops and the list scan can run
/// here (each has a scalar fallback with the same results).
#[inline]
pub(crate) fn have_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct F4(pub [f64; LANES]);

impl F4 {
    /// Lanes k..k+4 of `a`.
    #[inline(always)]
    pub fn load<const N: usize>(a: &[f64; N], k: usize) -> Self {
        let s: &[f64; LANES] = a[k..k + LANES].try_into().expect("four lanes");
        F4(*s)
    }

    /// (l0 + l1) + (l2 + l3): the fixed order in which lanes are combined.
    #[inline(always)]
    pub fn total(self) -> f64 {
        let l = self.0;
        (l[0] + l[1]) + (l[2] + l[3])
    }
}

// Written out lane by lane: straight-line code the SLP vectoriser packs.
macro_rules! lanewise {
    ($tr:ident, $f:ident, $op:tt) => {
        impl $tr for F4 {
            type Output = F4;
            #[inline(always)]
            fn $f(self, r: F4) -> F4 {
                let (a, b) = (self.0, r.0);
                F4([a[0] $op b[0], a[1] $op b[1], a[2] $op b[2], a[3] $op b[3]])
            }
        }
    };
}

lanewise!(Add, add, +);
lanewise!(Sub, sub, -);
lanewise!(Mul, mul, *);
lanewise!(Div, div, /);

impl AddAssign for F4 {
    #[inline(always)]
    fn add_assign(&mut self, r: F4) {
        *self = *self + r;
    }
}

/// Running lane sums of `C` components kept lane by lane (the components of
/// one lane side by side), for adding one pair's terms at a time; the same
/// sums as `[F4; C]`, transposed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Rows<const C: usize>(pub [[f64; C]; LANES]);

impl<const C: usize> Rows<C> {
    pub const ZERO: Self = Rows([[0.0; C]; LANES]);

    /// Add one pair's terms `t` to lane `lane % LANES`.
    #[inline(always)]
    pub fn add(&mut self, lane: usize, t: &[f64; C]) {
        let r = &mut self.0[lane % LANES];
        for c in 0..C {
            r[c] += t[c];
        }
    }

    #[inline(always)]
    pub fn to_lanes(self) -> [F4; C] {
        let mut l = [F4([0.0; LANES]); C];
        for (c, lc) in l.iter_mut().enumerate() {
            for (k, e) in lc.0.iter_mut().enumerate() {
                *e = self.0[k][c];
            }
        }
        l
    }

    #[inline(always)]
    pub fn from_lanes(l: &[F4; C]) -> Self {
        let mut r = Self::ZERO;
        for (c, lc) in l.iter().enumerate() {
            for (k, &e) in lc.0.iter().enumerate() {
                r.0[k][c] = e;
            }
        }
        r
    }

    /// Component c's lanes combined as [`F4::total`] does.
    #[inline(always)]
    pub fn total(&self, c: usize) -> f64 {
        let r = &self.0;
        (r[0][c] + r[1][c]) + (r[2][c] + r[3][c])
    }
}

/// `acc[c] += f[c][k..k + 4]` for every lane group k < n (n a multiple of
/// 4, at most N): partial sums of pair terms, lane by lane. With `AVX` the
/// loop is written with AVX intrinsics (the compiler's own vectorisation of
/// it shuffles lanes about); the caller must then run with AVX enabled.
#[inline(always)]
pub(crate) fn lane_sums<const AVX: bool, const C: usize, const N: usize>(
    f: &[[f64; N]; C],
    n: usize,
    acc: &mut [F4; C],
) {
    let n = n.min(N) / LANES * LANES;
    #[cfg(target_arch = "x86_64")]
    if AVX {
        // SAFETY: AVX is enabled in the caller (see above); k + 4 <= n <= N.
        unsafe { lane_sums_avx(f, n, acc) };
        return;
    }
    for k in (0..n).step_by(LANES) {
        for (a, fc) in acc.iter_mut().zip(f) {
            *a += F4::load(fc, k);
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
#[inline]
unsafe fn lane_sums_avx<const C: usize, const N: usize>(
    f: &[[f64; N]; C],
    n: usize,
    acc: &mut [F4; C],
) {
    use std::arch::x86_64::{__m256d, _mm256_add_pd, _mm256_loadu_pd, _mm256_storeu_pd};
    let mut r: [__m256d; C] = [_mm256_loadu_pd(acc[0].0.as_ptr()); C];
    for c in 0..C {
        r[c] = _mm256_loadu_pd(acc[c].0.as_ptr());
    }
    let mut k = 0;
    while k + LANES <= n {
        for c in 0..C {
            r[c] = _mm256_add_pd(r[c], _mm256_loadu_pd(f[c].as_ptr().add(k)));
        }
        k += LANES;
    }
    for c in 0..C {
        _mm256_storeu_pd(acc[c].0.as_mut_ptr(), r[c]);
    }
}

/// Lanes l < 4 of component c: `a[idx[l]][c]`, for every c < S.
///
/// # Safety
/// Every `idx[l] < a.len()`, and with `AVX` the caller runs with AVX2
/// enabled (and `S * a.len()` fits in an i32).
#[inline(always)]
pub(crate) unsafe fn gather<const AVX: bool, const S: usize>(
    a: &[[f64; S]],
    idx: &[u32; LANES],
) -> [F4; S] {
    #[cfg(target_arch = "x86_64")]
    if AVX {
        return gather_avx2(a, idx);
    }
    let mut out = [F4([0.0; LANES]); S];
    for (l, &j) in idx.iter().enumerate() {
        debug_assert!((j as usize) < a.len());
        let r = a.get_unchecked(j as usize);
        for c in 0..S {
            out[c].0[l] = r[c];
        }
    }
    out
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn gather_avx2<const S: usize>(a: &[[f64; S]], idx: &[u32; LANES]) -> [F4; S] {
    use std::arch::x86_64::*;
    debug_assert!(idx.iter().all(|&j| (j as usize) < a.len()));
    let jv = _mm_loadu_si128(idx.as_ptr() as *const __m128i);
    let js = match S {
        1 => jv,
        2 => _mm_slli_epi32::<1>(jv),
        3 => _mm_add_epi32(_mm_slli_epi32::<1>(jv), jv),
        _ => _mm_mullo_epi32(jv, _mm_set1_epi32(S as i32)),
    };
    let base = a.as_ptr() as *const f64;
    let mut out = [F4([0.0; LANES]); S];
    for (c, o) in out.iter_mut().enumerate() {
        let g = _mm256_i32gather_pd::<8>(base.add(c), js);
        _mm256_storeu_pd(o.0.as_mut_ptr(), g);
    }
    out
}

/// Rows `j[0..4]` of an array of `[f64; 3]` as three lanes (the first
/// components of the four rows, the second, the third): the values of an
/// AVX2 gather, read with plain loads and shuffles (gathers of strided rows
/// are several times slower on some CPUs). Reads only the rows' own bytes.
///
/// # Safety
/// AVX2 is present and every `j[l]` indexes a row of `base`'s array.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub(crate) unsafe fn rows3_avx2(
    base: *const [f64; 3],
    j: [usize; LANES],
) -> [std::arch::x86_64::__m256d; 3] {
    use std::arch::x86_64::*;
    let p = |l: usize| base.add(j[l]) as *const f64;
    // (a0 a1 c0 c1) and (b0 b1 d0 d1) for rows a, b, c, d.
    let q0 = _mm256_insertf128_pd::<1>(
        _mm256_castpd128_pd256(_mm_loadu_pd(p(0))),
        _mm_loadu_pd(p(2)),
    );
    let q1 = _mm256_insertf128_pd::<1>(
        _mm256_castpd128_pd256(_mm_loadu_pd(p(1))),
        _mm_loadu_pd(p(3)),
    );
    let lo = _mm_loadh_pd(_mm_load_sd(p(0).add(2)), p(1).add(2));
    let hi = _mm_loadh_pd(_mm_load_sd(p(2).add(2)), p(3).add(2));
    [
        _mm256_unpacklo_pd(q0, q1),
        _mm256_unpackhi_pd(q0, q1),
        _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(lo), hi),
    ]
}

/// Entries `j[0..4]` of an f64 array as one lane group, as
/// [`rows3_avx2`] (scalar loads: quicker than a gather here too).
///
/// # Safety
/// AVX2 is present and every `j[l]` indexes an entry of `base`'s array.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub(crate) unsafe fn col_avx2(base: *const f64, j: [usize; LANES]) -> std::arch::x86_64::__m256d {
    use std::arch::x86_64::*;
    let lo = _mm_loadh_pd(_mm_load_sd(base.add(j[0])), base.add(j[1]));
    let hi = _mm_loadh_pd(_mm_load_sd(base.add(j[2])), base.add(j[3]));
    _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(lo), hi)
}

/// As [`rows3_avx2`] for rows of six (a `Sym6`): the first four
/// components a 4×4 transpose.
///
/// # Safety
/// AVX2 is present and every `j[l]` indexes a row of `base`'s array.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub(crate) unsafe fn rows6_avx2(
    base: *const [f64; 6],
    j: [usize; LANES],
) -> [std::arch::x86_64::__m256d; 6] {
    use std::arch::x86_64::*;
    let p = |l: usize| base.add(j[l]) as *const f64;
    let r = transpose4([0, 1, 2, 3].map(|l| _mm256_loadu_pd(p(l))));
    // The last two: (a4 a5 c4 c5) and (b4 b5 d4 d5).
    let q0 = _mm256_insertf128_pd::<1>(
        _mm256_castpd128_pd256(_mm_loadu_pd(p(0).add(4))),
        _mm_loadu_pd(p(2).add(4)),
    );
    let q1 = _mm256_insertf128_pd::<1>(
        _mm256_castpd128_pd256(_mm_loadu_pd(p(1).add(4))),
        _mm_loadu_pd(p(3).add(4)),
    );
    [
        r[0],
        r[1],
        r[2],
        r[3],
        _mm256_unpacklo_pd(q0, q1),
        _mm256_unpackhi_pd(q0, q1),
    ]
}

/// The 4×4 transpose of four lane groups: lane l of group g becomes lane g
/// of group l.
///
/// # Safety
/// AVX is present.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
#[inline]
pub(crate) unsafe fn transpose4(
    r: [std::arch::x86_64::__m256d; 4],
) -> [std::arch::x86_64::__m256d; 4] {
    use std::arch::x86_64::*;
    let t0 = _mm256_unpacklo_pd(r[0], r[1]);
    let t1 = _mm256_unpackhi_pd(r[0], r[1]);
    let t2 = _mm256_unpacklo_pd(r[2], r[3]);
    let t3 = _mm256_unpackhi_pd(r[2], r[3]);
    [
        _mm256_permute2f128_pd::<0x20>(t0, t2),
        _mm256_permute2f128_pd::<0x20>(t1, t3),
        _mm256_permute2f128_pd::<0x31>(t0, t2),
        _mm256_permute2f128_pd::<0x31>(t1, t3),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lanes_round_as_scalars() {
        let a = F4([1.0 / 3.0, -2.5, 1e300, 0.1]);
        let b = F4([3.0, 0.7, 1e10, -0.2]);
        let s = (a * b + a) / b - a;
        for k in 0..LANES {
            let (x, y) = (a.0[k], b.0[k]);
            assert_eq!(s.0[k].to_bits(), ((x * y + x) / y - x).to_bits());
        }
        // Rows: the same sums transposed; one pair at a time into a lane.
        let mut r = Rows::<2>::ZERO;
        for (k, (&x, &y)) in a.0.iter().zip(&b.0).enumerate() {
            r.add(k + 4, &[x, y]);
        }
        assert_eq!(r.to_lanes(), [a, b]);
        assert_eq!(Rows::from_lanes(&[a, b]), r);
        assert_eq!(Rows::from_lanes(&[F4([1.0, 2.0, 3.0, 4.0])]).total(0), 10.0);
        // Lane sums: the portable loop and the AVX one agree bit for bit.
        let mut f = [[0.0; 16]; 2];
        for (k, e) in f[0].iter_mut().enumerate() {
            *e = 1.0 / (k as f64 + 0.7);
        }
        for (k, e) in f[1].iter_mut().enumerate() {
            *e = (k as f64).sin() * 1e-3;
        }
        let mut a = [F4([0.1; LANES]); 2];
        lane_sums::<false, 2, 16>(&f, 12, &mut a);
        let want = |c: usize, l: usize| 0.1 + f[c][l] + f[c][4 + l] + f[c][8 + l];
        for (c, ac) in a.iter().enumerate() {
            for (l, &e) in ac.0.iter().enumerate() {
                assert_eq!(e.to_bits(), want(c, l).to_bits());
            }
        }
        // Gathers: portable and AVX2 agree.
        let rows: Vec<[f64; 3]> = (0..9)
            .map(|k| [k as f64, 0.5 * k as f64, -(k as f64)])
            .collect();
        let idx = [7u32, 0, 3, 8];
        // SAFETY: indices < 9.
        let g = unsafe { gather::<false, 3>(&rows, &idx) };
        assert_eq!(g[1], F4([3.5, 0.0, 1.5, 4.0]));
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: AVX2 is present; indices < 9.
            assert_eq!(unsafe { gather_avx2::<3>(&rows, &idx) }, g);
            // Row loads: the gathered values, also for the last row.
            let rows6: Vec<[f64; 6]> = (0..9)
                .map(|k| std::array::from_fn(|c| k as f64 + 0.1 * c as f64))
                .collect();
            let js = idx.map(|j| j as usize);
            let lanes = |v: std::arch::x86_64::__m256d| {
                let mut o = [0.0; LANES];
                // SAFETY: AVX is present; o holds four f64.
                unsafe { std::arch::x86_64::_mm256_storeu_pd(o.as_mut_ptr(), v) };
                F4(o)
            };
            // SAFETY: AVX2 is present; indices < 9.
            let (r3, r6, g6) = unsafe {
                (
                    rows3_avx2(rows.as_ptr(), js),
                    rows6_avx2(rows6.as_ptr(), js),
                    gather_avx2::<6>(&rows6, &idx),
                )
            };
            assert_eq!(r3.map(lanes), g);
            let col: Vec<f64> = rows.iter().map(|r| r[1]).collect();
            // SAFETY: AVX2 is present; indices < 9.
            assert_eq!(lanes(unsafe { col_avx2(col.as_ptr(), js) }), g[1]);
            assert_eq!(r6.map(lanes), g6);
        }
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx") {
            let mut b = [F4([0.1; LANES]); 2];
            // SAFETY: AVX is present (checked above).
            unsafe { lane_sums_avx(&f, 12, &mut b) };
            assert_eq!(a, b);
        }
    }
}
