//! Sixteen lanes as two 8-lane vectors of any path: the width of the packet kernels' largest ray groups.
//!
//! Every operation is the 8-lane operation on each half, so a [`Pair`] inherits its halves' exactness (one IEEE
//! operation per lane, the SSE `min`/`max` rule). On AVX2 and AVX-512 a pair is two 256-bit registers, on SSE four
//! 128-bit ones, on the portable path two arrays. Safe code only: the halves are made by a token, so a pair is too.

use super::{F32s, Lanes, Mask, Simd};
use std::ops::{Add, BitAnd, BitOr, Div, Mul, Sub};

/// Sixteen lanes: lanes 0..8 in the first half, 8..16 in the second.
#[derive(Clone, Copy, Debug)]
pub struct Pair<V>(V, V);

/// A compare result of a [`Pair`].
#[derive(Clone, Copy, Debug)]
pub struct PairMask<M>(M, M);

macro_rules! pair_op {
    ($ty:ident, $tr:ident, $f:ident, $bound:ident) => {
        impl<V: $bound> $tr for $ty<V> {
            type Output = $ty<V>;
            #[inline(always)]
            fn $f(self, o: $ty<V>) -> $ty<V> {
                $ty(self.0.$f(o.0), self.1.$f(o.1))
            }
        }
    };
}

pair_op!(Pair, Add, add, F32s);
pair_op!(Pair, Sub, sub, F32s);
pair_op!(Pair, Mul, mul, F32s);
pair_op!(Pair, Div, div, F32s);
pair_op!(PairMask, BitAnd, bitand, Mask);
pair_op!(PairMask, BitOr, bitor, Mask);

impl<M: Mask> Mask for PairMask<M> {
    #[inline(always)]
    fn and_not(self, o: PairMask<M>) -> PairMask<M> {
        PairMask(self.0.and_not(o.0), self.1.and_not(o.1))
    }
    #[inline(always)]
    fn bits(self) -> u32 {
        self.0.bits() | self.1.bits() << 8
    }
}

impl<V: F32s<Array = [f32; 8]>> F32s for Pair<V> {
    const LANES: usize = 16;
    type Array = [f32; 16];
    type Mask = PairMask<V::Mask>;
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        Pair(self.0.min(o.0), self.1.min(o.1))
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        Pair(self.0.max(o.0), self.1.max(o.1))
    }
    #[inline(always)]
    fn abs(self) -> Self {
        Pair(self.0.abs(), self.1.abs())
    }
    #[inline(always)]
    fn flip_sign(self, by: Self) -> Self {
        Pair(self.0.flip_sign(by.0), self.1.flip_sign(by.1))
    }
    #[inline(always)]
    fn or(self, o: Self) -> Self {
        Pair(self.0.or(o.0), self.1.or(o.1))
    }
    #[inline(always)]
    fn splat_like(self, x: f32) -> Self {
        Pair(self.0.splat_like(x), self.1.splat_like(x))
    }
    #[inline(always)]
    fn signs(self) -> u32 {
        self.0.signs() | self.1.signs() << 8
    }
    #[inline(always)]
    fn eq(self, o: Self) -> Self::Mask {
        PairMask(self.0.eq(o.0), self.1.eq(o.1))
    }
    #[inline(always)]
    fn ne(self, o: Self) -> Self::Mask {
        PairMask(self.0.ne(o.0), self.1.ne(o.1))
    }
    #[inline(always)]
    fn lt(self, o: Self) -> Self::Mask {
        PairMask(self.0.lt(o.0), self.1.lt(o.1))
    }
    #[inline(always)]
    fn le(self, o: Self) -> Self::Mask {
        PairMask(self.0.le(o.0), self.1.le(o.1))
    }
    #[inline(always)]
    fn gt(self, o: Self) -> Self::Mask {
        PairMask(self.0.gt(o.0), self.1.gt(o.1))
    }
    #[inline(always)]
    fn to_array(self) -> [f32; 16] {
        let (a, b) = (self.0.to_array(), self.1.to_array());
        std::array::from_fn(|i| if i < 8 { a[i] } else { b[i - 8] })
    }
}

impl<S: Simd> Lanes<16> for S {
    type V = Pair<S::F8>;
    #[inline(always)]
    fn splat(self, x: f32) -> Pair<S::F8> {
        Pair(self.splat8(x), self.splat8(x))
    }
    #[inline(always)]
    fn load(self, a: &[f32; 16]) -> Pair<S::F8> {
        let (halves, _) = a.as_chunks::<8>();
        Pair(self.load8(&halves[0]), self.load8(&halves[1]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simd::{Arch, Isa, Kernel};

    /// Each pair operation equals the 8-lane one on each half, on every path.
    struct Check;

    impl Kernel for Check {
        type Output = ();
        #[inline(always)]
        fn run<S: Simd>(self, s: S) {
            let a: [f32; 16] = std::array::from_fn(|i| [1.5, -0.0, f32::NAN, 3.0, -7.0, f32::INFINITY][i % 6]);
            let b: [f32; 16] = std::array::from_fn(|i| [2.0, 0.0, 1.0, f32::NAN, -7.0, -1.0, 0.5][i % 7]);
            let (va, vb) = (<S as Lanes<16>>::load(s, &a), <S as Lanes<16>>::load(s, &b));
            let (x, y) = (va.min(vb).to_array(), (va * vb).to_array());
            for i in 0..16 {
                let want = if a[i] < b[i] { a[i] } else { b[i] };
                assert!(x[i].to_bits() == want.to_bits() || (x[i].is_nan() && want.is_nan()), "{:?} min {i}", S::ISA);
                let p = a[i] * b[i];
                assert!(y[i].to_bits() == p.to_bits() || (y[i].is_nan() && p.is_nan()), "{:?} mul {i}", S::ISA);
            }
            let want = (0..16).fold(0, |m, i| m | ((a[i] <= b[i]) as u32) << i);
            assert_eq!(va.le(vb).bits(), want, "{:?} le", S::ISA);
            let signs = (0..16).fold(0, |m, i| m | (a[i].is_sign_negative() as u32) << i);
            assert_eq!(va.signs(), signs, "{:?} signs", S::ISA);
            assert_eq!(<S as Lanes<16>>::splat(s, 2.5).to_array(), [2.5; 16]);
        }
    }

    #[test]
    fn pairs_are_two_halves_on_every_path() {
        for isa in Isa::available() {
            Arch::new(isa).expect("available").run(Check);
        }
    }
}
