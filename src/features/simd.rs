//! The few hot numeric kernels compiled twice: for the baseline x86-64 (two doubles a vector)
//! and for AVX (four), picked at run time by what the CPU has.
//!
//! The crate is built for baseline x86-64 so that its binary runs on any plant's machine; its
//! own loops therefore vectorise two doubles wide, while rustfft picks AVX at run time. The
//! kernels here get the same: `avx_dispatch!` wraps a function body so that an AVX copy runs
//! where the CPU has AVX. Rust gives the compiler no licence to fuse a multiply and an add or to
//! reorder a sum (no fast-math flags), so both copies do the same operations in the same order
//! and give the same bits (the tests check this with [`portable_only`]): a model trained on one
//! machine scores the same on another. Only `avx` is enabled, not `fma`, to keep it so should
//! that licence ever come with the feature.

use std::cell::Cell;

thread_local! {
    static PORTABLE_ONLY: Cell<bool> = const { Cell::new(false) };
}

/// Runs `f` with the kernels of `avx_dispatch!` taking their baseline copy on this thread
/// (to compare the two copies).
pub fn portable_only<R>(f: impl FnOnce() -> R) -> R {
    /// Restores the thread's setting, also when `f` panics.
    struct Restore(bool);
    impl Drop for Restore {
        fn drop(&mut self) {
            PORTABLE_ONLY.with(|c| c.set(self.0));
        }
    }
    let _restore = Restore(PORTABLE_ONLY.with(|c| c.replace(true)));
    f()
}

/// Whether this thread may run the AVX copies and the CPU has AVX.
#[inline]
pub(crate) fn use_avx() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx") && !PORTABLE_ONLY.with(Cell::get)
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Defines `fn name(args) [-> ret] { body }` whose body runs compiled for AVX when
/// [`use_avx`] says so, else as built.
macro_rules! avx_dispatch {
    ($(#[$meta:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? $body:block) => {
        $(#[$meta])*
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[inline(always)]
            fn portable($($arg: $ty),*) $(-> $ret)? $body
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx")]
            fn avx($($arg: $ty),*) $(-> $ret)? {
                portable($($arg),*)
            }
            #[cfg(target_arch = "x86_64")]
            if $crate::features::simd::use_avx() {
                // SAFETY: `use_avx` checked that this CPU has AVX.
                return unsafe { avx($($arg),*) };
            }
            portable($($arg),*)
        }
    };
}
pub(crate) use avx_dispatch;
