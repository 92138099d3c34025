//! The x86-64 paths: SSE4.1 (4-lane registers, 8 lanes as two), AVX2 and AVX-512 (8-lane registers; AVX-512
//! compares into mask registers).
//!
//! Soundness of every `unsafe` block below rests on one invariant: a token (`Sse41`, `Avx2`, `Avx512`) is only
//! made by its `detect`, after `is_x86_feature_detected!` confirmed its features, and its fields are private so no
//! other code can make one; every vector type is made only through a token's constructors (or from other vectors
//! of the same type), so a vector's existence proves the CPU runs its instructions. The 4-lane type [`Sse4`] uses
//! SSE/SSE2 instructions only (part of every x86-64 CPU) and is shared by all three tokens.

use super::{F32s, Isa, Kernel, Mask, Simd};
use std::arch::x86_64::*;
use std::ops::{Add, BitAnd, BitOr, Div, Mul, Sub};

/// SSE4.1 token.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sse41 {
    _detected: (),
}

/// AVX2 (+ FMA, BMI1/2, LZCNT, POPCNT) token.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Avx2 {
    _detected: (),
}

/// AVX-512 (F, VL, BW, DQ, plus everything [`Avx2`] needs) token.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Avx512 {
    _detected: (),
}

impl Sse41 {
    pub(super) fn detect() -> Option<Sse41> {
        is_x86_feature_detected!("sse4.1").then_some(Sse41 { _detected: () })
    }
}

impl Avx2 {
    pub(super) fn detect() -> Option<Avx2> {
        (is_x86_feature_detected!("avx2")
            && is_x86_feature_detected!("fma")
            && is_x86_feature_detected!("bmi1")
            && is_x86_feature_detected!("bmi2")
            && is_x86_feature_detected!("lzcnt")
            && is_x86_feature_detected!("popcnt"))
        .then_some(Avx2 { _detected: () })
    }
}

impl Avx512 {
    pub(super) fn detect() -> Option<Avx512> {
        (Avx2::detect().is_some()
            && is_x86_feature_detected!("avx512f")
            && is_x86_feature_detected!("avx512vl")
            && is_x86_feature_detected!("avx512bw")
            && is_x86_feature_detected!("avx512dq"))
        .then_some(Avx512 { _detected: () })
    }
}

// ---- dispatch entry points: the only functions compiled with target features ------------------------------------

#[target_feature(enable = "sse4.1")]
fn sse41_entry<K: Kernel>(s: Sse41, k: K) -> K::Output {
    k.run(s)
}

#[target_feature(enable = "avx2,fma,bmi1,bmi2,lzcnt,popcnt")]
fn avx2_entry<K: Kernel>(s: Avx2, k: K) -> K::Output {
    k.run(s)
}

#[target_feature(enable = "avx512f,avx512vl,avx512bw,avx512dq,avx2,fma,bmi1,bmi2,lzcnt,popcnt")]
fn avx512_entry<K: Kernel>(s: Avx512, k: K) -> K::Output {
    k.run(s)
}

#[inline(always)]
pub(super) fn run_sse41<K: Kernel>(s: Sse41, k: K) -> K::Output {
    // SAFETY: `s` exists, so SSE4.1 was detected (module docs).
    unsafe { sse41_entry(s, k) }
}

#[inline(always)]
pub(super) fn run_avx2<K: Kernel>(s: Avx2, k: K) -> K::Output {
    // SAFETY: `s` exists, so every feature `avx2_entry` enables was detected (module docs).
    unsafe { avx2_entry(s, k) }
}

#[inline(always)]
pub(super) fn run_avx512<K: Kernel>(s: Avx512, k: K) -> K::Output {
    // SAFETY: `s` exists, so every feature `avx512_entry` enables was detected (module docs).
    unsafe { avx512_entry(s, k) }
}

// ---- 4 lanes: SSE ---------------------------------------------------------------------------------------------------

/// Four lanes in an SSE register.
#[derive(Clone, Copy, Debug)]
pub struct Sse4(__m128);

/// An SSE compare result: all-ones lanes where true.
#[derive(Clone, Copy, Debug)]
pub struct SseMask(__m128);

macro_rules! binop {
    ($ty:ident, $tr:ident, $f:ident, $intr:ident) => {
        impl $tr for $ty {
            type Output = $ty;
            #[inline(always)]
            fn $f(self, o: $ty) -> $ty {
                // SAFETY: both operands exist, so the CPU has the instruction (module docs).
                $ty(unsafe { $intr(self.0, o.0) })
            }
        }
    };
}

/// `+ - * /` of a one-register lane type, one intrinsic each (the four of its width).
macro_rules! arith {
    ($ty:ident, $add:ident, $sub:ident, $mul:ident, $div:ident) => {
        binop!($ty, Add, add, $add);
        binop!($ty, Sub, sub, $sub);
        binop!($ty, Mul, mul, $mul);
        binop!($ty, Div, div, $div);
    };
}

/// `& |` and [`Mask`] of a compare result held in a register (all-ones lanes where true), from its width's `and`,
/// `or`, `andnot` and `movemask`.
macro_rules! register_mask {
    ($ty:ident, $and:ident, $or:ident, $andnot:ident, $movemask:ident) => {
        binop!($ty, BitAnd, bitand, $and);
        binop!($ty, BitOr, bitor, $or);

        impl Mask for $ty {
            #[inline(always)]
            fn and_not(self, o: $ty) -> $ty {
                // SAFETY: both operands exist, so the CPU has the instruction (module docs).
                $ty(unsafe { $andnot(o.0, self.0) })
            }
            #[inline(always)]
            fn bits(self) -> u32 {
                // SAFETY: as above.
                unsafe { $movemask(self.0) as u32 }
            }
        }
    };
}

arith!(Sse4, _mm_add_ps, _mm_sub_ps, _mm_mul_ps, _mm_div_ps);
register_mask!(SseMask, _mm_and_ps, _mm_or_ps, _mm_andnot_ps, _mm_movemask_ps);

/// An SSE compare of `a` and `b` with predicate `P` (the `_CMP_*` names of the AVX compares, which SSE has as
/// one function each).
macro_rules! sse_cmp {
    ($a:expr, $b:expr, _CMP_EQ_OQ) => {
        // SAFETY: both operands exist, so the CPU has SSE (module docs).
        SseMask(unsafe { _mm_cmpeq_ps($a, $b) })
    };
    // `cmpneqps` is unordered: true for NaN, like Rust's `!=`.
    ($a:expr, $b:expr, _CMP_NEQ_UQ) => {
        // SAFETY: as above.
        SseMask(unsafe { _mm_cmpneq_ps($a, $b) })
    };
    ($a:expr, $b:expr, _CMP_LT_OQ) => {
        // SAFETY: as above.
        SseMask(unsafe { _mm_cmplt_ps($a, $b) })
    };
    ($a:expr, $b:expr, _CMP_LE_OQ) => {
        // SAFETY: as above.
        SseMask(unsafe { _mm_cmple_ps($a, $b) })
    };
    ($a:expr, $b:expr, _CMP_GT_OQ) => {
        // SAFETY: as above.
        SseMask(unsafe { _mm_cmpgt_ps($a, $b) })
    };
}

/// [`F32s`] for a lane type that is one register (`$ty(register)`), every operation one intrinsic (or two, for
/// `abs` and `flip_sign`) of that width: `$cmp` is the width's compare macro (predicate in, `$mask` out), the
/// rest are the width's `min`, `max`, `and`, `andnot`, `xor`, `or`, `set1`, `movemask` and unaligned store.
///
/// Soundness of every `unsafe` block it expands to: `self` and `o` exist, so the CPU has the instructions of
/// their width (module docs). `min`/`max` are `a < b ? a : b` and `a > b ? a : b` on every width (`minps`,
/// `vminps`).
macro_rules! float_lanes {
    (
        $ty:ident, $n:literal, $mask:ident, $cmp:ident,
        $min:ident, $max:ident, $and:ident, $andnot:ident, $xor:ident, $or:ident, $set1:ident, $movemask:ident,
        $storeu:ident
    ) => {
        impl F32s for $ty {
            const LANES: usize = $n;
            type Array = [f32; $n];
            type Mask = $mask;
            #[inline(always)]
            fn min(self, o: $ty) -> $ty {
                // SAFETY: see the macro's docs.
                $ty(unsafe { $min(self.0, o.0) })
            }
            #[inline(always)]
            fn max(self, o: $ty) -> $ty {
                // SAFETY: see the macro's docs.
                $ty(unsafe { $max(self.0, o.0) })
            }
            #[inline(always)]
            fn abs(self) -> $ty {
                // SAFETY: see the macro's docs.
                $ty(unsafe { $andnot($set1(-0.0), self.0) })
            }
            #[inline(always)]
            fn flip_sign(self, by: $ty) -> $ty {
                // SAFETY: see the macro's docs.
                $ty(unsafe { $xor(self.0, $and(by.0, $set1(-0.0))) })
            }
            #[inline(always)]
            fn or(self, o: $ty) -> $ty {
                // SAFETY: see the macro's docs.
                $ty(unsafe { $or(self.0, o.0) })
            }
            #[inline(always)]
            fn splat_like(self, x: f32) -> $ty {
                // SAFETY: see the macro's docs (`self` proves the width).
                $ty(unsafe { $set1(x) })
            }
            #[inline(always)]
            fn signs(self) -> u32 {
                // SAFETY: see the macro's docs.
                unsafe { $movemask(self.0) as u32 }
            }
            #[inline(always)]
            fn eq(self, o: $ty) -> $mask {
                $cmp!(self.0, o.0, _CMP_EQ_OQ)
            }
            #[inline(always)]
            fn ne(self, o: $ty) -> $mask {
                $cmp!(self.0, o.0, _CMP_NEQ_UQ)
            }
            #[inline(always)]
            fn lt(self, o: $ty) -> $mask {
                $cmp!(self.0, o.0, _CMP_LT_OQ)
            }
            #[inline(always)]
            fn le(self, o: $ty) -> $mask {
                $cmp!(self.0, o.0, _CMP_LE_OQ)
            }
            #[inline(always)]
            fn gt(self, o: $ty) -> $mask {
                $cmp!(self.0, o.0, _CMP_GT_OQ)
            }
            #[inline(always)]
            fn to_array(self) -> [f32; $n] {
                let mut a = [0.0; $n];
                // SAFETY: `a` is valid for writing its floats (unaligned store); see the macro's docs.
                unsafe { $storeu(a.as_mut_ptr(), self.0) };
                a
            }
        }
    };
}

float_lanes!(
    Sse4,
    4,
    SseMask,
    sse_cmp,
    _mm_min_ps,
    _mm_max_ps,
    _mm_and_ps,
    _mm_andnot_ps,
    _mm_xor_ps,
    _mm_or_ps,
    _mm_set1_ps,
    _mm_movemask_ps,
    _mm_storeu_ps
);

#[inline(always)]
fn sse_splat(x: f32) -> Sse4 {
    // SAFETY: SSE is part of every x86-64 CPU.
    Sse4(unsafe { _mm_set1_ps(x) })
}

#[inline(always)]
fn sse_load(a: &[f32; 4]) -> Sse4 {
    // SAFETY: `a` is valid for reading four floats (unaligned load); SSE is part of every x86-64 CPU.
    Sse4(unsafe { _mm_loadu_ps(a.as_ptr()) })
}

// ---- 8 lanes as two SSE registers --------------------------------------------------------------------------------

/// Eight lanes in two SSE registers (lanes 0..4, 4..8).
#[derive(Clone, Copy, Debug)]
pub struct Sse8(Sse4, Sse4);

/// A compare result of [`Sse8`].
#[derive(Clone, Copy, Debug)]
pub struct SseMask8(SseMask, SseMask);

macro_rules! pairop {
    ($ty:ident, $tr:ident, $f:ident) => {
        impl $tr for $ty {
            type Output = $ty;
            #[inline(always)]
            fn $f(self, o: $ty) -> $ty {
                $ty(self.0.$f(o.0), self.1.$f(o.1))
            }
        }
    };
}

pairop!(Sse8, Add, add);
pairop!(Sse8, Sub, sub);
pairop!(Sse8, Mul, mul);
pairop!(Sse8, Div, div);
pairop!(SseMask8, BitAnd, bitand);
pairop!(SseMask8, BitOr, bitor);

impl Mask for SseMask8 {
    #[inline(always)]
    fn and_not(self, o: SseMask8) -> SseMask8 {
        SseMask8(self.0.and_not(o.0), self.1.and_not(o.1))
    }
    #[inline(always)]
    fn bits(self) -> u32 {
        self.0.bits() | self.1.bits() << 4
    }
}

impl F32s for Sse8 {
    const LANES: usize = 8;
    type Array = [f32; 8];
    type Mask = SseMask8;
    #[inline(always)]
    fn min(self, o: Sse8) -> Sse8 {
        Sse8(self.0.min(o.0), self.1.min(o.1))
    }
    #[inline(always)]
    fn max(self, o: Sse8) -> Sse8 {
        Sse8(self.0.max(o.0), self.1.max(o.1))
    }
    #[inline(always)]
    fn abs(self) -> Sse8 {
        Sse8(self.0.abs(), self.1.abs())
    }
    #[inline(always)]
    fn flip_sign(self, by: Sse8) -> Sse8 {
        Sse8(self.0.flip_sign(by.0), self.1.flip_sign(by.1))
    }
    #[inline(always)]
    fn or(self, o: Sse8) -> Sse8 {
        Sse8(self.0.or(o.0), self.1.or(o.1))
    }
    #[inline(always)]
    fn splat_like(self, x: f32) -> Sse8 {
        Sse8(self.0.splat_like(x), self.1.splat_like(x))
    }
    #[inline(always)]
    fn signs(self) -> u32 {
        self.0.signs() | self.1.signs() << 4
    }
    #[inline(always)]
    fn eq(self, o: Sse8) -> SseMask8 {
        SseMask8(self.0.eq(o.0), self.1.eq(o.1))
    }
    #[inline(always)]
    fn ne(self, o: Sse8) -> SseMask8 {
        SseMask8(self.0.ne(o.0), self.1.ne(o.1))
    }
    #[inline(always)]
    fn lt(self, o: Sse8) -> SseMask8 {
        SseMask8(self.0.lt(o.0), self.1.lt(o.1))
    }
    #[inline(always)]
    fn le(self, o: Sse8) -> SseMask8 {
        SseMask8(self.0.le(o.0), self.1.le(o.1))
    }
    #[inline(always)]
    fn gt(self, o: Sse8) -> SseMask8 {
        SseMask8(self.0.gt(o.0), self.1.gt(o.1))
    }
    #[inline(always)]
    fn to_array(self) -> [f32; 8] {
        let (a, b) = (self.0.to_array(), self.1.to_array());
        [a[0], a[1], a[2], a[3], b[0], b[1], b[2], b[3]]
    }
}

impl Simd for Sse41 {
    const ISA: Isa = Isa::Sse41;
    type F4 = Sse4;
    type F8 = Sse8;
    #[inline(always)]
    fn splat4(self, x: f32) -> Sse4 {
        sse_splat(x)
    }
    #[inline(always)]
    fn load4(self, a: &[f32; 4]) -> Sse4 {
        sse_load(a)
    }
    #[inline(always)]
    fn splat8(self, x: f32) -> Sse8 {
        Sse8(sse_splat(x), sse_splat(x))
    }
    #[inline(always)]
    fn load8(self, a: &[f32; 8]) -> Sse8 {
        let (halves, _) = a.as_chunks::<4>();
        Sse8(sse_load(&halves[0]), sse_load(&halves[1]))
    }
    #[inline(always)]
    fn load4x2(self, lo: &[f32; 4], hi: &[f32; 4]) -> Sse8 {
        Sse8(sse_load(lo), sse_load(hi))
    }
}

// ---- 8 lanes: AVX ---------------------------------------------------------------------------------------------------

/// Eight lanes in an AVX register; made only by [`Avx2`].
#[derive(Clone, Copy, Debug)]
pub struct Avx8(__m256);

/// An AVX compare result: all-ones lanes where true.
#[derive(Clone, Copy, Debug)]
pub struct AvxMask(__m256);

arith!(Avx8, _mm256_add_ps, _mm256_sub_ps, _mm256_mul_ps, _mm256_div_ps);
register_mask!(AvxMask, _mm256_and_ps, _mm256_or_ps, _mm256_andnot_ps, _mm256_movemask_ps);

/// The AVX compare of `a` and `b` with predicate `P` (`_CMP_*`).
macro_rules! avx_cmp {
    ($a:expr, $b:expr, $p:ident) => {
        // SAFETY: both operands exist, so the CPU has AVX2 (module docs).
        AvxMask(unsafe { _mm256_cmp_ps::<$p>($a, $b) })
    };
}

float_lanes!(
    Avx8,
    8,
    AvxMask,
    avx_cmp,
    _mm256_min_ps,
    _mm256_max_ps,
    _mm256_and_ps,
    _mm256_andnot_ps,
    _mm256_xor_ps,
    _mm256_or_ps,
    _mm256_set1_ps,
    _mm256_movemask_ps,
    _mm256_storeu_ps
);

/// The tokens that prove AVX: [`Avx2`] and [`Avx512`]. Sealed: only this module implements it, only for tokens.
trait AvxToken: Copy {}
impl AvxToken for Avx2 {}
impl AvxToken for Avx512 {}

#[inline(always)]
fn avx_splat(_proof: impl AvxToken, x: f32) -> __m256 {
    // SAFETY: the token proves AVX (module docs).
    unsafe { _mm256_set1_ps(x) }
}

#[inline(always)]
fn avx_load(_proof: impl AvxToken, a: &[f32; 8]) -> __m256 {
    // SAFETY: the token proves AVX (module docs); `a` is valid for reading eight floats (unaligned load).
    unsafe { _mm256_loadu_ps(a.as_ptr()) }
}

#[inline(always)]
fn avx_load4x2(_proof: impl AvxToken, lo: &[f32; 4], hi: &[f32; 4]) -> __m256 {
    // SAFETY: the token proves AVX (module docs); `lo` and `hi` are valid for reading four floats each.
    unsafe { _mm256_insertf128_ps::<1>(_mm256_castps128_ps256(_mm_loadu_ps(lo.as_ptr())), _mm_loadu_ps(hi.as_ptr())) }
}

impl Simd for Avx2 {
    const ISA: Isa = Isa::Avx2;
    type F4 = Sse4;
    type F8 = Avx8;
    #[inline(always)]
    fn splat4(self, x: f32) -> Sse4 {
        sse_splat(x)
    }
    #[inline(always)]
    fn load4(self, a: &[f32; 4]) -> Sse4 {
        sse_load(a)
    }
    #[inline(always)]
    fn splat8(self, x: f32) -> Avx8 {
        Avx8(avx_splat(self, x))
    }
    #[inline(always)]
    fn load8(self, a: &[f32; 8]) -> Avx8 {
        Avx8(avx_load(self, a))
    }
    #[inline(always)]
    fn load4x2(self, lo: &[f32; 4], hi: &[f32; 4]) -> Avx8 {
        Avx8(avx_load4x2(self, lo, hi))
    }
}

// ---- 8 lanes: AVX-512VL, compares into mask registers ------------------------------------------------------------

/// Eight lanes in an AVX register whose compares write AVX-512 mask registers; made only by [`Avx512`].
#[derive(Clone, Copy, Debug)]
pub struct Avx512F8(__m256);

/// An AVX-512 mask register of eight lanes.
#[derive(Clone, Copy, Debug)]
pub struct KMask8(__mmask8);

impl BitAnd for KMask8 {
    type Output = KMask8;
    #[inline(always)]
    fn bitand(self, o: KMask8) -> KMask8 {
        KMask8(self.0 & o.0)
    }
}

impl BitOr for KMask8 {
    type Output = KMask8;
    #[inline(always)]
    fn bitor(self, o: KMask8) -> KMask8 {
        KMask8(self.0 | o.0)
    }
}

impl Mask for KMask8 {
    #[inline(always)]
    fn and_not(self, o: KMask8) -> KMask8 {
        KMask8(self.0 & !o.0)
    }
    #[inline(always)]
    fn bits(self) -> u32 {
        self.0 as u32
    }
}

arith!(Avx512F8, _mm256_add_ps, _mm256_sub_ps, _mm256_mul_ps, _mm256_div_ps);

/// The AVX-512VL compare of `a` and `b` with predicate `P` (`_CMP_*`), into a mask register.
macro_rules! k_cmp {
    ($a:expr, $b:expr, $p:ident) => {
        // SAFETY: both operands exist, so the CPU has AVX-512 F and VL (module docs).
        KMask8(unsafe { _mm256_cmp_ps_mask::<$p>($a, $b) })
    };
}

float_lanes!(
    Avx512F8,
    8,
    KMask8,
    k_cmp,
    _mm256_min_ps,
    _mm256_max_ps,
    _mm256_and_ps,
    _mm256_andnot_ps,
    _mm256_xor_ps,
    _mm256_or_ps,
    _mm256_set1_ps,
    _mm256_movemask_ps,
    _mm256_storeu_ps
);

impl Simd for Avx512 {
    const ISA: Isa = Isa::Avx512;
    type F4 = Sse4;
    type F8 = Avx512F8;
    #[inline(always)]
    fn splat4(self, x: f32) -> Sse4 {
        sse_splat(x)
    }
    #[inline(always)]
    fn load4(self, a: &[f32; 4]) -> Sse4 {
        sse_load(a)
    }
    #[inline(always)]
    fn splat8(self, x: f32) -> Avx512F8 {
        Avx512F8(avx_splat(self, x))
    }
    #[inline(always)]
    fn load8(self, a: &[f32; 8]) -> Avx512F8 {
        Avx512F8(avx_load(self, a))
    }
    #[inline(always)]
    fn load4x2(self, lo: &[f32; 4], hi: &[f32; 4]) -> Avx512F8 {
        Avx512F8(avx_load4x2(self, lo, hi))
    }
}
