//! The bounds a configuration is validated against.

/// Most folds a memory may have: a predict carries at most this many states of history.
pub const MAX_FOLDS: u32 = 8;
/// Most hard locations per fold. At 2^27 an arithmetic fold holds about 30 GB; the bound
/// exists so that a typo cannot ask the daemon for more than a machine has (see
/// [`MemoryConfig::max_bytes`] for the real budget check).
///
/// [`MemoryConfig::max_bytes`]: super::MemoryConfig::max_bytes
pub const MAX_CAPACITY: u32 = 1 << 27;
/// Most locations a write may allocate: each one is a random draw near the address, and
/// more than this turns a single write into a scan-sized burst of work.
pub const MAX_MIN_ACTIVE: u32 = 64;
/// Largest activation radius (and novelty distance, step and jump limit) accepted, in the
/// mode's unit. Every distance of every mode is below it (a sum-code address is at most
/// 6 × 65535 levels wide, far under 10^6 only when fields are coarse; a larger radius
/// means "everything" and is better said as such), so it only refuses nonsense such as 1e300.
pub const MAX_RADIUS: f64 = 1.0e6;
/// Largest read gain κ: beyond 2 the read extrapolates further than the neighbourhood's
/// own displacement reaches and the closed loop overshoots.
pub const MAX_READ_GAIN: f64 = 2.0;
