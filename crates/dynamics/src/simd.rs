//! `F<I>`: [`LANES`] f32 values operated on together, in the registers of instruction set `I`.
//!
//! The kernels are written once on `F<I>` and compiled three times (see `crate::kernel`):
//! - [`Avx512`]: one `__m512` per `F`, explicit AVX-512F intrinsics, fused multiply-add, and
//!   sqrt, 1 / sqrt and 1 / x from the 14-bit `rsqrt14` / `rcp14` estimates and one Newton step
//!   (within 1 ulp, measured 0.6 ulp; `vsqrtps` / `vdivps` take 10-12 cycles of the one divider
//!   per 16 lanes, and seventeen of them per block bounded the step);
//! - [`Avx2`]: two `__m256`, explicit AVX2 + FMA intrinsics, fused multiply-add, IEEE sqrt and
//!   division;
//! - [`Scalar`]: a `[f32; LANES]` and lane loops (LLVM vectorises them for the baseline target),
//!   with [`F::mul_add`] as a multiply then an add (a fused one would be a libm call per lane on
//!   a CPU without FMA), IEEE sqrt and division.
//!
//! Explicit intrinsics, not lane loops, in the two AVX builds: with `f32::mul_add` in lane loops
//! LLVM's SLP vectoriser split much of the kernel into 256-bit halves and shuffles (measured 15-38 %
//! slower than without FMA). Add, sub, mul, min, max, abs, neg and select round the same in every
//! build; fused multiply-adds (AVX builds) and the AVX-512 estimates do not, so the builds agree to
//! rounding, not bit for bit (bounded in `crate::tests`).

use std::ops::{Add, AddAssign, Div, Mul, Neg, Sub};

use crate::blocks::{LANES, Lane};

/// An instruction set the kernels can be compiled for: how one `F` is held and operated on.
///
/// # Safety contract of the AVX impls
/// `Avx2` and `Avx512` call `std::arch` intrinsics from `#[inline(always)]` functions without a
/// `#[target_feature]` of their own. They are instantiated only by `crate::kernel`'s
/// `task_body_avx2` / `task_body_avx512`, which carry the target features and are called only
/// after `is_x86_feature_detected!` said the CPU has them.
pub(crate) trait Isa: Copy + 'static {
    /// The register(s) of one `F`.
    type R: Copy;
    fn splat(v: f32) -> Self::R;
    fn load(l: &Lane) -> Self::R;
    fn store(r: Self::R) -> Lane;
    fn add(a: Self::R, b: Self::R) -> Self::R;
    fn sub(a: Self::R, b: Self::R) -> Self::R;
    fn mul(a: Self::R, b: Self::R) -> Self::R;
    fn div(a: Self::R, b: Self::R) -> Self::R;
    /// a * b + c (fused in the AVX builds).
    fn mul_add(a: Self::R, b: Self::R, c: Self::R) -> Self::R;
    /// a * b - c (fused in the AVX builds).
    fn mul_sub(a: Self::R, b: Self::R, c: Self::R) -> Self::R;
    /// c - a * b (fused in the AVX builds).
    fn neg_mul_add(a: Self::R, b: Self::R, c: Self::R) -> Self::R;
    /// -(a * b) - c (fused in the AVX builds).
    fn neg_mul_sub(a: Self::R, b: Self::R, c: Self::R) -> Self::R;
    /// `a < b ? a : b` per lane.
    fn min(a: Self::R, b: Self::R) -> Self::R;
    /// `a > b ? a : b` per lane.
    fn max(a: Self::R, b: Self::R) -> Self::R;
    fn sqrt(a: Self::R) -> Self::R;
    /// 1 / sqrt(a) for a > 0.
    fn rsqrt(a: Self::R) -> Self::R;
    /// 1 / a for a != 0.
    fn recip(a: Self::R) -> Self::R;
    fn abs(a: Self::R) -> Self::R;
    fn neg(a: Self::R) -> Self::R;
    /// Per lane: `a` where x > than, else `b`.
    fn gt_select(x: Self::R, than: Self::R, a: Self::R, b: Self::R) -> Self::R;
    /// Per lane: `a` where x != other (or unordered), else `b`.
    fn ne_select(x: Self::R, other: Self::R, a: Self::R, b: Self::R) -> Self::R;
}

/// One f32 per lane.
#[repr(transparent)]
pub(crate) struct F<I: Isa>(I::R);

impl<I: Isa> Clone for F<I> {
    #[inline(always)]
    fn clone(&self) -> Self {
        *self
    }
}
impl<I: Isa> Copy for F<I> {}

macro_rules! binary {
    ($trait:ident, $method:ident) => {
        impl<I: Isa> $trait for F<I> {
            type Output = F<I>;
            #[inline(always)]
            fn $method(self, o: F<I>) -> F<I> {
                F(I::$method(self.0, o.0))
            }
        }
        impl<I: Isa> $trait<f32> for F<I> {
            type Output = F<I>;
            #[inline(always)]
            fn $method(self, o: f32) -> F<I> {
                F(I::$method(self.0, I::splat(o)))
            }
        }
        impl<I: Isa> $trait<F<I>> for f32 {
            type Output = F<I>;
            #[inline(always)]
            fn $method(self, o: F<I>) -> F<I> {
                F(I::$method(I::splat(self), o.0))
            }
        }
    };
}

binary!(Add, add);
binary!(Sub, sub);
binary!(Mul, mul);
binary!(Div, div);

impl<I: Isa> Neg for F<I> {
    type Output = F<I>;
    #[inline(always)]
    fn neg(self) -> F<I> {
        F(I::neg(self.0))
    }
}

impl<I: Isa> AddAssign for F<I> {
    #[inline(always)]
    fn add_assign(&mut self, o: F<I>) {
        *self = *self + o;
    }
}

impl<I: Isa> F<I> {
    #[inline(always)]
    pub fn splat(v: f32) -> Self {
        F(I::splat(v))
    }

    #[inline(always)]
    pub fn load(l: &Lane) -> Self {
        F(I::load(l))
    }

    #[inline(always)]
    pub fn lanes(self) -> Lane {
        I::store(self.0)
    }

    /// self * b + c: one rounding in the AVX builds, two in the scalar one.
    #[inline(always)]
    pub fn mul_add(self, b: impl Into<F<I>>, c: F<I>) -> Self {
        F(I::mul_add(self.0, b.into().0, c.0))
    }

    /// self * b - c: one rounding in the AVX builds, two in the scalar one.
    #[inline(always)]
    pub fn mul_sub(self, b: impl Into<F<I>>, c: F<I>) -> Self {
        F(I::mul_sub(self.0, b.into().0, c.0))
    }

    /// c - self * b: one rounding in the AVX builds, two in the scalar one.
    #[inline(always)]
    pub fn neg_mul_add(self, b: impl Into<F<I>>, c: F<I>) -> Self {
        F(I::neg_mul_add(self.0, b.into().0, c.0))
    }

    /// -(self * b) - c: one rounding in the AVX builds, two in the scalar one.
    #[inline(always)]
    pub fn neg_mul_sub(self, b: impl Into<F<I>>, c: F<I>) -> Self {
        F(I::neg_mul_sub(self.0, b.into().0, c.0))
    }

    #[inline(always)]
    pub fn sqrt(self) -> Self {
        F(I::sqrt(self.0))
    }

    /// 1 / sqrt(self), self > 0.
    #[inline(always)]
    pub fn rsqrt(self) -> Self {
        F(I::rsqrt(self.0))
    }

    /// 1 / self, self != 0.
    #[inline(always)]
    pub fn recip(self) -> Self {
        F(I::recip(self.0))
    }

    #[inline(always)]
    pub fn abs(self) -> Self {
        F(I::abs(self.0))
    }

    /// Lane-wise minimum (inputs are never NaN in the kernels).
    #[inline(always)]
    pub fn min(self, o: F<I>) -> Self {
        F(I::min(self.0, o.0))
    }

    /// Lane-wise maximum (inputs are never NaN in the kernels).
    #[inline(always)]
    pub fn max(self, o: F<I>) -> Self {
        F(I::max(self.0, o.0))
    }

    #[inline(always)]
    pub fn clamp(self, lo: F<I>, hi: F<I>) -> Self {
        self.max(lo).min(hi)
    }

    /// Per lane: `a` where self > `than`, else `b`.
    #[inline(always)]
    pub fn gt_select(self, than: F<I>, a: F<I>, b: F<I>) -> Self {
        F(I::gt_select(self.0, than.0, a.0, b.0))
    }

    /// Per lane: `a` where self != `other`, else `b`.
    #[inline(always)]
    pub fn ne_select(self, other: F<I>, a: F<I>, b: F<I>) -> Self {
        F(I::ne_select(self.0, other.0, a.0, b.0))
    }
}

impl<I: Isa> From<f32> for F<I> {
    #[inline(always)]
    fn from(v: f32) -> Self {
        F::splat(v)
    }
}

/// The portable build: lane loops, no fused multiply-add.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Scalar;

#[inline(always)]
fn lanewise(f: impl Fn(usize) -> f32) -> Lane {
    let mut r = [0.0; LANES];
    for i in 0..LANES {
        r[i] = f(i);
    }
    r
}

impl Isa for Scalar {
    type R = Lane;
    #[inline(always)]
    fn splat(v: f32) -> Lane {
        [v; LANES]
    }
    #[inline(always)]
    fn load(l: &Lane) -> Lane {
        *l
    }
    #[inline(always)]
    fn store(r: Lane) -> Lane {
        r
    }
    #[inline(always)]
    fn add(a: Lane, b: Lane) -> Lane {
        lanewise(|i| a[i] + b[i])
    }
    #[inline(always)]
    fn sub(a: Lane, b: Lane) -> Lane {
        lanewise(|i| a[i] - b[i])
    }
    #[inline(always)]
    fn mul(a: Lane, b: Lane) -> Lane {
        lanewise(|i| a[i] * b[i])
    }
    #[inline(always)]
    fn div(a: Lane, b: Lane) -> Lane {
        lanewise(|i| a[i] / b[i])
    }
    #[inline(always)]
    fn mul_add(a: Lane, b: Lane, c: Lane) -> Lane {
        lanewise(|i| a[i] * b[i] + c[i])
    }
    #[inline(always)]
    fn mul_sub(a: Lane, b: Lane, c: Lane) -> Lane {
        lanewise(|i| a[i] * b[i] - c[i])
    }
    #[inline(always)]
    fn neg_mul_add(a: Lane, b: Lane, c: Lane) -> Lane {
        lanewise(|i| c[i] - a[i] * b[i])
    }
    #[inline(always)]
    fn neg_mul_sub(a: Lane, b: Lane, c: Lane) -> Lane {
        lanewise(|i| -(a[i] * b[i]) - c[i])
    }
    #[inline(always)]
    fn min(a: Lane, b: Lane) -> Lane {
        lanewise(|i| if a[i] < b[i] { a[i] } else { b[i] })
    }
    #[inline(always)]
    fn max(a: Lane, b: Lane) -> Lane {
        lanewise(|i| if a[i] > b[i] { a[i] } else { b[i] })
    }
    #[inline(always)]
    fn sqrt(a: Lane) -> Lane {
        lanewise(|i| a[i].sqrt())
    }
    #[inline(always)]
    fn rsqrt(a: Lane) -> Lane {
        lanewise(|i| 1.0 / a[i].sqrt())
    }
    #[inline(always)]
    fn recip(a: Lane) -> Lane {
        lanewise(|i| 1.0 / a[i])
    }
    #[inline(always)]
    fn abs(a: Lane) -> Lane {
        lanewise(|i| a[i].abs())
    }
    #[inline(always)]
    fn neg(a: Lane) -> Lane {
        lanewise(|i| -a[i])
    }
    #[inline(always)]
    fn gt_select(x: Lane, than: Lane, a: Lane, b: Lane) -> Lane {
        lanewise(|i| if x[i] > than[i] { a[i] } else { b[i] })
    }
    #[inline(always)]
    fn ne_select(x: Lane, other: Lane, a: Lane, b: Lane) -> Lane {
        lanewise(|i| if x[i] != other[i] { a[i] } else { b[i] })
    }
}

#[cfg(target_arch = "x86_64")]
pub(crate) use x86::{Avx2, Avx512};

#[cfg(target_arch = "x86_64")]
mod x86 {
    // SAFETY (every `unsafe` block of this module): the intrinsics need AVX2 + FMA (`Avx2`) or
    // AVX-512F (`Avx512`), which the only callers checked at run time (see the trait docs).
    use std::arch::x86_64::*;

    use super::Isa;
    use crate::blocks::{LANES, Lane};

    /// AVX2 + FMA: a block is two 256-bit registers.
    #[derive(Debug, Clone, Copy)]
    pub(crate) struct Avx2;

    /// AVX-512F: a block is one 512-bit register.
    #[derive(Debug, Clone, Copy)]
    pub(crate) struct Avx512;

    macro_rules! pair {
        ($f:ident, $($x:ident),+) => {
            unsafe { [$f($($x[0]),+), $f($($x[1]),+)] }
        };
    }

    impl Isa for Avx2 {
        type R = [__m256; 2];
        #[inline(always)]
        fn splat(v: f32) -> Self::R {
            let x = unsafe { _mm256_set1_ps(v) };
            [x, x]
        }
        #[inline(always)]
        fn load(l: &Lane) -> Self::R {
            let p = l.as_ptr();
            // SAFETY: `l` holds LANES = 16 f32, two unaligned 8-lane loads stay inside it.
            unsafe { [_mm256_loadu_ps(p), _mm256_loadu_ps(p.add(LANES / 2))] }
        }
        #[inline(always)]
        fn store(r: Self::R) -> Lane {
            let mut l = [0.0; LANES];
            let p = l.as_mut_ptr();
            // SAFETY: two 8-lane stores inside the 16-lane array.
            unsafe {
                _mm256_storeu_ps(p, r[0]);
                _mm256_storeu_ps(p.add(LANES / 2), r[1]);
            }
            l
        }
        #[inline(always)]
        fn add(a: Self::R, b: Self::R) -> Self::R {
            pair!(_mm256_add_ps, a, b)
        }
        #[inline(always)]
        fn sub(a: Self::R, b: Self::R) -> Self::R {
            pair!(_mm256_sub_ps, a, b)
        }
        #[inline(always)]
        fn mul(a: Self::R, b: Self::R) -> Self::R {
            pair!(_mm256_mul_ps, a, b)
        }
        #[inline(always)]
        fn div(a: Self::R, b: Self::R) -> Self::R {
            pair!(_mm256_div_ps, a, b)
        }
        #[inline(always)]
        fn mul_add(a: Self::R, b: Self::R, c: Self::R) -> Self::R {
            pair!(_mm256_fmadd_ps, a, b, c)
        }
        #[inline(always)]
        fn mul_sub(a: Self::R, b: Self::R, c: Self::R) -> Self::R {
            pair!(_mm256_fmsub_ps, a, b, c)
        }
        #[inline(always)]
        fn neg_mul_add(a: Self::R, b: Self::R, c: Self::R) -> Self::R {
            pair!(_mm256_fnmadd_ps, a, b, c)
        }
        #[inline(always)]
        fn neg_mul_sub(a: Self::R, b: Self::R, c: Self::R) -> Self::R {
            pair!(_mm256_fnmsub_ps, a, b, c)
        }
        #[inline(always)]
        fn min(a: Self::R, b: Self::R) -> Self::R {
            pair!(_mm256_min_ps, a, b)
        }
        #[inline(always)]
        fn max(a: Self::R, b: Self::R) -> Self::R {
            pair!(_mm256_max_ps, a, b)
        }
        #[inline(always)]
        fn sqrt(a: Self::R) -> Self::R {
            pair!(_mm256_sqrt_ps, a)
        }
        #[inline(always)]
        fn rsqrt(a: Self::R) -> Self::R {
            Self::div(Self::splat(1.0), Self::sqrt(a))
        }
        #[inline(always)]
        fn recip(a: Self::R) -> Self::R {
            Self::div(Self::splat(1.0), a)
        }
        #[inline(always)]
        fn abs(a: Self::R) -> Self::R {
            let m = unsafe { _mm256_set1_ps(-0.0) };
            unsafe { [_mm256_andnot_ps(m, a[0]), _mm256_andnot_ps(m, a[1])] }
        }
        #[inline(always)]
        fn neg(a: Self::R) -> Self::R {
            let m = unsafe { _mm256_set1_ps(-0.0) };
            unsafe { [_mm256_xor_ps(a[0], m), _mm256_xor_ps(a[1], m)] }
        }
        #[inline(always)]
        fn gt_select(x: Self::R, than: Self::R, a: Self::R, b: Self::R) -> Self::R {
            let sel = |k: usize| unsafe {
                _mm256_blendv_ps(b[k], a[k], _mm256_cmp_ps::<_CMP_GT_OQ>(x[k], than[k]))
            };
            [sel(0), sel(1)]
        }
        #[inline(always)]
        fn ne_select(x: Self::R, other: Self::R, a: Self::R, b: Self::R) -> Self::R {
            let sel = |k: usize| unsafe {
                _mm256_blendv_ps(b[k], a[k], _mm256_cmp_ps::<_CMP_NEQ_UQ>(x[k], other[k]))
            };
            [sel(0), sel(1)]
        }
    }

    impl Isa for Avx512 {
        type R = __m512;
        #[inline(always)]
        fn splat(v: f32) -> __m512 {
            unsafe { _mm512_set1_ps(v) }
        }
        #[inline(always)]
        fn load(l: &Lane) -> __m512 {
            // SAFETY: `l` holds exactly 16 f32.
            unsafe { _mm512_loadu_ps(l.as_ptr()) }
        }
        #[inline(always)]
        fn store(r: __m512) -> Lane {
            let mut l = [0.0; LANES];
            // SAFETY: one 16-lane store into the 16-lane array.
            unsafe { _mm512_storeu_ps(l.as_mut_ptr(), r) };
            l
        }
        #[inline(always)]
        fn add(a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_add_ps(a, b) }
        }
        #[inline(always)]
        fn sub(a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_sub_ps(a, b) }
        }
        #[inline(always)]
        fn mul(a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_mul_ps(a, b) }
        }
        #[inline(always)]
        fn div(a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_div_ps(a, b) }
        }
        #[inline(always)]
        fn mul_add(a: __m512, b: __m512, c: __m512) -> __m512 {
            unsafe { _mm512_fmadd_ps(a, b, c) }
        }
        #[inline(always)]
        fn mul_sub(a: __m512, b: __m512, c: __m512) -> __m512 {
            unsafe { _mm512_fmsub_ps(a, b, c) }
        }
        #[inline(always)]
        fn neg_mul_add(a: __m512, b: __m512, c: __m512) -> __m512 {
            unsafe { _mm512_fnmadd_ps(a, b, c) }
        }
        #[inline(always)]
        fn neg_mul_sub(a: __m512, b: __m512, c: __m512) -> __m512 {
            unsafe { _mm512_fnmsub_ps(a, b, c) }
        }
        #[inline(always)]
        fn min(a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_min_ps(a, b) }
        }
        #[inline(always)]
        fn max(a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_max_ps(a, b) }
        }
        #[inline(always)]
        fn sqrt(a: __m512) -> __m512 {
            // t = a y0 ~ sqrt(a) from the 14-bit estimate y0 ~ 1 / sqrt(a), then one Newton step
            // on the residual a - t^2 (a = 0: y0 is finite by the max, t = 0).
            unsafe {
                let y0 = _mm512_rsqrt14_ps(_mm512_max_ps(a, _mm512_set1_ps(f32::MIN_POSITIVE)));
                let t = _mm512_mul_ps(a, y0);
                let r = _mm512_fnmadd_ps(t, t, a);
                _mm512_fmadd_ps(r, _mm512_mul_ps(y0, _mm512_set1_ps(0.5)), t)
            }
        }
        #[inline(always)]
        fn rsqrt(a: __m512) -> __m512 {
            // y1 = y0 + y0 / 2 (1 - a y0^2): one Newton step from the 14-bit estimate.
            unsafe {
                let y0 = _mm512_rsqrt14_ps(a);
                let e = _mm512_fnmadd_ps(_mm512_mul_ps(a, y0), y0, _mm512_set1_ps(1.0));
                _mm512_fmadd_ps(_mm512_mul_ps(y0, _mm512_set1_ps(0.5)), e, y0)
            }
        }
        #[inline(always)]
        fn recip(a: __m512) -> __m512 {
            // y1 = y0 + y0 (1 - a y0): one Newton step from the 14-bit estimate.
            unsafe {
                let y0 = _mm512_rcp14_ps(a);
                _mm512_fmadd_ps(y0, _mm512_fnmadd_ps(a, y0, _mm512_set1_ps(1.0)), y0)
            }
        }
        #[inline(always)]
        fn abs(a: __m512) -> __m512 {
            unsafe { _mm512_abs_ps(a) }
        }
        #[inline(always)]
        fn neg(a: __m512) -> __m512 {
            unsafe {
                _mm512_castsi512_ps(_mm512_xor_si512(
                    _mm512_castps_si512(a),
                    _mm512_set1_epi32(i32::MIN),
                ))
            }
        }
        #[inline(always)]
        fn gt_select(x: __m512, than: __m512, a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_mask_blend_ps(_mm512_cmp_ps_mask::<_CMP_GT_OQ>(x, than), b, a) }
        }
        #[inline(always)]
        fn ne_select(x: __m512, other: __m512, a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_mask_blend_ps(_mm512_cmp_ps_mask::<_CMP_NEQ_UQ>(x, other), b, a) }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check<I: Isa>() {
        let mut a = [0.0; LANES];
        for (i, v) in a.iter_mut().enumerate() {
            *v = i as f32 - 3.0;
        }
        let x = F::<I>::load(&a);
        let y = (x * x + 1.0).lanes();
        let f = x.mul_add(x, F::splat(1.0)).lanes();
        let fs = x.mul_sub(x, F::splat(1.0)).lanes();
        let fn_ = x.neg_mul_add(x, F::splat(1.0)).lanes();
        let fns = x.neg_mul_sub(x, F::splat(1.0)).lanes();
        let abs = x.abs().lanes();
        let neg = (-x).lanes();
        let clamped = x.clamp(F::splat(-1.0), F::splat(2.0)).lanes();
        let s = x
            .gt_select(F::splat(0.0), F::splat(1.0), F::splat(-1.0))
            .lanes();
        let n = x
            .ne_select(F::splat(0.0), F::splat(1.0), F::splat(-1.0))
            .lanes();
        let sq = (x * x).sqrt().lanes();
        let d = (1.0 / (x * x + 1.0)).lanes();
        for i in 0..LANES {
            assert_eq!(y[i], a[i] * a[i] + 1.0);
            // Exact in every build: small integers.
            assert_eq!(f[i], a[i] * a[i] + 1.0);
            assert_eq!(fs[i], a[i] * a[i] - 1.0);
            assert_eq!(fn_[i], 1.0 - a[i] * a[i]);
            assert_eq!(fns[i], -(a[i] * a[i]) - 1.0);
            assert_eq!(abs[i], a[i].abs());
            assert_eq!(neg[i].to_bits(), (-a[i]).to_bits());
            assert_eq!(clamped[i], a[i].clamp(-1.0, 2.0));
            assert_eq!(s[i], if a[i] > 0.0 { 1.0 } else { -1.0 });
            assert_eq!(n[i], if a[i] != 0.0 { 1.0 } else { -1.0 });
            // Within 1 ulp (the AVX-512 sqrt is an estimate and a Newton step).
            assert!(
                (sq[i] - a[i].abs()).abs() <= 1.2e-7 * a[i].abs(),
                "{} {}",
                sq[i],
                a[i]
            );
            assert_eq!(d[i], 1.0 / (a[i] * a[i] + 1.0));
        }
    }

    /// Worst relative errors of sqrt, rsqrt and recip in build `I` against f64, over values from
    /// 1e-30 to 1e30 (and sqrt(0) = 0).
    fn worst_errors<I: Isa>() -> [f64; 3] {
        let mut worst = [0.0f64; 3];
        let mut x = 1e-30f32;
        while x < 1e30 {
            let mut a = [0.0; LANES];
            for (i, v) in a.iter_mut().enumerate() {
                *v = x * (1.0 + i as f32 / 7.3);
            }
            let v = F::<I>::load(&a);
            let got = [v.sqrt().lanes(), v.rsqrt().lanes(), v.recip().lanes()];
            for i in 0..LANES {
                let t = f64::from(a[i]);
                let want = [t.sqrt(), 1.0 / t.sqrt(), 1.0 / t];
                for k in 0..3 {
                    worst[k] = worst[k].max((f64::from(got[k][i]) - want[k]).abs() / want[k]);
                }
            }
            x *= 1.37;
        }
        assert_eq!(F::<I>::splat(0.0).sqrt().lanes(), [0.0; LANES]);
        worst
    }

    /// The AVX-512 build's sqrt, 1 / sqrt and reciprocal are a 14-bit estimate and one Newton
    /// step (see `Avx512`): within 1 ulp (1.2e-7 relative; measured 6-7.3e-8 over this range),
    /// as the other builds' IEEE 754 sqrt and division are (1 / sqrt(x): two roundings).
    #[test]
    fn square_roots_and_reciprocals_are_within_one_ulp() {
        let exact = worst_errors::<Scalar>();
        assert!(exact.iter().all(|&e| e <= 1.2e-7), "{exact:?}");
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx512f") {
            let approx = worst_errors::<Avx512>();
            println!("AVX-512 worst relative errors (sqrt, rsqrt, recip): {approx:?}");
            assert!(approx.iter().all(|&e| e <= 1.2e-7), "{approx:?}");
        }
    }

    #[test]
    fn operators_are_lanewise() {
        check::<Scalar>();
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            check::<Avx2>();
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx512f") {
            check::<Avx512>();
        }
    }
}
