//! Which compiled copy of the path loop runs: the portable one (SSE2, the
//! x86-64 baseline) or one compiled for AVX2 where the CPU has it.
//!
//! Both copies are the same Rust code, so they compute the same bits: Rust
//! never fuses a multiply and an add on its own (FMA is not enabled), and
//! every SSE instruction LLVM picks has an AVX form with the same IEEE
//! result. What AVX2 (with the SSE4.1 it implies) buys is code: `roundps`
//! instead of a libm call for floor, `blendvps` for a select,
//! three-operand forms that drop register copies. The copy also enables
//! the bit instructions every AVX2 CPU has (POPCNT, LZCNT, BMI1, BMI2):
//! integer operations, exact, so they change no bits either; without them
//! each `count_ones` of the BVH walk (one per node entered) was a dozen
//! shifts and masks. The test `the_avx2_path_loop_gives_the_portable_bits`
//! renders through both.
//!
//! `ENTROPY_TREE_SIMD=sse2` forces the portable copy (to measure the
//! difference, or to rule it out).

use std::sync::OnceLock;

/// The environment variable that forces the portable copy.
pub const SIMD_ENV: &str = "ENTROPY_TREE_SIMD";

/// True when the AVX2 copy runs: the CPU has AVX2 and the environment does
/// not ask for SSE2.
#[inline]
pub fn avx2() -> bool {
    static CHOICE: OnceLock<bool> = OnceLock::new();
    *CHOICE.get_or_init(|| detected() && std::env::var(SIMD_ENV).map_or(true, |v| v != "sse2"))
}

/// What the CPU has, whatever the environment says: AVX2 and the bit
/// instructions the AVX2 copy is compiled with (every AVX2 CPU has them,
/// but a hypervisor may hide some).
pub fn detected() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("bmi1")
            && std::arch::is_x86_feature_detected!("bmi2")
            && std::arch::is_x86_feature_detected!("lzcnt")
            && std::arch::is_x86_feature_detected!("popcnt")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The instruction set the path loop runs with, for logs and reports.
pub fn name() -> &'static str {
    if avx2() {
        "avx2"
    } else {
        "sse2"
    }
}

/// Defines `$name`, an out-of-line function that runs `$body` in the copy
/// this CPU runs best: an AVX2 copy (`$avx2`) where [`avx2`] says so, else
/// the body compiled for the baseline. What the path loop calls out of line
/// needs this: an out-of-line function does not inherit the AVX2 copy's
/// features, and an AVX2 intrinsic inlined into baseline code (the BVH's
/// node test) becomes a call per intrinsic. `$body` must be
/// `#[inline(always)]`, so that each copy compiles it with its features.
/// A free function, or (`fn name(&self), …` inside an `impl`) a method of
/// `&self` whose body is a method too; the attributes go on both copies.
macro_rules! out_of_line_in_the_loops_copy {
    ($(#[$attr:meta])* $vis:vis fn $name:ident, $avx2:ident => $body:ident($($arg:ident: $ty:ty),* $(,)?) -> $ret:ty) => {
        $(#[$attr])*
        #[inline(never)]
        $vis fn $name($($arg: $ty),*) -> $ret {
            #[cfg(target_arch = "x86_64")]
            if $crate::trace::simd::avx2() {
                // SAFETY: the CPU has AVX2 (`simd::avx2` detected it)
                return unsafe { $avx2($($arg),*) };
            }
            $body($($arg),*)
        }

        $(#[$attr])*
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2,bmi1,bmi2,lzcnt,popcnt")]
        unsafe fn $avx2($($arg: $ty),*) -> $ret {
            $body($($arg),*)
        }
    };
    ($(#[$attr:meta])* $vis:vis fn $name:ident(&$self:ident), $avx2:ident => $body:ident($($arg:ident: $ty:ty),* $(,)?) -> $ret:ty) => {
        $(#[$attr])*
        #[inline(never)]
        $vis fn $name(&$self, $($arg: $ty),*) -> $ret {
            #[cfg(target_arch = "x86_64")]
            if $crate::trace::simd::avx2() {
                // SAFETY: the CPU has AVX2 (`simd::avx2` detected it)
                return unsafe { $self.$avx2($($arg),*) };
            }
            $self.$body($($arg),*)
        }

        $(#[$attr])*
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2,bmi1,bmi2,lzcnt,popcnt")]
        unsafe fn $avx2(&$self, $($arg: $ty),*) -> $ret {
            $self.$body($($arg),*)
        }
    };
}
pub(crate) use out_of_line_in_the_loops_copy;
