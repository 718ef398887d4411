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
//!
//! Soundness: the instruction sets are zero-sized capability tokens that every operation takes
//! (see [`Isa`]); an AVX token exists only after run-time detection found the instructions, so
//! no safe code can run an AVX intrinsic on a CPU without them.

use std::ops::{Add, AddAssign, Div, Mul, Neg, Sub};

use crate::blocks::{LANES, Lane};

/// An instruction set the kernels can be compiled for: how one `F` is held and operated on.
///
/// A value of an `Isa` type is a zero-sized capability token: every operation takes it as
/// `self`, so an operation can run only where a token exists. [`Scalar`] can be made anywhere;
/// `Avx2` and `Avx512` only by their `detect()`, which returns one only when
/// `is_x86_feature_detected!` says this CPU has the instructions. This is what makes the AVX
/// impls' intrinsics sound from safe methods: the token proves the CPU supports them.
///
/// The methods are `#[inline(always)]` without a `#[target_feature]` of their own: they are
/// sound anywhere, but fast only once inlined into a function compiled with the features
/// (`crate::kernel`'s `task_body_avx2` / `task_body_avx512`), which LLVM then lowers to the
/// instructions themselves instead of calls.
pub(crate) trait Isa: Copy + 'static {
    /// The register(s) of one `F`.
    type R: Copy;
    fn splat(self, v: f32) -> Self::R;
    fn load(self, l: &Lane) -> Self::R;
    fn store(self, r: Self::R) -> Lane;
    fn add(self, a: Self::R, b: Self::R) -> Self::R;
    fn sub(self, a: Self::R, b: Self::R) -> Self::R;
    fn mul(self, a: Self::R, b: Self::R) -> Self::R;
    fn div(self, a: Self::R, b: Self::R) -> Self::R;
    /// a * b + c (fused in the AVX builds).
    fn mul_add(self, a: Self::R, b: Self::R, c: Self::R) -> Self::R;
    /// a * b - c (fused in the AVX builds).
    fn mul_sub(self, a: Self::R, b: Self::R, c: Self::R) -> Self::R;
    /// c - a * b (fused in the AVX builds).
    fn neg_mul_add(self, a: Self::R, b: Self::R, c: Self::R) -> Self::R;
    /// -(a * b) - c (fused in the AVX builds).
    fn neg_mul_sub(self, a: Self::R, b: Self::R, c: Self::R) -> Self::R;
    /// `a < b ? a : b` per lane.
    fn min(self, a: Self::R, b: Self::R) -> Self::R;
    /// `a > b ? a : b` per lane.
    fn max(self, a: Self::R, b: Self::R) -> Self::R;
    fn sqrt(self, a: Self::R) -> Self::R;
    /// 1 / sqrt(a) for a > 0.
    fn rsqrt(self, a: Self::R) -> Self::R;
    /// 1 / a for a != 0.
    fn recip(self, a: Self::R) -> Self::R;
    fn abs(self, a: Self::R) -> Self::R;
    fn neg(self, a: Self::R) -> Self::R;
    /// Per lane: `a` where x > than, else `b`.
    fn gt_select(self, x: Self::R, than: Self::R, a: Self::R, b: Self::R) -> Self::R;
    /// Per lane: `a` where x != other (or unordered), else `b`.
    fn ne_select(self, x: Self::R, other: Self::R, a: Self::R, b: Self::R) -> Self::R;
}

/// One f32 per lane, with the token of the build that operates on it (zero-sized: an `F` is
/// its registers). An `F` can only be made from a token ([`F::splat`], [`F::load`]) or from
/// other `F`s, so every operator below has the token it needs.
pub(crate) struct F<I: Isa> {
    r: I::R,
    isa: I,
}

impl<I: Isa> Clone for F<I> {
    #[inline(always)]
    fn clone(&self) -> Self {
        *self
    }
}
impl<I: Isa> Copy for F<I> {}

/// A right-hand operand of the fused operations: an `F`, or an f32 for every lane.
pub(crate) trait Operand<I: Isa>: Copy {
    /// `self` as lanes of the build `isa`.
    fn lanes_in(self, isa: I) -> F<I>;
}

impl<I: Isa> Operand<I> for F<I> {
    #[inline(always)]
    fn lanes_in(self, _isa: I) -> F<I> {
        self
    }
}

impl<I: Isa> Operand<I> for f32 {
    #[inline(always)]
    fn lanes_in(self, isa: I) -> F<I> {
        F::splat(isa, self)
    }
}

macro_rules! binary {
    ($trait:ident, $method:ident) => {
        impl<I: Isa> $trait for F<I> {
            type Output = F<I>;
            #[inline(always)]
            fn $method(self, o: F<I>) -> F<I> {
                self.with(self.isa.$method(self.r, o.r))
            }
        }
        impl<I: Isa> $trait<f32> for F<I> {
            type Output = F<I>;
            #[inline(always)]
            fn $method(self, o: f32) -> F<I> {
                self.with(self.isa.$method(self.r, self.isa.splat(o)))
            }
        }
        impl<I: Isa> $trait<F<I>> for f32 {
            type Output = F<I>;
            #[inline(always)]
            fn $method(self, o: F<I>) -> F<I> {
                o.with(o.isa.$method(o.isa.splat(self), o.r))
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
        self.with(self.isa.neg(self.r))
    }
}

impl<I: Isa> AddAssign for F<I> {
    #[inline(always)]
    fn add_assign(&mut self, o: F<I>) {
        *self = *self + o;
    }
}

impl<I: Isa> F<I> {
    /// `v` in every lane.
    #[inline(always)]
    pub fn splat(isa: I, v: f32) -> Self {
        F {
            r: isa.splat(v),
            isa,
        }
    }

    /// The lanes of `l`.
    #[inline(always)]
    pub fn load(isa: I, l: &Lane) -> Self {
        F {
            r: isa.load(l),
            isa,
        }
    }

    /// The build's token, to make more lanes of the same build.
    #[inline(always)]
    pub fn isa(self) -> I {
        self.isa
    }

    /// Registers `r` of the same build as `self`.
    #[inline(always)]
    fn with(self, r: I::R) -> Self {
        F { r, isa: self.isa }
    }

    #[inline(always)]
    pub fn lanes(self) -> Lane {
        self.isa.store(self.r)
    }

    /// self * b + c: one rounding in the AVX builds, two in the scalar one.
    #[inline(always)]
    pub fn mul_add(self, b: impl Operand<I>, c: impl Operand<I>) -> Self {
        let (b, c) = (b.lanes_in(self.isa), c.lanes_in(self.isa));
        self.with(self.isa.mul_add(self.r, b.r, c.r))
    }

    /// self * b - c: one rounding in the AVX builds, two in the scalar one.
    #[inline(always)]
    pub fn mul_sub(self, b: impl Operand<I>, c: impl Operand<I>) -> Self {
        let (b, c) = (b.lanes_in(self.isa), c.lanes_in(self.isa));
        self.with(self.isa.mul_sub(self.r, b.r, c.r))
    }

    /// c - self * b: one rounding in the AVX builds, two in the scalar one.
    #[inline(always)]
    pub fn neg_mul_add(self, b: impl Operand<I>, c: impl Operand<I>) -> Self {
        let (b, c) = (b.lanes_in(self.isa), c.lanes_in(self.isa));
        self.with(self.isa.neg_mul_add(self.r, b.r, c.r))
    }

    /// -(self * b) - c: one rounding in the AVX builds, two in the scalar one.
    #[inline(always)]
    pub fn neg_mul_sub(self, b: impl Operand<I>, c: impl Operand<I>) -> Self {
        let (b, c) = (b.lanes_in(self.isa), c.lanes_in(self.isa));
        self.with(self.isa.neg_mul_sub(self.r, b.r, c.r))
    }

    #[inline(always)]
    pub fn sqrt(self) -> Self {
        self.with(self.isa.sqrt(self.r))
    }

    /// 1 / sqrt(self), self > 0.
    #[inline(always)]
    pub fn rsqrt(self) -> Self {
        self.with(self.isa.rsqrt(self.r))
    }

    /// 1 / self, self != 0.
    #[inline(always)]
    pub fn recip(self) -> Self {
        self.with(self.isa.recip(self.r))
    }

    #[inline(always)]
    pub fn abs(self) -> Self {
        self.with(self.isa.abs(self.r))
    }

    /// Lane-wise minimum (inputs are never NaN in the kernels).
    #[inline(always)]
    pub fn min(self, o: F<I>) -> Self {
        self.with(self.isa.min(self.r, o.r))
    }

    /// Lane-wise maximum (inputs are never NaN in the kernels).
    #[inline(always)]
    pub fn max(self, o: F<I>) -> Self {
        self.with(self.isa.max(self.r, o.r))
    }

    #[inline(always)]
    pub fn clamp(self, lo: F<I>, hi: F<I>) -> Self {
        self.max(lo).min(hi)
    }

    /// Per lane: `a` where self > `than`, else `b`.
    #[inline(always)]
    pub fn gt_select(self, than: F<I>, a: F<I>, b: F<I>) -> Self {
        self.with(self.isa.gt_select(self.r, than.r, a.r, b.r))
    }

    /// Per lane: `a` where self != `other`, else `b`.
    #[inline(always)]
    pub fn ne_select(self, other: F<I>, a: F<I>, b: F<I>) -> Self {
        self.with(self.isa.ne_select(self.r, other.r, a.r, b.r))
    }
}

/// The portable build: lane loops, no fused multiply-add. Needs no CPU feature, so anyone may
/// make the token.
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
    fn splat(self, v: f32) -> Lane {
        [v; LANES]
    }
    #[inline(always)]
    fn load(self, l: &Lane) -> Lane {
        *l
    }
    #[inline(always)]
    fn store(self, r: Lane) -> Lane {
        r
    }
    #[inline(always)]
    fn add(self, a: Lane, b: Lane) -> Lane {
        lanewise(|i| a[i] + b[i])
    }
    #[inline(always)]
    fn sub(self, a: Lane, b: Lane) -> Lane {
        lanewise(|i| a[i] - b[i])
    }
    #[inline(always)]
    fn mul(self, a: Lane, b: Lane) -> Lane {
        lanewise(|i| a[i] * b[i])
    }
    #[inline(always)]
    fn div(self, a: Lane, b: Lane) -> Lane {
        lanewise(|i| a[i] / b[i])
    }
    #[inline(always)]
    fn mul_add(self, a: Lane, b: Lane, c: Lane) -> Lane {
        lanewise(|i| a[i] * b[i] + c[i])
    }
    #[inline(always)]
    fn mul_sub(self, a: Lane, b: Lane, c: Lane) -> Lane {
        lanewise(|i| a[i] * b[i] - c[i])
    }
    #[inline(always)]
    fn neg_mul_add(self, a: Lane, b: Lane, c: Lane) -> Lane {
        lanewise(|i| c[i] - a[i] * b[i])
    }
    #[inline(always)]
    fn neg_mul_sub(self, a: Lane, b: Lane, c: Lane) -> Lane {
        lanewise(|i| -(a[i] * b[i]) - c[i])
    }
    #[inline(always)]
    fn min(self, a: Lane, b: Lane) -> Lane {
        lanewise(|i| if a[i] < b[i] { a[i] } else { b[i] })
    }
    #[inline(always)]
    fn max(self, a: Lane, b: Lane) -> Lane {
        lanewise(|i| if a[i] > b[i] { a[i] } else { b[i] })
    }
    #[inline(always)]
    fn sqrt(self, a: Lane) -> Lane {
        lanewise(|i| a[i].sqrt())
    }
    #[inline(always)]
    fn rsqrt(self, a: Lane) -> Lane {
        lanewise(|i| 1.0 / a[i].sqrt())
    }
    #[inline(always)]
    fn recip(self, a: Lane) -> Lane {
        lanewise(|i| 1.0 / a[i])
    }
    #[inline(always)]
    fn abs(self, a: Lane) -> Lane {
        lanewise(|i| a[i].abs())
    }
    #[inline(always)]
    fn neg(self, a: Lane) -> Lane {
        lanewise(|i| -a[i])
    }
    #[inline(always)]
    fn gt_select(self, x: Lane, than: Lane, a: Lane, b: Lane) -> Lane {
        lanewise(|i| if x[i] > than[i] { a[i] } else { b[i] })
    }
    #[inline(always)]
    fn ne_select(self, x: Lane, other: Lane, a: Lane, b: Lane) -> Lane {
        lanewise(|i| if x[i] != other[i] { a[i] } else { b[i] })
    }
}

#[cfg(target_arch = "x86_64")]
pub(crate) use x86::{Avx2, Avx512};

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    use super::Isa;
    use crate::blocks::{LANES, Lane};

    /// AVX2 + FMA: a block is two 256-bit registers. A token that only [`Avx2::detect`] makes
    /// (the private field keeps other code from building one).
    #[derive(Debug, Clone, Copy)]
    pub(crate) struct Avx2 {
        _detected: (),
    }

    /// AVX-512F: a block is one 512-bit register. A token that only [`Avx512::detect`] makes.
    #[derive(Debug, Clone, Copy)]
    pub(crate) struct Avx512 {
        _detected: (),
    }

    impl Avx2 {
        /// The token, if this CPU has AVX2 and FMA.
        #[inline]
        pub(crate) fn detect() -> Option<Self> {
            (is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma"))
                .then_some(Self { _detected: () })
        }
    }

    impl Avx512 {
        /// The token, if this CPU has AVX-512F.
        #[inline]
        pub(crate) fn detect() -> Option<Self> {
            is_x86_feature_detected!("avx512f").then_some(Self { _detected: () })
        }
    }

    /// Evaluates `$e`, which calls AVX2 / FMA intrinsics. Used only in the methods of
    /// `impl Isa for Avx2`, each of which holds an `Avx2` as `self`.
    macro_rules! avx2 {
        ($e:expr) => {
            // SAFETY: the intrinsics need AVX2 and FMA, and only run where an `Avx2` token
            // exists, which `Avx2::detect` makes only after detecting both on this CPU. They
            // take and return registers by value: no memory is touched.
            unsafe { $e }
        };
    }

    /// Evaluates `$e`, which calls AVX-512F intrinsics. Used only in the methods of
    /// `impl Isa for Avx512`, each of which holds an `Avx512` as `self`.
    macro_rules! avx512 {
        ($e:expr) => {
            // SAFETY: the intrinsics need AVX-512F, and only run where an `Avx512` token exists,
            // which `Avx512::detect` makes only after detecting it on this CPU. They take and
            // return registers by value: no memory is touched.
            unsafe { $e }
        };
    }

    macro_rules! pair {
        ($f:ident, $($x:ident),+) => {
            avx2!([$f($($x[0]),+), $f($($x[1]),+)])
        };
    }

    impl Isa for Avx2 {
        type R = [__m256; 2];
        #[inline(always)]
        fn splat(self, v: f32) -> Self::R {
            let x = avx2!(_mm256_set1_ps(v));
            [x, x]
        }
        #[inline(always)]
        fn load(self, l: &Lane) -> Self::R {
            let p = l.as_ptr();
            // SAFETY: `self` proves AVX2 (see `Avx2::detect`); `l` holds LANES = 16 f32, and the
            // two unaligned 8-lane loads at offsets 0 and 8 stay inside it.
            unsafe { [_mm256_loadu_ps(p), _mm256_loadu_ps(p.add(LANES / 2))] }
        }
        #[inline(always)]
        fn store(self, r: Self::R) -> Lane {
            let mut l = [0.0; LANES];
            let p = l.as_mut_ptr();
            // SAFETY: `self` proves AVX2; the two unaligned 8-lane stores at offsets 0 and 8 stay
            // inside the 16-lane array `l`, which nothing else borrows.
            unsafe {
                _mm256_storeu_ps(p, r[0]);
                _mm256_storeu_ps(p.add(LANES / 2), r[1]);
            }
            l
        }
        #[inline(always)]
        fn add(self, a: Self::R, b: Self::R) -> Self::R {
            pair!(_mm256_add_ps, a, b)
        }
        #[inline(always)]
        fn sub(self, a: Self::R, b: Self::R) -> Self::R {
            pair!(_mm256_sub_ps, a, b)
        }
        #[inline(always)]
        fn mul(self, a: Self::R, b: Self::R) -> Self::R {
            pair!(_mm256_mul_ps, a, b)
        }
        #[inline(always)]
        fn div(self, a: Self::R, b: Self::R) -> Self::R {
            pair!(_mm256_div_ps, a, b)
        }
        #[inline(always)]
        fn mul_add(self, a: Self::R, b: Self::R, c: Self::R) -> Self::R {
            pair!(_mm256_fmadd_ps, a, b, c)
        }
        #[inline(always)]
        fn mul_sub(self, a: Self::R, b: Self::R, c: Self::R) -> Self::R {
            pair!(_mm256_fmsub_ps, a, b, c)
        }
        #[inline(always)]
        fn neg_mul_add(self, a: Self::R, b: Self::R, c: Self::R) -> Self::R {
            pair!(_mm256_fnmadd_ps, a, b, c)
        }
        #[inline(always)]
        fn neg_mul_sub(self, a: Self::R, b: Self::R, c: Self::R) -> Self::R {
            pair!(_mm256_fnmsub_ps, a, b, c)
        }
        #[inline(always)]
        fn min(self, a: Self::R, b: Self::R) -> Self::R {
            pair!(_mm256_min_ps, a, b)
        }
        #[inline(always)]
        fn max(self, a: Self::R, b: Self::R) -> Self::R {
            pair!(_mm256_max_ps, a, b)
        }
        #[inline(always)]
        fn sqrt(self, a: Self::R) -> Self::R {
            pair!(_mm256_sqrt_ps, a)
        }
        #[inline(always)]
        fn rsqrt(self, a: Self::R) -> Self::R {
            self.div(self.splat(1.0), self.sqrt(a))
        }
        #[inline(always)]
        fn recip(self, a: Self::R) -> Self::R {
            self.div(self.splat(1.0), a)
        }
        #[inline(always)]
        fn abs(self, a: Self::R) -> Self::R {
            let m = avx2!(_mm256_set1_ps(-0.0));
            avx2!([_mm256_andnot_ps(m, a[0]), _mm256_andnot_ps(m, a[1])])
        }
        #[inline(always)]
        fn neg(self, a: Self::R) -> Self::R {
            let m = avx2!(_mm256_set1_ps(-0.0));
            avx2!([_mm256_xor_ps(a[0], m), _mm256_xor_ps(a[1], m)])
        }
        #[inline(always)]
        fn gt_select(self, x: Self::R, than: Self::R, a: Self::R, b: Self::R) -> Self::R {
            let sel = |k: usize| {
                avx2!(_mm256_blendv_ps(
                    b[k],
                    a[k],
                    _mm256_cmp_ps::<_CMP_GT_OQ>(x[k], than[k])
                ))
            };
            [sel(0), sel(1)]
        }
        #[inline(always)]
        fn ne_select(self, x: Self::R, other: Self::R, a: Self::R, b: Self::R) -> Self::R {
            let sel = |k: usize| {
                avx2!(_mm256_blendv_ps(
                    b[k],
                    a[k],
                    _mm256_cmp_ps::<_CMP_NEQ_UQ>(x[k], other[k])
                ))
            };
            [sel(0), sel(1)]
        }
    }

    impl Isa for Avx512 {
        type R = __m512;
        #[inline(always)]
        fn splat(self, v: f32) -> __m512 {
            avx512!(_mm512_set1_ps(v))
        }
        #[inline(always)]
        fn load(self, l: &Lane) -> __m512 {
            // SAFETY: `self` proves AVX-512F (see `Avx512::detect`); `l` holds exactly the 16 f32
            // of one unaligned 16-lane load.
            unsafe { _mm512_loadu_ps(l.as_ptr()) }
        }
        #[inline(always)]
        fn store(self, r: __m512) -> Lane {
            let mut l = [0.0; LANES];
            // SAFETY: `self` proves AVX-512F; one unaligned 16-lane store fills exactly the
            // 16-lane array `l`, which nothing else borrows.
            unsafe { _mm512_storeu_ps(l.as_mut_ptr(), r) };
            l
        }
        #[inline(always)]
        fn add(self, a: __m512, b: __m512) -> __m512 {
            avx512!(_mm512_add_ps(a, b))
        }
        #[inline(always)]
        fn sub(self, a: __m512, b: __m512) -> __m512 {
            avx512!(_mm512_sub_ps(a, b))
        }
        #[inline(always)]
        fn mul(self, a: __m512, b: __m512) -> __m512 {
            avx512!(_mm512_mul_ps(a, b))
        }
        #[inline(always)]
        fn div(self, a: __m512, b: __m512) -> __m512 {
            avx512!(_mm512_div_ps(a, b))
        }
        #[inline(always)]
        fn mul_add(self, a: __m512, b: __m512, c: __m512) -> __m512 {
            avx512!(_mm512_fmadd_ps(a, b, c))
        }
        #[inline(always)]
        fn mul_sub(self, a: __m512, b: __m512, c: __m512) -> __m512 {
            avx512!(_mm512_fmsub_ps(a, b, c))
        }
        #[inline(always)]
        fn neg_mul_add(self, a: __m512, b: __m512, c: __m512) -> __m512 {
            avx512!(_mm512_fnmadd_ps(a, b, c))
        }
        #[inline(always)]
        fn neg_mul_sub(self, a: __m512, b: __m512, c: __m512) -> __m512 {
            avx512!(_mm512_fnmsub_ps(a, b, c))
        }
        #[inline(always)]
        fn min(self, a: __m512, b: __m512) -> __m512 {
            avx512!(_mm512_min_ps(a, b))
        }
        #[inline(always)]
        fn max(self, a: __m512, b: __m512) -> __m512 {
            avx512!(_mm512_max_ps(a, b))
        }
        #[inline(always)]
        fn sqrt(self, a: __m512) -> __m512 {
            // t = a y0 ~ sqrt(a) from the 14-bit estimate y0 ~ 1 / sqrt(a), then one Newton step
            // on the residual a - t^2 (a = 0: y0 is finite by the max, t = 0).
            avx512!({
                let y0 = _mm512_rsqrt14_ps(_mm512_max_ps(a, _mm512_set1_ps(f32::MIN_POSITIVE)));
                let t = _mm512_mul_ps(a, y0);
                let r = _mm512_fnmadd_ps(t, t, a);
                _mm512_fmadd_ps(r, _mm512_mul_ps(y0, _mm512_set1_ps(0.5)), t)
            })
        }
        #[inline(always)]
        fn rsqrt(self, a: __m512) -> __m512 {
            // y1 = y0 + y0 / 2 (1 - a y0^2): one Newton step from the 14-bit estimate.
            avx512!({
                let y0 = _mm512_rsqrt14_ps(a);
                let e = _mm512_fnmadd_ps(_mm512_mul_ps(a, y0), y0, _mm512_set1_ps(1.0));
                _mm512_fmadd_ps(_mm512_mul_ps(y0, _mm512_set1_ps(0.5)), e, y0)
            })
        }
        #[inline(always)]
        fn recip(self, a: __m512) -> __m512 {
            // y1 = y0 + y0 (1 - a y0): one Newton step from the 14-bit estimate.
            avx512!({
                let y0 = _mm512_rcp14_ps(a);
                _mm512_fmadd_ps(y0, _mm512_fnmadd_ps(a, y0, _mm512_set1_ps(1.0)), y0)
            })
        }
        #[inline(always)]
        fn abs(self, a: __m512) -> __m512 {
            avx512!(_mm512_abs_ps(a))
        }
        #[inline(always)]
        fn neg(self, a: __m512) -> __m512 {
            avx512!(_mm512_castsi512_ps(_mm512_xor_si512(
                _mm512_castps_si512(a),
                _mm512_set1_epi32(i32::MIN),
            )))
        }
        #[inline(always)]
        fn gt_select(self, x: __m512, than: __m512, a: __m512, b: __m512) -> __m512 {
            avx512!(_mm512_mask_blend_ps(
                _mm512_cmp_ps_mask::<_CMP_GT_OQ>(x, than),
                b,
                a
            ))
        }
        #[inline(always)]
        fn ne_select(self, x: __m512, other: __m512, a: __m512, b: __m512) -> __m512 {
            avx512!(_mm512_mask_blend_ps(
                _mm512_cmp_ps_mask::<_CMP_NEQ_UQ>(x, other),
                b,
                a
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check<I: Isa>(isa: I) {
        let mut a = [0.0; LANES];
        for (i, v) in a.iter_mut().enumerate() {
            *v = i as f32 - 3.0;
        }
        let x = F::load(isa, &a);
        let y = (x * x + 1.0).lanes();
        let f = x.mul_add(x, F::splat(isa, 1.0)).lanes();
        let fs = x.mul_sub(x, F::splat(isa, 1.0)).lanes();
        let fn_ = x.neg_mul_add(x, F::splat(isa, 1.0)).lanes();
        let fns = x.neg_mul_sub(x, F::splat(isa, 1.0)).lanes();
        let abs = x.abs().lanes();
        let neg = (-x).lanes();
        let clamped = x.clamp(F::splat(isa, -1.0), F::splat(isa, 2.0)).lanes();
        let s = x
            .gt_select(F::splat(isa, 0.0), F::splat(isa, 1.0), F::splat(isa, -1.0))
            .lanes();
        let n = x
            .ne_select(F::splat(isa, 0.0), F::splat(isa, 1.0), F::splat(isa, -1.0))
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
    fn worst_errors<I: Isa>(isa: I) -> [f64; 3] {
        let mut worst = [0.0f64; 3];
        let mut x = 1e-30f32;
        while x < 1e30 {
            let mut a = [0.0; LANES];
            for (i, v) in a.iter_mut().enumerate() {
                *v = x * (1.0 + i as f32 / 7.3);
            }
            let v = F::load(isa, &a);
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
        assert_eq!(F::splat(isa, 0.0).sqrt().lanes(), [0.0; LANES]);
        worst
    }

    /// The AVX-512 build's sqrt, 1 / sqrt and reciprocal are a 14-bit estimate and one Newton
    /// step (see `Avx512`): within 1 ulp (1.2e-7 relative; measured 6-7.3e-8 over this range),
    /// as the other builds' IEEE 754 sqrt and division are (1 / sqrt(x): two roundings).
    #[test]
    fn square_roots_and_reciprocals_are_within_one_ulp() {
        let exact = worst_errors(Scalar);
        assert!(exact.iter().all(|&e| e <= 1.2e-7), "{exact:?}");
        #[cfg(target_arch = "x86_64")]
        if let Some(isa) = Avx512::detect() {
            let approx = worst_errors(isa);
            println!("AVX-512 worst relative errors (sqrt, rsqrt, recip): {approx:?}");
            assert!(approx.iter().all(|&e| e <= 1.2e-7), "{approx:?}");
        }
    }

    #[test]
    fn operators_are_lanewise() {
        check(Scalar);
        #[cfg(target_arch = "x86_64")]
        if let Some(isa) = Avx2::detect() {
            check(isa);
        }
        #[cfg(target_arch = "x86_64")]
        if let Some(isa) = Avx512::detect() {
            check(isa);
        }
    }
}
