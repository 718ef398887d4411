//! `F`: [`LANES`] f32 values operated on together. Each operator is a fixed-length loop over the
//! lanes that LLVM turns into one SIMD instruction (two on SSE), so kernels written with `F` are
//! vectorised across envs by construction instead of by the optimiser's guess.

use std::ops::{Add, AddAssign, Div, Mul, Neg, Sub};

use crate::blocks::{LANES, Lane};

/// One f32 per lane.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(transparent)]
pub(crate) struct F(pub Lane);

macro_rules! lanewise {
    ($trait:ident, $method:ident, $op:tt) => {
        impl $trait for F {
            type Output = F;
            #[inline(always)]
            fn $method(self, o: F) -> F {
                let mut r = [0.0; LANES];
                for i in 0..LANES {
                    r[i] = self.0[i] $op o.0[i];
                }
                F(r)
            }
        }
        impl $trait<f32> for F {
            type Output = F;
            #[inline(always)]
            fn $method(self, o: f32) -> F {
                let mut r = [0.0; LANES];
                for i in 0..LANES {
                    r[i] = self.0[i] $op o;
                }
                F(r)
            }
        }
        impl $trait<F> for f32 {
            type Output = F;
            #[inline(always)]
            fn $method(self, o: F) -> F {
                let mut r = [0.0; LANES];
                for i in 0..LANES {
                    r[i] = self $op o.0[i];
                }
                F(r)
            }
        }
    };
}

lanewise!(Add, add, +);
lanewise!(Sub, sub, -);
lanewise!(Mul, mul, *);
lanewise!(Div, div, /);

impl Neg for F {
    type Output = F;
    #[inline(always)]
    fn neg(self) -> F {
        self.map(|x| -x)
    }
}

impl AddAssign for F {
    #[inline(always)]
    fn add_assign(&mut self, o: F) {
        *self = *self + o;
    }
}

impl F {
    #[inline(always)]
    pub fn splat(v: f32) -> F {
        F([v; LANES])
    }

    #[inline(always)]
    fn map(self, f: impl Fn(f32) -> f32) -> F {
        let mut r = [0.0; LANES];
        for i in 0..LANES {
            r[i] = f(self.0[i]);
        }
        F(r)
    }

    #[inline(always)]
    fn zip(self, o: F, f: impl Fn(f32, f32) -> f32) -> F {
        let mut r = [0.0; LANES];
        for i in 0..LANES {
            r[i] = f(self.0[i], o.0[i]);
        }
        F(r)
    }

    #[inline(always)]
    pub fn sqrt(self) -> F {
        self.map(f32::sqrt)
    }

    #[inline(always)]
    pub fn abs(self) -> F {
        self.map(f32::abs)
    }

    /// Lane-wise minimum (inputs are never NaN in the kernels).
    #[inline(always)]
    pub fn min(self, o: F) -> F {
        self.zip(o, |a, b| if a < b { a } else { b })
    }

    /// Lane-wise maximum (inputs are never NaN in the kernels).
    #[inline(always)]
    pub fn max(self, o: F) -> F {
        self.zip(o, |a, b| if a > b { a } else { b })
    }

    #[inline(always)]
    pub fn clamp(self, lo: F, hi: F) -> F {
        self.max(lo).min(hi)
    }

    /// Per lane: `a` where self > `than`, else `b`.
    #[inline(always)]
    pub fn gt_select(self, than: F, a: F, b: F) -> F {
        let mut r = [0.0; LANES];
        for i in 0..LANES {
            r[i] = if self.0[i] > than.0[i] {
                a.0[i]
            } else {
                b.0[i]
            };
        }
        F(r)
    }

    /// Per lane: `a` where self != `other`, else `b`.
    #[inline(always)]
    pub fn ne_select(self, other: F, a: F, b: F) -> F {
        let mut r = [0.0; LANES];
        for i in 0..LANES {
            r[i] = if self.0[i] != other.0[i] {
                a.0[i]
            } else {
                b.0[i]
            };
        }
        F(r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn operators_are_lanewise() {
        let mut a = [0.0; LANES];
        for (i, v) in a.iter_mut().enumerate() {
            *v = i as f32 - 3.0;
        }
        let x = F(a);
        let y = x * x + 1.0;
        for i in 0..LANES {
            assert_eq!(y.0[i], a[i] * a[i] + 1.0);
            assert_eq!(x.abs().0[i], a[i].abs());
            assert_eq!(
                x.clamp(F::splat(-1.0), F::splat(2.0)).0[i],
                a[i].clamp(-1.0, 2.0)
            );
            let s = x.gt_select(F::splat(0.0), F::splat(1.0), F::splat(-1.0)).0[i];
            assert_eq!(s, if a[i] > 0.0 { 1.0 } else { -1.0 });
        }
    }
}
