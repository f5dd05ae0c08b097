//! The instruction set the block kernels run with, detected once at run time, and the macro
//! that compiles a block function once per instruction set.

/// Which instruction set the block kernels run with, detected once.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Isa {
    /// AVX-512 (F, DQ, VL, BW).
    Avx512,
    /// AVX2.
    Avx2,
    /// The portable build (SSE2 on x86-64).
    Portable,
}

static ISA_CAP: std::sync::atomic::AtomicU8 = std::sync::atomic::AtomicU8::new(0);

/// Cap the instruction set (for tests and benchmarks): `None` restores the detected one.
/// `ROVTUNE_ISA=portable|avx2|avx512` in the environment caps it too.
pub fn cap_isa(cap: Option<Isa>) {
    let v = match cap {
        None => 0,
        Some(Isa::Portable) => 1,
        Some(Isa::Avx2) => 2,
        Some(Isa::Avx512) => 3,
    };
    ISA_CAP.store(v, std::sync::atomic::Ordering::Relaxed);
}

/// The best instruction set of this machine, capped by [`cap_isa`] / `ROVTUNE_ISA`.
pub fn isa() -> Isa {
    static DETECTED: std::sync::OnceLock<u8> = std::sync::OnceLock::new();
    let detected = *DETECTED.get_or_init(|| {
        #[cfg(target_arch = "x86_64")]
        let best = if std::is_x86_feature_detected!("avx512f")
            && std::is_x86_feature_detected!("avx512dq")
            && std::is_x86_feature_detected!("avx512vl")
            && std::is_x86_feature_detected!("avx512bw")
        {
            3
        } else if std::is_x86_feature_detected!("avx2") {
            2
        } else {
            1
        };
        #[cfg(not(target_arch = "x86_64"))]
        let best = 1;
        let env_cap = match std::env::var("ROVTUNE_ISA").as_deref() {
            Ok("portable") => 1,
            Ok("avx2") => 2,
            _ => 3,
        };
        best.min(env_cap)
    });
    let cap = ISA_CAP.load(std::sync::atomic::Ordering::Relaxed);
    match if cap == 0 { detected } else { detected.min(cap) } {
        3 => Isa::Avx512,
        2 => Isa::Avx2,
        _ => Isa::Portable,
    }
}

/// Define a function `$name` that runs `$imp` compiled for the best available instruction set.
/// The same source is compiled three times; lanes are independent and no fused multiply-add
/// is ever formed, so all three give identical results.
macro_rules! dispatch {
    ($(#[$m:meta])* $vis:vis fn $name:ident / $imp:ident ( $($arg:ident : $ty:ty),* ) -> $ret:ty) => {
        $(#[$m])*
        $vis fn $name($($arg: $ty),*) -> $ret {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,avx512dq,avx512vl,avx512bw,avx2")]
                unsafe fn avx512($($arg: $ty),*) -> $ret {
                    $imp($($arg),*)
                }
                #[target_feature(enable = "avx2")]
                unsafe fn avx2($($arg: $ty),*) -> $ret {
                    $imp($($arg),*)
                }
                match $crate::engine::isa() {
                    // Safety: the features were detected at run time by `isa()`.
                    $crate::engine::Isa::Avx512 => unsafe { avx512($($arg),*) },
                    $crate::engine::Isa::Avx2 => unsafe { avx2($($arg),*) },
                    $crate::engine::Isa::Portable => $imp($($arg),*),
                }
            }
            #[cfg(not(target_arch = "x86_64"))]
            {
                $imp($($arg),*)
            }
        }
    };
}

pub(crate) use dispatch;
