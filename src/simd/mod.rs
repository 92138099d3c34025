//! Explicit SIMD with run-time dispatch, and the only module of the crate that holds `unsafe` code.
//!
//! # Model
//!
//! - An [`Isa`] names an instruction-set path: [`Isa::Scalar`] (portable, every target), [`Isa::Sse41`],
//!   [`Isa::Avx2`] (with FMA, BMI1/2, LZCNT, POPCNT) and [`Isa::Avx512`] (F, VL, BW, DQ, on top of the AVX2 set).
//! - A *token* type per path ([`Scalar`], and on x86-64 `Sse41`, `Avx2`, `Avx512`) implements [`Simd`]: it
//!   constructs vectors ([`Simd::splat8`], [`Simd::load8`], ...) whose operations ([`F32s`]) are the path's
//!   intrinsics. A token exists only when the CPU has its features (it is made by detection, never by the caller),
//!   and every vector is made from a token, so holding a vector proves its instructions can run. That is the
//!   soundness argument of every `unsafe` block in this module.
//! - [`Arch`] holds one detected token. [`Arch::run`] calls a [`Kernel`] inside a function compiled with the
//!   path's `#[target_feature]`s: the kernel's `run` and every helper it calls are `#[inline(always)]`, so they
//!   are compiled into that one function with those features (a helper that is not inlined would be compiled
//!   for the baseline: still correct, because the token proves the features, only slow). Vectors never cross a
//!   call between functions of different feature sets by value.
//! - Detection runs once ([`Isa::best`], cached); a caller picks the path once per tree or batch and stores the
//!   [`Arch`], so no ray pays for a feature check.
//!
//! Forcing a path: [`Arch::new`] takes any [`Isa`] the CPU supports; [`Arch::from_env`] reads
//! `RAYSTREAM_ISA=scalar|sse4.1|avx2|avx512|auto` (unset or `auto`: the best path), which is how tests and the
//! command line run every path the machine has.
//!
//! # Exactness
//!
//! Every lane operation here is one IEEE single-precision operation, rounded to nearest, exactly as scalar Rust
//! computes it: `+ - * /` are the vector forms of the scalar ones, there is no fused multiply-add, no reciprocal
//! or reciprocal-square-root approximation, and no horizontal reduction. `min`/`max` follow the SSE rule
//! (`a < b ? a : b`, so a NaN in either operand yields the *second* one) on every path, the scalar one included,
//! so NaN handling is identical everywhere. Kernels built from these operations therefore give the same bits on
//! every path.
//!
//! Why `std::arch` and not `pulp` or `multiversion`: the kernels need a handful of lane types (4 and 8 lanes, and
//! for packets 16) with exact, documented NaN semantics and AVX-512 mask registers, and one dispatch per batch.
//! `std::arch` gives exactly that with no dependency; `pulp` fixes its own vector widths and `multiversion` only
//! recompiles scalar code (whose vectorisation would then be up to the compiler, the very thing this module
//! replaces). The price is this module's `unsafe`, which is confined to one-line wrappers around intrinsics.

mod pair;
mod scalar;
#[cfg(target_arch = "x86_64")]
mod x86;

pub use pair::{Pair, PairMask};
pub use scalar::{Bits, Scalar, ScalarF4, ScalarF8};
#[cfg(target_arch = "x86_64")]
pub use x86::{Avx2, Avx512, Avx512F8, Avx8, Sse4, Sse41, Sse8};

use std::fmt;
use std::ops::{Add, BitAnd, BitOr, Div, Mul, Sub};
use std::str::FromStr;
use std::sync::OnceLock;

/// The environment variable that forces an ISA path: `scalar`, `sse4.1`, `avx2`, `avx512` or `auto`.
pub const ISA_ENV: &str = "RAYSTREAM_ISA";

/// An instruction-set path of the SIMD kernels, narrowest first.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Isa {
    /// Portable Rust on arrays, every target (the compiler may still vectorise it for the baseline ISA).
    Scalar,
    /// x86-64 SSE4.1: 4-lane registers; 8-lane vectors are two of them.
    Sse41,
    /// x86-64 AVX2 + FMA + BMI1/2 + LZCNT + POPCNT: 8-lane registers.
    Avx2,
    /// x86-64 AVX-512 F + VL + BW + DQ: 8-lane registers with mask-register compares (16 lanes for packets).
    Avx512,
}

impl Isa {
    /// Every path, narrowest first.
    pub const ALL: [Isa; 4] = [Isa::Scalar, Isa::Sse41, Isa::Avx2, Isa::Avx512];

    /// The name `RAYSTREAM_ISA` and `--isa` take.
    pub fn name(self) -> &'static str {
        match self {
            Isa::Scalar => "scalar",
            Isa::Sse41 => "sse4.1",
            Isa::Avx2 => "avx2",
            Isa::Avx512 => "avx512",
        }
    }

    /// True when this CPU can run the path (detected once, then cached).
    pub fn is_supported(self) -> bool {
        self <= Isa::best()
    }

    /// The widest path this CPU supports, detected on first use.
    pub fn best() -> Isa {
        static BEST: OnceLock<Isa> = OnceLock::new();
        *BEST.get_or_init(detect)
    }

    /// Every path this CPU supports, narrowest first (always starts with [`Isa::Scalar`]).
    pub fn available() -> Vec<Isa> {
        Isa::ALL.into_iter().filter(|i| i.is_supported()).collect()
    }

    /// The path `RAYSTREAM_ISA` asks for: `None` when it is unset, empty or `auto`.
    ///
    /// # Errors
    /// If the variable holds anything else than a path name or `auto`.
    pub fn from_env() -> crate::Result<Option<Isa>> {
        match std::env::var(ISA_ENV) {
            Err(std::env::VarError::NotPresent) => Ok(None),
            Err(std::env::VarError::NotUnicode(_)) => {
                Err(crate::Error::Setting(format!("{ISA_ENV} is not valid UTF-8")))
            }
            Ok(v) if v.is_empty() || v.eq_ignore_ascii_case("auto") => Ok(None),
            Ok(v) => v.parse().map(Some).map_err(|e: ParseIsaError| crate::Error::Setting(format!("{ISA_ENV}: {e}"))),
        }
    }
}

impl serde::Serialize for Isa {
    /// As its name: `"avx2"`.
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl fmt::Display for Isa {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A string that names no [`Isa`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ParseIsaError(String);

impl fmt::Display for ParseIsaError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "unknown ISA '{}' (expected scalar, sse4.1, avx2, avx512 or auto)", self.0)
    }
}

impl std::error::Error for ParseIsaError {}

impl FromStr for Isa {
    type Err = ParseIsaError;

    /// Parses `scalar`, `sse4.1` (also `sse41`, `sse`), `avx2` or `avx512`, ignoring case.
    fn from_str(s: &str) -> Result<Isa, ParseIsaError> {
        match s.to_ascii_lowercase().as_str() {
            "scalar" => Ok(Isa::Scalar),
            "sse4.1" | "sse41" | "sse" => Ok(Isa::Sse41),
            "avx2" => Ok(Isa::Avx2),
            "avx512" => Ok(Isa::Avx512),
            _ => Err(ParseIsaError(s.to_string())),
        }
    }
}

#[cfg(target_arch = "x86_64")]
fn detect() -> Isa {
    if x86::Avx512::detect().is_some() {
        Isa::Avx512
    } else if x86::Avx2::detect().is_some() {
        Isa::Avx2
    } else if x86::Sse41::detect().is_some() {
        Isa::Sse41
    } else {
        Isa::Scalar
    }
}

#[cfg(not(target_arch = "x86_64"))]
fn detect() -> Isa {
    Isa::Scalar
}

/// A vector of `f32` lanes. Every operation is lane-wise and exactly the scalar IEEE operation (see the module
/// docs); values are made by a [`Simd`] token.
pub trait F32s: Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self> {
    /// Number of lanes.
    const LANES: usize;
    /// The lanes as an array, `[f32; LANES]`.
    type Array: Copy + AsRef<[f32]> + AsMut<[f32]>;
    /// A lane mask, the result of a comparison.
    type Mask: Mask;
    /// `if self < o { self } else { o }` per lane: a NaN in either operand gives `o`.
    fn min(self, o: Self) -> Self;
    /// `if self > o { self } else { o }` per lane: a NaN in either operand gives `o`.
    fn max(self, o: Self) -> Self;
    /// Absolute value (clears the sign bit).
    fn abs(self) -> Self;
    /// `self` with its sign flipped in the lanes where `by` has its sign bit set (exact, like `* ±1`).
    fn flip_sign(self, by: Self) -> Self;
    /// Bitwise OR of the lanes' representations.
    fn or(self, o: Self) -> Self;
    /// `x` in every lane, as a vector of this type (holding one proves the path, so no token is needed).
    fn splat_like(self, x: f32) -> Self;
    /// The lanes' sign bits as a mask, lane 0 in bit 0 (NaN lanes give their sign bit too).
    fn signs(self) -> u32;
    /// `self == o` per lane (false for NaN).
    fn eq(self, o: Self) -> Self::Mask;
    /// `self != o` per lane (true for NaN, as Rust's `!=`).
    fn ne(self, o: Self) -> Self::Mask;
    /// `self < o` per lane.
    fn lt(self, o: Self) -> Self::Mask;
    /// `self <= o` per lane.
    fn le(self, o: Self) -> Self::Mask;
    /// `self > o` per lane.
    fn gt(self, o: Self) -> Self::Mask;
    /// The lanes.
    fn to_array(self) -> Self::Array;
}

/// A lane mask of an [`F32s`] comparison.
pub trait Mask: Copy + BitAnd<Output = Self> + BitOr<Output = Self> {
    /// `self & !o`.
    fn and_not(self, o: Self) -> Self;
    /// One bit per lane, lane 0 in bit 0.
    fn bits(self) -> u32;
}

/// An ISA token: proof that the CPU runs this path, and the constructor of its vectors.
pub trait Simd: Copy + Send + Sync + fmt::Debug + 'static {
    /// The path this token stands for.
    const ISA: Isa;
    /// Four lanes.
    type F4: F32s<Array = [f32; 4]>;
    /// Eight lanes.
    type F8: F32s<Array = [f32; 8]>;
    /// Four lanes of `x`.
    fn splat4(self, x: f32) -> Self::F4;
    /// Four lanes from memory.
    fn load4(self, a: &[f32; 4]) -> Self::F4;
    /// Eight lanes of `x`.
    fn splat8(self, x: f32) -> Self::F8;
    /// Eight lanes from memory.
    fn load8(self, a: &[f32; 8]) -> Self::F8;
    /// Eight lanes from two 4-lane arrays: `lo` in lanes 0..4, `hi` in lanes 4..8.
    fn load4x2(self, lo: &[f32; 4], hi: &[f32; 4]) -> Self::F8;
}

/// `N` lanes of a [`Simd`] path, for code generic over the width (4 or 8).
pub trait Lanes<const N: usize>: Simd {
    /// The vector type.
    type V: F32s<Array = [f32; N]>;
    /// `N` lanes of `x`.
    fn splat(self, x: f32) -> Self::V;
    /// `N` lanes from memory.
    fn load(self, a: &[f32; N]) -> Self::V;
}

impl<S: Simd> Lanes<4> for S {
    type V = S::F4;
    #[inline(always)]
    fn splat(self, x: f32) -> S::F4 {
        self.splat4(x)
    }
    #[inline(always)]
    fn load(self, a: &[f32; 4]) -> S::F4 {
        self.load4(a)
    }
}

impl<S: Simd> Lanes<8> for S {
    type V = S::F8;
    #[inline(always)]
    fn splat(self, x: f32) -> S::F8 {
        self.splat8(x)
    }
    #[inline(always)]
    fn load(self, a: &[f32; 8]) -> S::F8 {
        self.load8(a)
    }
}

/// Work that runs on one SIMD path: [`Arch::run`] calls `run` inside a function compiled for the path.
///
/// Implementations must mark `run` `#[inline(always)]`, and everything it calls on the hot path too, so that it
/// is compiled with the path's features.
pub trait Kernel {
    /// What the work returns.
    type Output;
    /// Does the work with the token `simd`.
    fn run<S: Simd>(self, simd: S) -> Self::Output;
}

/// A detected SIMD path: the token [`Arch::run`] hands to kernels. Cheap to copy; store it once per tree or batch.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Arch(Token);

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Token {
    Scalar(Scalar),
    #[cfg(target_arch = "x86_64")]
    Sse41(x86::Sse41),
    #[cfg(target_arch = "x86_64")]
    Avx2(x86::Avx2),
    #[cfg(target_arch = "x86_64")]
    Avx512(x86::Avx512),
}

impl Arch {
    /// The path `isa`, or `None` when this CPU does not support it.
    pub fn new(isa: Isa) -> Option<Arch> {
        match isa {
            Isa::Scalar => Some(Arch(Token::Scalar(Scalar))),
            #[cfg(target_arch = "x86_64")]
            Isa::Sse41 => x86::Sse41::detect().map(|t| Arch(Token::Sse41(t))),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => x86::Avx2::detect().map(|t| Arch(Token::Avx2(t))),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => x86::Avx512::detect().map(|t| Arch(Token::Avx512(t))),
            #[cfg(not(target_arch = "x86_64"))]
            _ => None,
        }
    }

    /// The widest path this CPU supports.
    pub fn best() -> Arch {
        // The best path is supported by definition; the scalar one is the fallback of the fallback.
        Arch::new(Isa::best()).unwrap_or(Arch(Token::Scalar(Scalar)))
    }

    /// The path `isa`, or an error naming what this CPU supports.
    ///
    /// # Errors
    /// If this CPU cannot run `isa`.
    pub fn require(isa: Isa) -> crate::Result<Arch> {
        Arch::new(isa).ok_or_else(|| {
            let have: Vec<&str> = Isa::available().iter().map(|i| i.name()).collect();
            crate::Error::Setting(format!("this CPU cannot run the {isa} path (it has: {})", have.join(", ")))
        })
    }

    /// The path `RAYSTREAM_ISA` asks for, or the best one when it is unset or `auto`.
    ///
    /// # Errors
    /// If the variable names no path, or one this CPU cannot run.
    pub fn from_env() -> crate::Result<Arch> {
        match Isa::from_env()? {
            None => Ok(Arch::best()),
            Some(isa) => Arch::require(isa).map_err(|e| crate::Error::Setting(format!("{ISA_ENV}={isa}: {e}"))),
        }
    }

    /// The path `RAYSTREAM_ISA` asks for when it is valid and supported, else the best one: the default of the
    /// library's trees. Callers that must report a bad variable use [`Arch::from_env`].
    pub fn from_env_or_best() -> Arch {
        Arch::from_env().unwrap_or_else(|_| Arch::best())
    }

    /// The path.
    pub fn isa(self) -> Isa {
        match self.0 {
            Token::Scalar(_) => Isa::Scalar,
            #[cfg(target_arch = "x86_64")]
            Token::Sse41(_) => Isa::Sse41,
            #[cfg(target_arch = "x86_64")]
            Token::Avx2(_) => Isa::Avx2,
            #[cfg(target_arch = "x86_64")]
            Token::Avx512(_) => Isa::Avx512,
        }
    }

    /// Runs `kernel` on this path.
    #[inline(always)]
    pub fn run<K: Kernel>(self, kernel: K) -> K::Output {
        match self.0 {
            Token::Scalar(s) => kernel.run(s),
            #[cfg(target_arch = "x86_64")]
            Token::Sse41(s) => x86::run_sse41(s, kernel),
            #[cfg(target_arch = "x86_64")]
            Token::Avx2(s) => x86::run_avx2(s, kernel),
            #[cfg(target_arch = "x86_64")]
            Token::Avx512(s) => x86::run_avx512(s, kernel),
        }
    }
}

impl Default for Arch {
    /// [`Arch::from_env_or_best`].
    fn default() -> Arch {
        Arch::from_env_or_best()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every lane operation of every supported path against scalar Rust, bit for bit, on values that include
    /// NaN, infinities and signed zeros.
    struct Check;

    const VALS: [f32; 16] = [
        0.0,
        -0.0,
        1.0,
        -1.5,
        f32::NAN,
        f32::INFINITY,
        f32::NEG_INFINITY,
        3.0e-39,
        -7.25,
        1.0e30,
        f32::MIN_POSITIVE,
        0.1,
        -0.1,
        2.0,
        f32::MAX,
        -3.0,
    ];

    /// A lane operation under test: its name, what the path computed, and the scalar reference.
    type Op = (&'static str, [f32; 8], fn(f32, f32) -> f32);
    /// A lane comparison under test: its name, the path's mask bits, and the scalar reference.
    type Cmp = (&'static str, u32, fn(f32, f32) -> bool);

    fn same(a: f32, b: f32) -> bool {
        a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
    }

    impl Kernel for Check {
        type Output = usize;
        #[inline(always)]
        fn run<S: Simd>(self, s: S) -> usize {
            let mut checked = 0;
            for i in 0..VALS.len() {
                for j in 0..VALS.len() {
                    let a: [f32; 8] = std::array::from_fn(|k| VALS[(i + k) % 16]);
                    let b: [f32; 8] = std::array::from_fn(|k| VALS[(j + 3 * k) % 16]);
                    let (va, vb) = (s.load8(&a), s.load8(&b));
                    let lo: [f32; 4] = std::array::from_fn(|k| a[k]);
                    let hi: [f32; 4] = std::array::from_fn(|k| a[k + 4]);
                    let pair = s.load4x2(&lo, &hi).to_array();
                    let (v4a, v4b) = (s.load4(&lo), s.load4(&std::array::from_fn(|k| b[k])));
                    let ops: [Op; 9] = [
                        ("add", (va + vb).to_array(), |x, y| x + y),
                        ("sub", (va - vb).to_array(), |x, y| x - y),
                        ("mul", (va * vb).to_array(), |x, y| x * y),
                        ("div", (va / vb).to_array(), |x, y| x / y),
                        ("min", va.min(vb).to_array(), |x, y| if x < y { x } else { y }),
                        ("max", va.max(vb).to_array(), |x, y| if x > y { x } else { y }),
                        ("abs", va.abs().to_array(), |x, _| x.abs()),
                        ("flip", va.flip_sign(vb).to_array(), |x, y| if y.is_sign_negative() { -x } else { x }),
                        ("or", va.or(vb).to_array(), |x, y| f32::from_bits(x.to_bits() | y.to_bits())),
                    ];
                    for (name, got, f) in ops {
                        for k in 0..8 {
                            assert!(same(got[k], f(a[k], b[k])), "{:?} {name} lane {k}: {} {}", S::ISA, a[k], b[k]);
                        }
                    }
                    let masks: [Cmp; 5] = [
                        ("eq", va.eq(vb).bits(), |x, y| x == y),
                        ("ne", va.ne(vb).bits(), |x, y| x != y),
                        ("lt", va.lt(vb).bits(), |x, y| x < y),
                        ("le", va.le(vb).bits(), |x, y| x <= y),
                        ("gt", va.gt(vb).bits(), |x, y| x > y),
                    ];
                    for (name, got, f) in masks {
                        let want = (0..8).fold(0, |m, k| m | (f(a[k], b[k]) as u32) << k);
                        assert_eq!(got, want, "{:?} {name}", S::ISA);
                    }
                    let m = va.lt(vb).and_not(va.eq(vb)) | (va.gt(vb) & va.le(vb));
                    assert_eq!(m.bits(), va.lt(vb).bits(), "{:?} mask ops", S::ISA);
                    let signs = (0..8).fold(0, |m, k| m | (a[k].is_sign_negative() as u32) << k);
                    assert_eq!(va.signs(), signs, "{:?} signs", S::ISA);
                    let want4 = (0..4).fold(0, |m, k| m | ((a[k] <= b[k]) as u32) << k);
                    assert_eq!(v4a.le(v4b).bits(), want4, "{:?} 4 lanes", S::ISA);
                    assert!((0..4).all(|k| same((v4a * v4b).to_array()[k], a[k] * b[k])));
                    assert!((0..8).all(|k| same(pair[k], a[k])), "{:?} load4x2", S::ISA);
                    assert!((0..8).all(|k| same(s.splat8(a[3]).to_array()[k], a[3])));
                    assert!((0..4).all(|k| same(s.splat4(a[5]).to_array()[k], a[5])));
                    checked += 1;
                }
            }
            checked
        }
    }

    #[test]
    fn every_path_is_lane_for_lane_scalar_rust() {
        let paths = Isa::available();
        assert_eq!(paths[0], Isa::Scalar);
        for isa in paths {
            let arch = Arch::new(isa).expect("available paths are supported");
            assert_eq!(arch.isa(), isa);
            assert_eq!(arch.run(Check), VALS.len() * VALS.len(), "{isa}");
        }
    }

    #[test]
    fn names_round_trip() {
        for isa in Isa::ALL {
            assert_eq!(isa.name().parse::<Isa>(), Ok(isa));
        }
        assert_eq!("SSE".parse::<Isa>(), Ok(Isa::Sse41));
        assert!("avx1024".parse::<Isa>().is_err());
        assert!(Isa::Scalar.is_supported());
        assert!(Arch::new(Isa::best()).is_some());
    }

    /// On the machines the suite is measured on (x86-64 with AVX-512), detection must find every path: a silent
    /// fall-back to a narrower one would hide the wide kernels from the tests.
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn detection_agrees_with_std() {
        let want = if std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512vl")
            && std::arch::is_x86_feature_detected!("avx512bw")
            && std::arch::is_x86_feature_detected!("avx512dq")
            && std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("fma")
        {
            Isa::Avx512
        } else if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            Isa::Avx2
        } else if std::arch::is_x86_feature_detected!("sse4.1") {
            Isa::Sse41
        } else {
            Isa::Scalar
        };
        assert_eq!(Isa::best(), want);
    }
}
