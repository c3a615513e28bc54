//! Run-time SIMD dispatch (issue 12), for the allocator's kernels and the estimator's bank.
//!
//! The release build targets baseline x86-64 (SSE2), so that one binary runs on any machine;
//! `avx2_twin!` gives a kernel a second build with AVX2, chosen at run time.

/// Run-time AVX2 dispatch (issue 12): `fn name / twin => body(args) -> R;` defines `name`, which
/// calls `twin` (`body` compiled with `#[target_feature(enable = "avx2")]`) when the CPU has
/// AVX2 and `body` in the baseline (SSE2) build otherwise. FMA is not enabled, so both builds do
/// the same IEEE operations in the same order and give the same answers to the bit
/// (`avx2_kernels_agree_to_the_bit`, and the paper loop's 2,001 warm answers); the twin only has
/// fewer instructions, with 4-wide vectors. `body` is `#[inline(always)]` so it is compiled into
/// each. One form for methods on `&mut self`, one for free functions generic over a const size.
macro_rules! avx2_twin {
    ($(#[$attr:meta])* $vis:vis fn $name:ident / $twin:ident => $body:ident
        (&mut self $(, $arg:ident: $ty:ty)* $(,)?) $(-> $ret:ty)?;) => {
        $(#[$attr])*
        $vis fn $name(&mut self $(, $arg: $ty)*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU has AVX2 (checked just above).
                return unsafe { self.$twin($($arg),*) };
            }
            self.$body($($arg),*)
        }

        #[doc = concat!("[`Self::", stringify!($name), "`] compiled with AVX2 (see `avx2_twin!`).")]
        ///
        /// # Safety
        /// The CPU must have AVX2.
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        #[allow(clippy::too_many_arguments)]
        unsafe fn $twin(&mut self $(, $arg: $ty)*) $(-> $ret)? {
            self.$body($($arg),*)
        }
    };
    // A method generic over a const size (the double structure's fused step).
    ($(#[$attr:meta])* $vis:vis fn $name:ident<const $m:ident: usize> / $twin:ident => $body:ident
        (&mut self $(, $arg:ident: $ty:ty)* $(,)?) $(-> $ret:ty)?;) => {
        $(#[$attr])*
        $vis fn $name<const $m: usize>(&mut self $(, $arg: $ty)*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU has AVX2 (checked just above).
                return unsafe { self.$twin::<$m>($($arg),*) };
            }
            self.$body::<$m>($($arg),*)
        }

        #[doc = concat!("[`Self::", stringify!($name), "`] compiled with AVX2 (see `avx2_twin!`).")]
        ///
        /// # Safety
        /// The CPU must have AVX2.
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        unsafe fn $twin<const $m: usize>(&mut self $(, $arg: $ty)*) $(-> $ret)? {
            self.$body::<$m>($($arg),*)
        }
    };
    ($(#[$attr:meta])* $vis:vis fn $name:ident<const $m:ident: usize> / $twin:ident => $body:ident
        ($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)?;) => {
        $(#[$attr])*
        $vis fn $name<const $m: usize>($($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU has AVX2 (checked just above).
                return unsafe { $twin::<$m>($($arg),*) };
            }
            $body::<$m>($($arg),*)
        }

        #[doc = concat!("[`", stringify!($name), "`] compiled with AVX2 (see `avx2_twin!`).")]
        ///
        /// # Safety
        /// The CPU must have AVX2.
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        unsafe fn $twin<const $m: usize>($($arg: $ty),*) $(-> $ret)? {
            $body::<$m>($($arg),*)
        }
    };
    // A plain free function (`sym3::sym_eigen3`, the barrier's kernels in `rftca_fast.rs`).
    ($(#[$attr:meta])* $vis:vis fn $name:ident / $twin:ident => $body:ident
        ($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)?;) => {
        $(#[$attr])*
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU has AVX2 (checked just above).
                return unsafe { $twin($($arg),*) };
            }
            $body($($arg),*)
        }

        #[doc = concat!("[`", stringify!($name), "`] compiled with AVX2 (see `avx2_twin!`).")]
        ///
        /// # Safety
        /// The CPU must have AVX2.
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        #[allow(clippy::too_many_arguments)]
        unsafe fn $twin($($arg: $ty),*) $(-> $ret)? {
            $body($($arg),*)
        }
    };
}
