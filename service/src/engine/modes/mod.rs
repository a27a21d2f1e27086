//! The paper's three modes (DESIGN §2), one module each behind one trait.
//!
//! A mode decides how a joint vector becomes an address ([`Representation::encode`]), how
//! far two addresses are apart ([`Representation::distance`]), how the locations within the
//! radius are found ([`Representation::search`], over the mode's own search structure), how
//! a neighbourhood's data combine into one datum ([`Representation::combine`]), where a new
//! location is placed near a query ([`Representation::random_near`]) and how a write
//! changes a location's datum ([`Representation::update_datum`]). Everything the modes
//! share — allocation, victim choice, folds, streams, the jump guard, snapshots — lives in
//! [`Memory`](super::Memory), which holds one [`Modes`] and dispatches on it once per call:
//! the loops over locations are monomorphised per mode (static dispatch, no virtual call
//! per location).

mod arithmetic;
mod binary;
mod mih;
mod sumcode;

use rand_chacha::ChaCha8Rng;

pub(super) use arithmetic::Arithmetic;
pub(super) use binary::{Binary, INDEX_MIN_CAPACITY};
pub(super) use sumcode::SumCode;

/// An upper estimate of the heap bytes of a binary memory's multi-index at capacity.
pub(super) fn mih_max_bytes(width: u32, capacity: u32) -> u64 {
    mih::Mih::max_bytes(width, capacity)
}

use super::config::{MemoryConfig, Mode, Storage};
use super::index::TwoNearest;
use super::quant::{Codec, ValueError};
use super::state::{DATUM_FIELDS, MAX_JOINTS};
use super::store::{Addresses, Data, Store};

/// A query in the representation of the memory's mode.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Query {
    /// Arithmetic: the joint angles in degrees.
    Real([f64; MAX_JOINTS]),
    /// Binary and sum-code: the joint levels and their packed natural-binary word.
    Levels([u16; MAX_JOINTS], u128),
}

/// The read-only parts of a memory a mode works on.
#[derive(Clone, Copy)]
pub(super) struct Ctx<'a> {
    pub(super) config: &'a MemoryConfig,
    pub(super) codec: &'a Codec,
    pub(super) store: &'a Store,
}

/// A datum being written: its values and their levels.
#[derive(Clone, Copy)]
pub(super) struct Datum<'a> {
    pub(super) values: &'a [f64; DATUM_FIELDS],
    pub(super) levels: &'a [u16; DATUM_FIELDS],
}

/// Reusable buffers of the reads.
pub(super) struct Buffers<'a> {
    pub(super) levels: &'a mut Vec<u16>,
    pub(super) sums: &'a mut Vec<i32>,
}

/// What one of the paper's modes does its own way. Implementations hold the mode's derived
/// search structure (never saved, rebuilt from the store on load).
pub(super) trait Representation {
    /// The query of six joint angles (checked against their ranges).
    fn encode(&self, codec: &Codec, joints: &[f64; MAX_JOINTS]) -> Result<Query, ValueError>;

    /// The address of location `i` as a query.
    fn position(&self, ctx: Ctx<'_>, i: usize) -> Query;

    /// The distance from the query to location `i`, computed from the stored address (the
    /// oracle that every search structure is tested against).
    fn distance(&self, ctx: Ctx<'_>, query: &Query, i: usize) -> f64;

    /// The distance of two joint vectors in the step metric of [`Mode::step_unit`].
    fn step_distance(&self, codec: &Codec, a: &[f64; MAX_JOINTS], b: &[f64; MAX_JOINTS]) -> f64;

    /// Fills `nb` with the locations within the radius (in any order) and feeds `two` with
    /// at least every location that could be one of the two nearest, from the search
    /// structure; returns the sum of the distances to all locations when `with_sum` (else
    /// anything). `None` when the structure cannot answer: the caller scans.
    fn search(
        &self,
        ctx: Ctx<'_>,
        query: &Query,
        nb: &mut Vec<(u32, f64)>,
        two: Option<&mut TwoNearest>,
        with_sum: bool,
    ) -> Option<f64>;

    /// Rebuilds the search structure from the stored locations.
    fn rebuild(&mut self, ctx: Ctx<'_>);

    /// Location `i` now lies at `position` (`old`: where it was, when it was reallocated).
    fn index(&mut self, ctx: Ctx<'_>, i: usize, position: &Query, old: Option<&Query>);

    /// The combined datum of `nb` (paper eq. 7 and its bitwise analogues).
    fn combine(&self, ctx: Ctx<'_>, nb: &[(u32, f64)], buffers: Buffers<'_>)
    -> [f64; DATUM_FIELDS];

    /// The combined datum of `nb` for the read with a gain (κ > 0, one member per
    /// sequence): [`Representation::combine`] unless that is no value between the members'.
    fn combine_gain(
        &self,
        ctx: Ctx<'_>,
        nb: &[(u32, f64)],
        buffers: Buffers<'_>,
    ) -> [f64; DATUM_FIELDS] {
        self.combine(ctx, nb, buffers)
    }

    /// How far location `i`, at distance `d` from the query, lies from it along the joints:
    /// the distance by which the read with a gain picks each sequence's nearest member. The
    /// mode's own distance unless that does not follow the joints.
    fn phase_distance(&self, _ctx: Ctx<'_>, _query: &Query, _i: usize, d: f64) -> f64 {
        d
    }

    /// Whether a write can leave a location holding the datum of a place far from it along
    /// the joints (an active location that is near in the mode's distance but not in the
    /// joints), so that the read with a gain must screen out such locations (see
    /// [`Representation::held_step`]).
    fn screens_foreign_data(&self) -> bool {
        false
    }

    /// The step location `i` holds, from its address to its datum's joints, in the step
    /// metric of [`Mode::step_unit`]. Only asked where
    /// [`Representation::screens_foreign_data`].
    fn held_step(&self, _ctx: Ctx<'_>, _i: usize) -> f64 {
        0.0
    }

    /// Whether the read with a gain measures the query's offset from its unrounded level
    /// (see `Memory::apply_gain`): where the mode's distance is an L1 distance in levels,
    /// so that a fraction of a level is a fraction of its distance; `local`: the memory
    /// writes locally ([`MemoryConfig::writes_locally`]).
    ///
    /// [`MemoryConfig::writes_locally`]: super::config::MemoryConfig::writes_locally
    fn gain_from_unrounded_level(&self, _local: bool) -> bool {
        false
    }

    /// The step location `i` holds, from its address to its datum's joints, per joint in
    /// degrees: where the take it belongs to went next from there. `None` where the mode
    /// cannot tell without decoding a whole code (sum-code counters); the heading screen of
    /// the read with a gain then keeps every member.
    fn held_motion(&self, ctx: Ctx<'_>, i: usize) -> Option<[f64; MAX_JOINTS]> {
        levels_motion(ctx, i)
    }

    /// The location nearest to the query by phase distance (ties: the lowest) of those
    /// holding a step of at most `limit` ([`Representation::held_step`]), with its
    /// distance in the mode's metric: from the mode's index, or with `scan` (the oracle)
    /// by one pass over every location. `None` where the mode does not screen or no
    /// location qualifies.
    fn nearest_intact(
        &self,
        _ctx: Ctx<'_>,
        _query: &Query,
        _limit: f64,
        _scan: bool,
    ) -> Option<(u32, f64)> {
        None
    }

    /// Fills `out` with every location within `reach` of the query along the joints (the
    /// phase distance, inclusive; in no particular order), each with its distance in the
    /// mode's metric: from the mode's index, or with `scan` (the oracle) by one pass over
    /// every location. Returns false, leaving `out` empty, where the mode has no such
    /// search. Binary's read with a gain takes its members so when it writes locally
    /// ([`Representation::reads_along_joints`]); every mode's read looks so past a turn
    /// (`Memory::look_past_turn`).
    fn within_reach(
        &self,
        _ctx: Ctx<'_>,
        _query: &Query,
        _reach: f64,
        _scan: bool,
        _out: &mut Vec<(u32, f64)>,
    ) -> bool {
        false
    }

    /// Whether the read with a gain takes its members along the joints
    /// ([`Representation::within_reach`]) instead of from the neighbourhood in the mode's
    /// distance; `local`: the memory writes locally ([`MemoryConfig::writes_locally`]).
    ///
    /// [`MemoryConfig::writes_locally`]: super::config::MemoryConfig::writes_locally
    fn reads_along_joints(&self, _local: bool) -> bool {
        false
    }

    /// A position within the radius of `query`, drawn from `rng`.
    fn random_near(&self, ctx: Ctx<'_>, rng: &mut ChaCha8Rng, query: &Query) -> Query;

    /// Writes the datum to location `i` (`is_new`: just allocated or reallocated). Returns
    /// whether the location now carries the datum's `seq_id` and index.
    fn update_datum(
        &self,
        config: &MemoryConfig,
        codec: &Codec,
        data: &mut Data,
        i: usize,
        is_new: bool,
        datum: Datum<'_>,
    ) -> bool;

    /// Heap bytes of the search structure.
    fn heap_bytes(&self) -> usize;
}

/// The implementation of a memory's mode. An enum rather than a trait object, so that a
/// call dispatches once and everything below it is compiled for its mode.
// One per memory: the sizes of the variants do not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub(super) enum Modes {
    Arithmetic(Arithmetic),
    Binary(Binary),
    SumCode(SumCode),
}

/// Runs `$body` with `$m` bound to the memory's mode implementation.
macro_rules! dispatch {
    ($modes:expr, $m:ident => $body:expr) => {
        match $modes {
            $crate::engine::modes::Modes::Arithmetic($m) => $body,
            $crate::engine::modes::Modes::Binary($m) => $body,
            $crate::engine::modes::Modes::SumCode($m) => $body,
        }
    };
}
pub(super) use dispatch;

impl Modes {
    /// The implementation of `config`'s mode, with an empty search structure.
    pub(super) fn new(config: &MemoryConfig, codec: &Codec) -> Self {
        match config.mode {
            Mode::Arithmetic => Self::Arithmetic(Arithmetic::new(config)),
            Mode::Binary => Self::Binary(Binary::new(config, codec)),
            Mode::SumCode => Self::SumCode(SumCode::new(codec)),
        }
    }
}

/// The empty store of a mode: addresses as reals or levels, data as reals, levels or
/// counters.
pub(super) fn empty_store(config: &MemoryConfig) -> Store {
    let addr = match config.mode {
        Mode::Arithmetic => Addresses::Real(Default::default()),
        Mode::Binary | Mode::SumCode => Addresses::Levels(Default::default()),
    };
    let data = match (config.mode, config.storage) {
        (Mode::Arithmetic, _) => Data::Real(Vec::new()),
        (_, Storage::SingleBit) => Data::Levels(Vec::new()),
        (_, Storage::Counters) => Data::Counters {
            stride: config.datum_bits() as usize,
            counters: Vec::new(),
        },
    };
    Store {
        addr,
        data,
        seq: Vec::new(),
        index: Vec::new(),
        last_used: Vec::new(),
    }
}

/// Stores `position` as the address of location `i`, or appends it when `i` is the number
/// of locations.
pub(super) fn set_address(addr: &mut Addresses, i: usize, position: &Query) {
    match (addr, position) {
        (Addresses::Real(cols), Query::Real(p)) => {
            for f in 0..MAX_JOINTS {
                set_or_push(&mut cols[f], i, p[f]);
            }
        }
        (Addresses::Levels(cols), Query::Levels(q, _)) => {
            for f in 0..MAX_JOINTS {
                set_or_push(&mut cols[f], i, q[f]);
            }
        }
        // A query is always built in the representation of the memory's mode.
        _ => {}
    }
}

fn set_or_push<T>(col: &mut Vec<T>, i: usize, v: T) {
    if let Some(x) = col.get_mut(i) {
        *x = v;
    } else {
        col.push(v);
    }
}

/// The levels of location `i` in a levels store (zeros in a real one, which a levels mode
/// never has).
pub(super) fn levels_at(store: &Store, i: usize) -> [u16; MAX_JOINTS] {
    match &store.addr {
        Addresses::Levels(cols) => std::array::from_fn(|f| cols[f][i]),
        Addresses::Real(_) => [0; MAX_JOINTS],
    }
}

/// [`Representation::held_motion`] of a quantised mode storing single-bit data: the
/// datum's levels less the address's, in degrees.
pub(super) fn levels_motion(ctx: Ctx<'_>, i: usize) -> Option<[f64; MAX_JOINTS]> {
    let Data::Levels(rows) = &ctx.store.data else {
        return None;
    };
    let a = levels_at(ctx.store, i);
    let row = rows.get(i)?;
    Some(std::array::from_fn(|f| {
        (f64::from(row[f]) - f64::from(a[f])) * ctx.codec.fields[f].resolution
    }))
}

/// Kanerva's counter update of one location for a datum of `levels`: +1 on every bit that
/// is one in the code, −1 on every other, saturating. `one(f, q, b)` says whether bit `b`
/// of field `f`'s code of level `q` is one; `width(f)` is the field's code width.
pub(super) fn update_counters(
    row: &mut [i8],
    levels: &[u16; DATUM_FIELDS],
    width: impl Fn(usize) -> usize,
    one: impl Fn(usize, usize, usize) -> bool,
) {
    let mut offset = 0;
    for (f, &q) in levels.iter().enumerate() {
        let q = usize::from(q);
        let w = width(f);
        for (b, c) in row[offset..offset + w].iter_mut().enumerate() {
            *c = if one(f, q, b) {
                c.saturating_add(1)
            } else {
                c.saturating_sub(1)
            };
        }
        offset += w;
    }
}

/// Single-bit or counter storage of a levels mode: overwrite the levels, or count.
pub(super) fn update_levels_datum(
    data: &mut Data,
    i: usize,
    levels: &[u16; DATUM_FIELDS],
    width: impl Fn(usize) -> usize,
    one: impl Fn(usize, usize, usize) -> bool,
) {
    match data {
        Data::Levels(rows) => rows[i] = *levels,
        Data::Counters { stride, counters } => {
            let row = &mut counters[i * *stride..(i + 1) * *stride];
            update_counters(row, levels, width, one);
        }
        // A levels mode never stores reals.
        Data::Real(_) => {}
    }
}

/// The L1 distance of two joint vectors in quantisation levels: the step metric of binary
/// and sum-code memories.
pub(super) fn level_step(codec: &Codec, a: &[f64; MAX_JOINTS], b: &[f64; MAX_JOINTS]) -> f64 {
    (0..MAX_JOINTS)
        .map(|f| (a[f] - b[f]).abs() / codec.fields[f].resolution)
        .sum()
}

/// Interleaved partial sums of the distances to all locations.
pub(super) const LANES: usize = 8;

/// The order in which the average distance sums: location `i` goes to lane `i % 8`, each
/// lane sums in location order, and the lanes are added pairwise. Fixed, so the answer is
/// deterministic; interleaved, so the sum is not one chain of dependent additions and the
/// full scan of an arithmetic memory runs at the speed of the square roots (and it rounds
/// less than a single running sum). Integer distances (binary, sum-code) sum exactly in
/// any order.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Lanes(pub(super) [f64; LANES]);

impl Lanes {
    #[inline]
    pub(super) fn add(&mut self, i: usize, d: f64) {
        self.0[i % LANES] += d;
    }

    pub(super) fn total(&self) -> f64 {
        let l = &self.0;
        ((l[0] + l[1]) + (l[2] + l[3])) + ((l[4] + l[5]) + (l[6] + l[7]))
    }
}

/// What a scan of all locations found.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Scan {
    pub(super) nearest: Option<(u32, f64)>,
    pub(super) second: Option<f64>,
    pub(super) sum: f64,
    /// The neighbourhood member nearest to the query (ties: the lowest location).
    pub(super) best_in_nb: Option<u32>,
}

/// Appends, in location order, every location within `reach` of the query in the mode's own
/// distance, with that distance: [`Representation::within_reach`]'s pass over every location
/// where the mode's distance is the distance along the joints (arithmetic, sum-code).
pub(super) fn scan_within<R: Representation>(
    mode: &R,
    ctx: Ctx<'_>,
    query: &Query,
    reach: f64,
    out: &mut Vec<(u32, f64)>,
) {
    out.extend(
        (0..ctx.store.len())
            .map(|i| (i as u32, mode.distance(ctx, query, i)))
            .filter(|&(_, d)| d <= reach),
    );
}

/// Scans every location (the oracle): fills `nb` with those within the radius and returns
/// the nearest, the second nearest and (if asked) the sum of all distances. Generic, so that
/// the distance is the mode's, inlined.
pub(super) fn scan_all<R: Representation>(
    mode: &R,
    ctx: Ctx<'_>,
    query: &Query,
    nb: &mut Vec<(u32, f64)>,
    with_sum: bool,
) -> Scan {
    nb.clear();
    let r = ctx.config.radius;
    let mut scan = Scan::default();
    let mut best_nb = f64::INFINITY;
    let mut sum = Lanes::default();
    for i in 0..ctx.store.len() {
        let d = mode.distance(ctx, query, i);
        if with_sum {
            sum.add(i, d);
        }
        match scan.nearest {
            Some((_, n)) if d >= n => {
                if scan.second.is_none_or(|s| d < s) {
                    scan.second = Some(d);
                }
            }
            Some((_, n)) => {
                scan.second = Some(n);
                scan.nearest = Some((i as u32, d));
            }
            None => scan.nearest = Some((i as u32, d)),
        }
        if d <= r {
            nb.push((i as u32, d));
            if d < best_nb {
                best_nb = d;
                scan.best_in_nb = Some(i as u32);
            }
        }
    }
    scan.sum = sum.total();
    scan
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::Representation as _;
    use crate::engine::{FieldRange, Memory, MemoryConfig, Mode, State};

    /// A xorshift64 generator, the same stream every run: the random walks of the
    /// tree-against-scan tests.
    pub(super) fn xorshift() -> impl FnMut() -> u64 {
        let mut rng = 0x2545_f491_4f6c_dd1du64;
        move || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            rng
        }
    }

    /// The members within reach along the joints, as the read takes them past a turn, are
    /// the same from the arithmetic and sum-code trees as from the pass over every location,
    /// at every reach: on a walk that crosses and revisits (ties along the joints).
    #[test]
    fn the_members_within_reach_from_the_tree_equal_the_scan_in_arithmetic_and_sum_code() {
        for mode in [Mode::Arithmetic, Mode::SumCode] {
            let config = MemoryConfig::builder(mode)
                .joint_range(FieldRange::new(-20.0, 20.0, 0.5))
                .radius(3.0)
                .capacity(1500)
                .seed(7)
                .build()
                .unwrap();
            let mut memory = Memory::new(config).unwrap();
            let mut next = xorshift();
            let mut at = [0.0f64; 6];
            let mut addresses = Vec::new();
            for i in 0..2000u32 {
                let step: [f64; 6] = std::array::from_fn(|_| (next() % 5) as f64 * 0.5 - 1.0);
                let to = std::array::from_fn(|f| (at[f] + step[f]).clamp(-20.0, 20.0));
                memory.write(&at, &State::new(0, i, to, [0.0; 6])).unwrap();
                addresses.push(at);
                at = to;
            }
            let indexed = match &memory.mode {
                super::Modes::Arithmetic(a) => a.indexed(),
                super::Modes::SumCode(s) => s.indexed(),
                super::Modes::Binary(_) => false,
            };
            assert!(indexed, "{mode:?}: the fast path is the tree's");
            let ctx = memory.ctx();
            let mut within = 0;
            for (k, a) in addresses.iter().enumerate().step_by(41) {
                let shifted = a.map(|x| (x + 0.25 * (k % 3) as f64).clamp(-20.0, 20.0));
                for q in [*a, shifted] {
                    let query = memory.query(&crate::engine::state::pad(&q)).unwrap();
                    for reach in [0.0, 1.0, 4.0, 9.0, 40.0] {
                        let (mut fast, mut scan) = (Vec::new(), Vec::new());
                        let (f, s) = dispatch!(&memory.mode, r => (
                            r.within_reach(ctx, &query, reach, false, &mut fast),
                            r.within_reach(ctx, &query, reach, true, &mut scan),
                        ));
                        assert!(f && s, "{mode:?}");
                        assert_eq!(fast, scan, "{mode:?} {q:?} reach {reach}");
                        assert!(scan.iter().all(|&(i, d)| d <= reach
                            && d == dispatch!(&memory.mode, r => r.distance(ctx, &query, i as usize))));
                        within += scan.len();
                    }
                }
            }
            assert!(
                within > 1000,
                "{mode:?}: the reaches held locations: {within}"
            );
        }
    }
}
