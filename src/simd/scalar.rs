//! The portable path: lanes as arrays, every operation a loop of scalar IEEE operations. It is the reference the
//! vector paths are tested against, and the path every target without one of them runs.

use super::{F32s, Isa, Mask, Simd};
use std::ops::{Add, BitAnd, BitOr, Div, Mul, Sub};

/// The portable path's token. Always available.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Scalar;

/// A lane mask as bits, lane 0 in bit 0.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Bits(pub u32);

impl BitAnd for Bits {
    type Output = Bits;
    #[inline(always)]
    fn bitand(self, o: Bits) -> Bits {
        Bits(self.0 & o.0)
    }
}

impl BitOr for Bits {
    type Output = Bits;
    #[inline(always)]
    fn bitor(self, o: Bits) -> Bits {
        Bits(self.0 | o.0)
    }
}

impl Mask for Bits {
    #[inline(always)]
    fn and_not(self, o: Bits) -> Bits {
        Bits(self.0 & !o.0)
    }
    #[inline(always)]
    fn bits(self) -> u32 {
        self.0
    }
}

macro_rules! scalar_lanes {
    ($name:ident, $n:literal) => {
        #[doc = concat!($n, " lanes of the portable path.")]
        #[derive(Clone, Copy, Debug, PartialEq)]
        pub struct $name(pub [f32; $n]);

        impl $name {
            #[inline(always)]
            fn zip(self, o: $name, f: impl Fn(f32, f32) -> f32) -> $name {
                $name(std::array::from_fn(|i| f(self.0[i], o.0[i])))
            }
            #[inline(always)]
            fn cmp(self, o: $name, f: impl Fn(f32, f32) -> bool) -> Bits {
                let mut m = 0;
                for i in 0..$n {
                    m |= (f(self.0[i], o.0[i]) as u32) << i;
                }
                Bits(m)
            }
        }

        impl Add for $name {
            type Output = $name;
            #[inline(always)]
            fn add(self, o: $name) -> $name {
                self.zip(o, |a, b| a + b)
            }
        }
        impl Sub for $name {
            type Output = $name;
            #[inline(always)]
            fn sub(self, o: $name) -> $name {
                self.zip(o, |a, b| a - b)
            }
        }
        impl Mul for $name {
            type Output = $name;
            #[inline(always)]
            fn mul(self, o: $name) -> $name {
                self.zip(o, |a, b| a * b)
            }
        }
        impl Div for $name {
            type Output = $name;
            #[inline(always)]
            fn div(self, o: $name) -> $name {
                self.zip(o, |a, b| a / b)
            }
        }

        impl F32s for $name {
            const LANES: usize = $n;
            type Array = [f32; $n];
            type Mask = Bits;
            #[inline(always)]
            fn min(self, o: $name) -> $name {
                self.zip(o, |a, b| if a < b { a } else { b })
            }
            #[inline(always)]
            fn max(self, o: $name) -> $name {
                self.zip(o, |a, b| if a > b { a } else { b })
            }
            #[inline(always)]
            fn abs(self) -> $name {
                $name(self.0.map(f32::abs))
            }
            #[inline(always)]
            fn flip_sign(self, by: $name) -> $name {
                self.zip(by, |a, s| f32::from_bits(a.to_bits() ^ (s.to_bits() & 0x8000_0000)))
            }
            #[inline(always)]
            fn splat_like(self, x: f32) -> $name {
                $name([x; $n])
            }
            #[inline(always)]
            fn or(self, o: $name) -> $name {
                self.zip(o, |a, b| f32::from_bits(a.to_bits() | b.to_bits()))
            }
            #[inline(always)]
            fn signs(self) -> u32 {
                let mut m = 0;
                for i in 0..$n {
                    m |= (self.0[i].is_sign_negative() as u32) << i;
                }
                m
            }
            #[inline(always)]
            fn eq(self, o: $name) -> Bits {
                self.cmp(o, |a, b| a == b)
            }
            #[inline(always)]
            fn ne(self, o: $name) -> Bits {
                self.cmp(o, |a, b| a != b)
            }
            #[inline(always)]
            fn lt(self, o: $name) -> Bits {
                self.cmp(o, |a, b| a < b)
            }
            #[inline(always)]
            fn le(self, o: $name) -> Bits {
                self.cmp(o, |a, b| a <= b)
            }
            #[inline(always)]
            fn gt(self, o: $name) -> Bits {
                self.cmp(o, |a, b| a > b)
            }
            #[inline(always)]
            fn to_array(self) -> [f32; $n] {
                self.0
            }
        }
    };
}

scalar_lanes!(ScalarF4, 4);
scalar_lanes!(ScalarF8, 8);

impl Simd for Scalar {
    const ISA: Isa = Isa::Scalar;
    type F4 = ScalarF4;
    type F8 = ScalarF8;
    #[inline(always)]
    fn splat4(self, x: f32) -> ScalarF4 {
        ScalarF4([x; 4])
    }
    #[inline(always)]
    fn load4(self, a: &[f32; 4]) -> ScalarF4 {
        ScalarF4(*a)
    }
    #[inline(always)]
    fn splat8(self, x: f32) -> ScalarF8 {
        ScalarF8([x; 8])
    }
    #[inline(always)]
    fn load8(self, a: &[f32; 8]) -> ScalarF8 {
        ScalarF8(*a)
    }
    #[inline(always)]
    fn load4x2(self, lo: &[f32; 4], hi: &[f32; 4]) -> ScalarF8 {
        ScalarF8([lo[0], lo[1], lo[2], lo[3], hi[0], hi[1], hi[2], hi[3]])
    }
}
