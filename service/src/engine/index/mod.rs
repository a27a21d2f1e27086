//! Search structures derived from the hard locations: never serialised, rebuilt on load
//! (the k-d tree in bulk, [`KdTree::from_points`]), maintained incrementally by every
//! allocation and reallocation.
//!
//! - [`kdtree`]: [`KdTree`], a bucket point-region k-d tree over the six joint coordinates.
//!   It answers a radius query (the neighbourhood) and the two nearest locations in one
//!   traversal, with exactly the brute-force answers (see [`Space::exceeds`] for why no
//!   location at exactly the radius can be lost to rounding).
//! - [`space`]: the coordinate spaces the tree is generic over, [`Euclid`] (arithmetic mode)
//!   and [`Manhattan`] (sum-code mode), each with the distance the brute-force scan computes.
//! - [`level_sums`]: [`LevelSums`], per-joint Fenwick trees of level counts and level sums,
//!   which give the exact sum of L1 distances from a query to all locations in `O(6 log L)`.
//! - [`recency`]: [`Recency`], the locations ordered by (last use, location), for
//!   least-recently-used reallocation in `O(1)` instead of a scan.
//!
//! ## Why a point-region tree
//!
//! Cells are split at the midpoint of the cell (not at a median of its points), in the widest
//! cell dimension in which the cell's points differ. The root cell is the configured joint
//! range, so every cell is a fixed dyadic box and the depth is bounded by the resolution of
//! the data (about 6 × log2(range / spacing)) whatever the insertion order. A median or
//! sliding-midpoint split adapts better to a static set but degenerates into a list when, as
//! here, locations arrive one after another along a trajectory. Buckets hold copies of their
//! points, so a leaf scan reads contiguous memory instead of gathering from six columns.
//! Every node keeps the bounding box of its points, which is what the search prunes with:
//! a cell crossed by a trajectory is mostly empty, its box a thin sliver around the path.

mod kdtree;
mod level_sums;
mod recency;
mod space;

pub(crate) use kdtree::{KdTree, TwoNearest};
pub(crate) use level_sums::LevelSums;
pub(crate) use recency::Recency;
pub(crate) use space::{Euclid, Manhattan, Space};

/// No node.
const NIL: u32 = u32::MAX;
