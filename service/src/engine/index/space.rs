use crate::engine::state::MAX_JOINTS;

/// A coordinate space: its coordinate type and the distance brute force computes.
pub(crate) trait Space {
    /// One coordinate.
    type C: Copy + PartialOrd + std::fmt::Debug;
    /// A per-dimension distance from the query to a cell (a lower bound on the point's).
    type Off: Copy + Default + std::fmt::Debug;
    /// The distance over the first `dims` coordinates (the memory's joints: the others are
    /// zero in every point and query) as the brute-force scan computes it, bit for bit.
    fn distance(p: &[Self::C; MAX_JOINTS], q: &[Self::C; MAX_JOINTS], dims: usize) -> f64;
    /// `hi − lo` for `lo ≤ hi`, computed as the distance computes a coordinate difference
    /// (the offset of a query from a box face, a lower bound on a point's difference).
    fn offset(lo: Self::C, hi: Self::C) -> Self::Off;
    /// True when every point whose per-dimension differences from the query are at least
    /// `off` lies farther than `t` (so a box with these offsets can be skipped).
    fn exceeds(off: &[Self::Off; MAX_JOINTS], t: f64) -> bool;
    /// A split value strictly inside `(lo, hi)`, if the cell can still be halved.
    fn midpoint(lo: Self::C, hi: Self::C) -> Option<Self::C>;
    /// Width of a cell dimension, to choose the dimension to split.
    fn width(lo: Self::C, hi: Self::C) -> f64;
}

/// Arithmetic mode: f64 joint angles, Euclidean distance.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Euclid;

impl Space for Euclid {
    type C = f64;
    type Off = f64;

    #[inline]
    fn distance(p: &[f64; MAX_JOINTS], q: &[f64; MAX_JOINTS], dims: usize) -> f64 {
        let mut s = 0.0;
        for f in 0..dims.min(MAX_JOINTS) {
            let d = p[f] - q[f];
            s += d * d;
        }
        s.sqrt()
    }

    #[inline]
    fn offset(lo: f64, hi: f64) -> f64 {
        hi - lo
    }

    /// Exactness: for a point `c` beyond a box face `b` on the far side from `q`,
    /// `|c − q| ≥ |b − q|`, and correctly rounded subtraction, squaring, addition and square
    /// root are all monotone, so the bound below, computed with the same operations in the
    /// same order as [`Euclid::distance`], never exceeds the point's computed distance. A
    /// cell is skipped only when the bound is strictly above `t`: a location at exactly
    /// `d == r` is always reached.
    #[inline]
    fn exceeds(off: &[f64; MAX_JOINTS], t: f64) -> bool {
        let mut s = 0.0;
        for &o in off {
            s += o * o;
        }
        // The square root only when the cheap test cannot decide (t * t may round up).
        s > t * t && s.sqrt() > t
    }

    fn midpoint(lo: f64, hi: f64) -> Option<f64> {
        let m = 0.5 * (lo + hi);
        (lo < m && m < hi).then_some(m)
    }

    fn width(lo: f64, hi: f64) -> f64 {
        hi - lo
    }
}

/// Sum-code mode: quantisation levels, L1 distance (= Hamming distance of the thermometer
/// codes). Integer arithmetic, so the bounds are exact.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Manhattan;

impl Space for Manhattan {
    type C = u16;
    type Off = u32;

    #[inline]
    fn distance(p: &[u16; MAX_JOINTS], q: &[u16; MAX_JOINTS], dims: usize) -> f64 {
        let mut s = 0u32;
        for f in 0..dims.min(MAX_JOINTS) {
            s += u32::from(p[f].abs_diff(q[f]));
        }
        f64::from(s)
    }

    #[inline]
    fn offset(lo: u16, hi: u16) -> u32 {
        u32::from(hi - lo)
    }

    #[inline]
    fn exceeds(off: &[u32; MAX_JOINTS], t: f64) -> bool {
        f64::from(off.iter().sum::<u32>()) > t
    }

    fn midpoint(lo: u16, hi: u16) -> Option<u16> {
        // Cells are [lo, hi): a cell of one level cannot be halved.
        (hi - lo >= 2).then(|| lo + (hi - lo) / 2)
    }

    fn width(lo: u16, hi: u16) -> f64 {
        f64::from(hi - lo)
    }
}
