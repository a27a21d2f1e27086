//! Which vector instruction set the engine's hot scans use: the best the CPU has (AVX-512,
//! AVX2, else the portable code), or less when capped, so that every path can be measured on
//! one machine.
//!
//! The cap comes from the environment variable `SDM_SIMD` (`scalar`, `avx2` or `avx512`),
//! read once, on the first scan, or from [`set_cap`] before it (`sdm-bench --simd`). A cap
//! above what the CPU has changes nothing: the level never exceeds the detected one, which is
//! what makes every dispatched `unsafe` call sound.
//!
//! "Scalar" is the portable code compiled for the target's baseline: on x86-64 that is SSE2
//! (plus the `popcnt` instruction where the CPU has it — a scalar instruction every AVX2
//! machine has), on aarch64 NEON, which the portable loops (fixed-size arrays of words) are
//! written for the compiler to vectorise.

use std::sync::OnceLock;

/// The environment variable that caps the dispatch level.
pub const SIMD_ENV: &str = "SDM_SIMD";

/// A dispatch level, ordered from least to most capable.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Level {
    /// The portable code at the target's baseline instruction set.
    Scalar,
    /// x86-64 with AVX2.
    Avx2,
    /// x86-64 with AVX-512 F, BW and VL (and VPOPCNTDQ for the popcount scans, where the
    /// CPU has it).
    Avx512,
}

impl Level {
    /// Every level, from least to most capable.
    pub const ALL: [Level; 3] = [Level::Scalar, Level::Avx2, Level::Avx512];

    /// The name `SDM_SIMD` takes: `scalar`, `avx2` or `avx512`.
    pub fn as_str(self) -> &'static str {
        match self {
            Level::Scalar => "scalar",
            Level::Avx2 => "avx2",
            Level::Avx512 => "avx512",
        }
    }
}

impl std::fmt::Display for Level {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A dispatch level name that is not one of `scalar`, `avx2`, `avx512`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown SIMD level {0:?} (expected scalar, avx2 or avx512)")]
pub struct UnknownLevel(pub String);

impl std::str::FromStr for Level {
    type Err = UnknownLevel;

    fn from_str(s: &str) -> Result<Self, UnknownLevel> {
        Level::ALL
            .into_iter()
            .find(|l| l.as_str().eq_ignore_ascii_case(s.trim()))
            .ok_or_else(|| UnknownLevel(s.to_owned()))
    }
}

/// Why [`set_cap`] or [`cap_from_env`] refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CapError {
    /// `SDM_SIMD` holds something other than a level name.
    #[error("{SIMD_ENV}: {0}")]
    Env(#[from] UnknownLevel),
    /// The level was fixed already (by a scan, or an earlier call) at another cap.
    #[error("the SIMD dispatch level is fixed at {fixed} already (asked for {asked})")]
    AlreadyFixed {
        /// The level in force.
        fixed: Level,
        /// The level asked for.
        asked: Level,
    },
}

/// The best level this CPU supports (detected once).
pub fn detected() -> Level {
    static DETECTED: OnceLock<Level> = OnceLock::new();
    *DETECTED.get_or_init(detect)
}

#[cfg(target_arch = "x86_64")]
fn detect() -> Level {
    use std::arch::is_x86_feature_detected as has;
    if has!("avx512f") && has!("avx512bw") && has!("avx512vl") && has!("avx2") {
        Level::Avx512
    } else if has!("avx2") {
        Level::Avx2
    } else {
        Level::Scalar
    }
}

#[cfg(not(target_arch = "x86_64"))]
fn detect() -> Level {
    Level::Scalar
}

/// Whether this CPU has AVX-512 VPOPCNTDQ (the popcount scans' AVX-512 path needs it; without
/// it they run their AVX2 path at the AVX-512 level).
#[cfg(target_arch = "x86_64")]
pub(crate) fn has_vpopcntdq() -> bool {
    static DETECTED: OnceLock<bool> = OnceLock::new();
    *DETECTED.get_or_init(|| {
        detected() == Level::Avx512 && std::arch::is_x86_feature_detected!("avx512vpopcntdq")
    })
}

/// The cap `SDM_SIMD` asks for: `None` when it is unset or empty.
pub fn cap_from_env() -> Result<Option<Level>, CapError> {
    match std::env::var(SIMD_ENV) {
        Ok(s) if s.trim().is_empty() => Ok(None),
        Ok(s) => Ok(Some(s.parse()?)),
        Err(_) => Ok(None),
    }
}

static LEVEL: OnceLock<Level> = OnceLock::new();

/// The level the scans use: the detected one, capped by `SDM_SIMD` or [`set_cap`]. Fixed on
/// first use. An `SDM_SIMD` that names no level is ignored here (the scans cannot fail);
/// programs check it up front with [`cap_from_env`].
pub fn level() -> Level {
    *LEVEL.get_or_init(|| {
        let cap = cap_from_env().ok().flatten().unwrap_or(Level::Avx512);
        detected().min(cap)
    })
}

/// Caps the dispatch level at `cap` (in place of `SDM_SIMD`) and returns the level in force
/// (`cap`, or the detected level where that is lower). Must come before the first scan.
pub fn set_cap(cap: Level) -> Result<Level, CapError> {
    let want = detected().min(cap);
    let fixed = *LEVEL.get_or_init(|| want);
    if fixed == want {
        Ok(fixed)
    } else {
        Err(CapError::AlreadyFixed { fixed, asked: cap })
    }
}

/// The levels this CPU can run, from scalar up (what the property tests compare).
#[cfg(test)]
pub(crate) fn available() -> impl Iterator<Item = Level> {
    Level::ALL.into_iter().filter(|&l| l <= detected())
}

/// The CPU's model name (`/proc/cpuinfo` on Linux), for benchmark reports; `None` where it
/// cannot be read.
pub fn cpu_model() -> Option<String> {
    let text = std::fs::read_to_string("/proc/cpuinfo").ok()?;
    text.lines().find_map(|l| {
        let (key, value) = l.split_once(':')?;
        let key = key.trim();
        // x86 names it "model name"; many ARM kernels give only "Hardware" or "CPU part".
        (key == "model name" || key == "Hardware" || key == "Model")
            .then(|| value.trim().to_owned())
            .filter(|v| !v.is_empty())
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    #[test]
    fn names_round_trip_and_unknown_names_are_refused() {
        for l in Level::ALL {
            assert_eq!(l.as_str().parse::<Level>(), Ok(l));
            assert_eq!(l.to_string().to_uppercase().parse::<Level>(), Ok(l));
        }
        assert_eq!(
            "sse9".parse::<Level>(),
            Err(UnknownLevel("sse9".to_owned()))
        );
    }

    #[test]
    fn the_level_never_exceeds_the_detected_one() {
        assert!(level() <= detected());
        assert!(available().all(|l| l <= detected()));
        assert_eq!(available().next(), Some(Level::Scalar));
        // Asking again for the level in force is not an error.
        assert_eq!(set_cap(level()), Ok(level()));
    }
}
