//! Comparing two joint paths whatever their speed: resampling by arc length and dynamic time
//! warping (DTW), the score of `sim-arm generalise`.
//!
//! Two demonstrations of one task differ in speed and sampling rate; comparing them sample by
//! sample would score the timing, not the path. So both paths are first resampled to the same
//! number of points evenly spaced along their joint-space arc length ([`resample_by_arc`]),
//! then aligned by DTW with the Euclidean joint distance ([`dtw`]); the score is the aligned
//! cost per point ([`dtw_per_point`]), in degrees.

use crate::arm::MAX_JOINTS;
use crate::trajectory::joint_distance;

/// The points the generalisation benchmark resamples every path to.
pub const RESAMPLE_POINTS: usize = 100;

/// `n` points evenly spaced along the polyline `path` by joint-space arc length, the first
/// and the last point of `path` included. A path of one point (or of zero length) gives `n`
/// copies of its first point; an empty path or `n` = 0 gives nothing.
pub fn resample_by_arc(path: &[[f64; MAX_JOINTS]], n: usize) -> Vec<[f64; MAX_JOINTS]> {
    let Some(first) = path.first() else {
        return Vec::new();
    };
    if n == 0 {
        return Vec::new();
    }
    let mut arc = Vec::with_capacity(path.len());
    let mut acc = 0.0;
    arc.push(0.0);
    for w in path.windows(2) {
        acc += joint_distance(&w[0], &w[1]);
        arc.push(acc);
    }
    let total = acc;
    if total <= 0.0 || n == 1 {
        return vec![*first; n];
    }
    let mut out = Vec::with_capacity(n);
    let mut k = 0;
    for m in 0..n {
        let at = total * m as f64 / (n - 1) as f64;
        while k + 2 < arc.len() && arc[k + 1] < at {
            k += 1;
        }
        let (s0, s1) = (arc[k], arc[(k + 1).min(arc.len() - 1)]);
        let (a, b) = (&path[k], &path[(k + 1).min(path.len() - 1)]);
        let f = if s1 > s0 {
            ((at - s0) / (s1 - s0)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        out.push(std::array::from_fn(|j| a[j] + (b[j] - a[j]) * f));
    }
    out
}

/// The size of a motion: the Euclidean norm of its per-joint ranges,
/// `sqrt(Σ_j (max_j q_j − min_j q_j)²)`, degrees. It is the one measure every judging
/// threshold of `sim-arm generalise` is a fraction of, and the divisor of the normalised DTW
/// ([`normalised_dtw_per_point`]), so that the same motion scaled about its goal by any
/// factor is judged alike: scaling a path by F scales its extent by F. Joints that do not
/// move add nothing. 0 for an empty path or a single point.
pub fn extent(path: &[[f64; MAX_JOINTS]]) -> f64 {
    let Some(first) = path.first() else {
        return 0.0;
    };
    let mut lo = *first;
    let mut hi = *first;
    for q in path {
        for j in 0..MAX_JOINTS {
            lo[j] = lo[j].min(q[j]);
            hi[j] = hi[j].max(q[j]);
        }
    }
    (0..MAX_JOINTS)
        .map(|j| (hi[j] - lo[j]).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// The spacing [`dtw_per_point`] thins every path to before resampling it, as a fraction of
/// the reference's [`extent`]: 1/300.
///
/// Why thin at all: arc length is measured along the recorded samples, and sensor noise
/// lengthens it. At 1000 Hz consecutive samples of a PA10 task lie about 0.09° apart while
/// 0.02° of noise per joint moves each by about 0.05°, so that the slow stretches (the start,
/// corners, the approach to the goal, where the arm decelerates and samples crowd) gain most
/// of their length from noise. Resampled by that length, a dense recording puts most of its
/// 100 points where the arm was slow, and a path scored against it is judged mostly there:
/// the same take thinned to 6° scored 1.0° against itself at 1000 Hz (0.2° at 10 Hz).
///
/// Why relative: an absolute spacing (it was 0.5°) thins a motion of 10° to a handful of
/// points and leaves one of 200° untouched, so the same motion at two scales was judged
/// differently. 1/300 of the extent is 0.5° on a motion of 150° (tasks A–C span 150–200°,
/// about the old figure there) and 0.1° on one of 30°. Sensor noise stays absolute: on a
/// motion of a few degrees the spacing falls below the noise and the score of a dense
/// recording carries a noise floor (see `BENCHMARKS.md`, issue 22).
pub const THIN_FRACTION: f64 = 1.0 / 300.0;

/// The thinning spacing of `reference`: [`THIN_FRACTION`] of its [`extent`], but never
/// less than [`NOISE_SPACINGS`] times its sensor noise ([`noise_sigma`]), degrees.
///
/// Why a noise floor: the spacing exists to take the noise out of the arc length, and a
/// spacing below the noise keeps every sample. On a motion of 7° recorded at 1000 Hz (a
/// planar shape at ×0.2) 1/300 of the extent is 0.02°, while 0.02° of noise per joint moves
/// consecutive samples about 0.07° apart: the thinned take was a random walk some twenty
/// times longer than the motion, and a prediction 0.2° along the path was judged a skip of
/// four hundred samples.
pub fn thin_spacing(reference: &[[f64; MAX_JOINTS]]) -> f64 {
    (THIN_FRACTION * extent(reference)).max(NOISE_SPACINGS * noise_sigma(reference))
}

/// The noise floor of [`thin_spacing`], in multiples of [`noise_sigma`]: two samples of
/// white noise lie about `√2·σ` apart, and one kept point in four lies within `4σ` of the
/// last only by noise when the arm is still.
pub const NOISE_SPACINGS: f64 = 4.0;

/// The sensor noise of a path, estimated from the path itself: the Euclidean norm over the
/// joints of each joint's σ, from the median absolute second difference of its samples
/// (white noise of σ gives second differences of variance 6σ², whose median absolute value
/// is 0.6745·√6·σ). A smooth motion sampled densely adds almost nothing to a second
/// difference; one sampled sparsely adds its curvature, which only raises the floor where
/// the samples lie far apart anyway. 0 for fewer than three points.
pub fn noise_sigma(path: &[[f64; MAX_JOINTS]]) -> f64 {
    if path.len() < 3 {
        return 0.0;
    }
    let mut d2: Vec<f64> = Vec::with_capacity(path.len() - 2);
    let mut sum_sq = 0.0;
    for j in 0..MAX_JOINTS {
        d2.clear();
        d2.extend(
            path.windows(3)
                .map(|w| (w[2][j] - 2.0 * w[1][j] + w[0][j]).abs()),
        );
        let mid = d2.len() / 2;
        let (_, median, _) = d2.select_nth_unstable_by(mid, f64::total_cmp);
        let sigma = *median / (MEDIAN_ABS_NORMAL * 6f64.sqrt());
        sum_sq += sigma * sigma;
    }
    sum_sq.sqrt()
}

/// The median of |x| for a standard normal x.
const MEDIAN_ABS_NORMAL: f64 = 0.674_489_750_196_081_7;

/// The points of `path` that lie at least `spacing` (joint distance, degrees) from the
/// previous point kept and from the last point; the first and the last point are always
/// kept.
pub fn thin(path: &[[f64; MAX_JOINTS]], spacing: f64) -> Vec<[f64; MAX_JOINTS]> {
    let Some((last, rest)) = path.split_last() else {
        return Vec::new();
    };
    let mut out: Vec<[f64; MAX_JOINTS]> = Vec::with_capacity(path.len());
    for p in rest {
        let apart = out
            .last()
            .is_none_or(|q| joint_distance(q, p) >= spacing && joint_distance(p, last) >= spacing);
        if apart {
            out.push(*p);
        }
    }
    out.push(*last);
    out
}

/// The dynamic time warping cost of aligning `a` with `b`: the least sum of Euclidean joint
/// distances over monotone alignments that match first with first and last with last (each
/// step advances in `a`, in `b`, or in both). `None` when either path is empty.
pub fn dtw(a: &[[f64; MAX_JOINTS]], b: &[[f64; MAX_JOINTS]]) -> Option<f64> {
    if a.is_empty() || b.is_empty() {
        return None;
    }
    let m = b.len();
    let mut prev = vec![f64::INFINITY; m];
    let mut cur = vec![f64::INFINITY; m];
    for (i, p) in a.iter().enumerate() {
        for (j, q) in b.iter().enumerate() {
            let d = joint_distance(p, q);
            let best = if i == 0 && j == 0 {
                0.0
            } else {
                let up = if i > 0 { prev[j] } else { f64::INFINITY };
                let left = if j > 0 { cur[j - 1] } else { f64::INFINITY };
                let diag = if i > 0 && j > 0 {
                    prev[j - 1]
                } else {
                    f64::INFINITY
                };
                up.min(left).min(diag)
            };
            cur[j] = best + d;
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    Some(prev[m - 1])
}

/// The score of a path against a reference: both thinned to [`thin_spacing`] of the
/// reference's [`extent`], resampled to [`RESAMPLE_POINTS`] points by arc length, the DTW
/// cost divided by that number — the mean distance, in degrees, of a point of one path to
/// the point of the other it is aligned with. 0 for the same path at any speed or sampling
/// rate. `None` when either path is empty.
pub fn dtw_per_point(path: &[[f64; MAX_JOINTS]], reference: &[[f64; MAX_JOINTS]]) -> Option<f64> {
    let spacing = thin_spacing(reference);
    let a = resample_by_arc(&thin(path, spacing), RESAMPLE_POINTS);
    let b = resample_by_arc(&thin(reference, spacing), RESAMPLE_POINTS);
    dtw(&a, &b).map(|c| c / RESAMPLE_POINTS as f64)
}

/// [`dtw_per_point`] divided by the reference's [`extent`]: a fraction of the motion's
/// size, the same for a motion and its copy scaled about any point. `None` when either
/// path is empty or the reference does not move.
pub fn normalised_dtw_per_point(
    path: &[[f64; MAX_JOINTS]],
    reference: &[[f64; MAX_JOINTS]],
) -> Option<f64> {
    let e = extent(reference);
    if e > 0.0 {
        dtw_per_point(path, reference).map(|d| d / e)
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt as _, SeedableRng as _};

    /// 7° along j2 and j3 in `n` samples, each joint with Gaussian noise of `sigma`.
    fn noisy_line(n: usize, sigma: f64) -> Vec<[f64; MAX_JOINTS]> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut gauss = move || {
            // Box–Muller, one variate per call.
            let u: f64 = rng.random::<f64>().max(f64::MIN_POSITIVE);
            let v: f64 = rng.random();
            (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        };
        (0..n)
            .map(|k| {
                let f = k as f64 / (n - 1) as f64;
                let mut q = [0.0; MAX_JOINTS];
                q[1] = 5.0 * f;
                q[2] = 5.0 * f;
                q.map(|x| x + sigma * gauss())
            })
            .collect()
    }

    #[test]
    fn the_thinning_spacing_stays_above_the_sensor_noise() {
        // Dense and small: 7° in 5000 samples, 0.02° of noise per joint (√6 · 0.02 ≈ 0.049°
        // over the joints). 1/300 of the extent would be 0.024°, below the noise.
        let noisy = noisy_line(5000, 0.02);
        let sigma = noise_sigma(&noisy);
        assert!((0.04..0.06).contains(&sigma), "estimated noise {sigma}");
        let spacing = thin_spacing(&noisy);
        assert!(spacing >= NOISE_SPACINGS * 0.04, "spacing {spacing}");
        // Thinned at that spacing, the arc is the motion's, not the noise's random walk.
        let thinned = thin(&noisy, spacing);
        let arc: f64 = thinned
            .windows(2)
            .map(|w| joint_distance(&w[0], &w[1]))
            .sum();
        assert!(arc < 1.3 * 50f64.sqrt(), "arc {arc}");
        // Noise-free, the spacing is the fraction of the extent.
        let clean = noisy_line(5000, 0.0);
        assert!(noise_sigma(&clean) < 1e-9);
        assert!((thin_spacing(&clean) - THIN_FRACTION * extent(&clean)).abs() < 1e-12);
    }

    fn p(x: f64) -> [f64; MAX_JOINTS] {
        [x, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    }

    #[test]
    fn resampling_spaces_points_evenly_along_the_path() {
        // An L: 3 along j1, then 1 along j2; 5 points are 1 apart.
        let l = [p(0.0), p(3.0), [3.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]];
        let r = resample_by_arc(&l, 5);
        assert_eq!(r.len(), 5);
        let expect = [
            p(0.0),
            p(1.0),
            p(2.0),
            p(3.0),
            [3.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ];
        for (got, want) in r.iter().zip(&expect) {
            assert!(joint_distance(got, want) < 1e-12, "{got:?} vs {want:?}");
        }
    }

    #[test]
    fn resampling_ignores_how_densely_a_path_was_sampled() {
        let sparse = [p(0.0), p(10.0)];
        let dense: Vec<_> = (0..=1000).map(|k| p(f64::from(k) * 0.01)).collect();
        let a = resample_by_arc(&sparse, 11);
        let b = resample_by_arc(&dense, 11);
        for (x, y) in a.iter().zip(&b) {
            assert!(joint_distance(x, y) < 1e-9);
        }
    }

    #[test]
    fn degenerate_paths_resample_to_copies_or_nothing() {
        assert!(resample_by_arc(&[], 5).is_empty());
        assert!(resample_by_arc(&[p(1.0)], 0).is_empty());
        assert_eq!(resample_by_arc(&[p(1.0), p(1.0)], 3), vec![p(1.0); 3]);
    }

    #[test]
    fn dtw_of_known_small_cases() {
        // The same path: 0.
        let a = [p(0.0), p(1.0), p(2.0)];
        assert_eq!(dtw(&a, &a), Some(0.0));
        // A repeated point is absorbed by the warp: 0.
        let b = [p(0.0), p(1.0), p(1.0), p(2.0)];
        assert_eq!(dtw(&a, &b), Some(0.0));
        // Offset by one: the warp matches 1↔1 and 2↔2, leaving the ends: 1 + 0 + 0 + 1.
        let c = [p(1.0), p(2.0), p(3.0)];
        assert_eq!(dtw(&a, &c), Some(1.0 + 0.0 + 0.0 + 1.0));
        // Worked by hand: a = 0,1,2 vs d = 0,2: 0↔0, 1↔2 (or 1↔0), 2↔2: cost 1.
        let d = [p(0.0), p(2.0)];
        assert_eq!(dtw(&a, &d), Some(1.0));
        assert_eq!(dtw(&a, &[]), None);
    }

    #[test]
    fn dtw_is_symmetric() {
        let a = [p(0.0), p(0.5), p(3.0), p(4.0)];
        let b = [p(0.2), p(2.0), p(4.5)];
        assert_eq!(dtw(&a, &b), dtw(&b, &a));
    }

    #[test]
    fn thinning_keeps_both_ends_and_drops_points_closer_than_the_spacing() {
        let path = [p(0.0), p(0.2), p(0.6), p(0.7), p(1.4), p(1.5)];
        assert_eq!(thin(&path, 0.5), vec![p(0.0), p(0.6), p(1.5)]);
        assert_eq!(thin(&[p(3.0)], 0.5), vec![p(3.0)]);
        assert!(thin(&[], 0.5).is_empty());
    }

    /// A dense recording that is slow for its first 10° (0.01° a sample) and fast for the
    /// next 140° (0.5° a sample), with ±0.05° of noise on a second joint: the noise makes
    /// its slow part ten times as long as it is. (150° of extent thin it to 0.5°; on a
    /// motion of 30° the spacing, 0.1°, would be the noise's own — the noise floor of
    /// small motions.)
    fn slow_then_fast_with_noise() -> Vec<[f64; MAX_JOINTS]> {
        let mut out = Vec::new();
        let mut x = 0.0;
        let mut k = 0u32;
        while x < 150.0 {
            let noise = if k.is_multiple_of(2) { 0.05 } else { -0.05 };
            out.push([x, noise, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
            x += if x < 10.0 { 0.01 } else { 0.5 };
            k += 1;
        }
        out
    }

    #[test]
    fn sensor_noise_does_not_decide_where_a_dense_path_is_scored() {
        let dense = slow_then_fast_with_noise();
        let clean: Vec<_> = (0..=150).map(|k| p(f64::from(k))).collect();
        // Thinned, the score is the resampling's own granularity (100 points 1.5° apart,
        // aligned at different phases of the two paths: at most a quarter of that on
        // average) plus the noise.
        let s = dtw_per_point(&clean, &dense).unwrap();
        assert!(s < 0.3, "{s}");
        // Without thinning, most of the 100 points fall in the slow part, and the fast part
        // is scored on the spacing of the few left to it.
        let unthinned = dtw(
            &resample_by_arc(&clean, RESAMPLE_POINTS),
            &resample_by_arc(&dense, RESAMPLE_POINTS),
        )
        .unwrap()
            / RESAMPLE_POINTS as f64;
        assert!(unthinned > 2.0 * s, "{unthinned} vs {s}");
    }

    #[test]
    fn the_score_is_the_offset_of_a_parallel_path() {
        let a: Vec<_> = (0..50).map(|k| p(f64::from(k))).collect();
        let b: Vec<_> = a
            .iter()
            .map(|q| [q[0], 2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
            .collect();
        let s = dtw_per_point(&a, &b).unwrap();
        assert!((s - 2.0).abs() < 1e-9, "{s}");
        assert!(dtw_per_point(&a, &a).unwrap() < 1e-12);
    }
}
