//! Closed-loop following of a demonstration, and the error count of the evaluation: the
//! paper's (Table I: stuck or backwards) extended by jumps and skips (DESIGN §8).

use super::state::{MAX_JOINTS, State, joint_distance};

/// Limits of one closed-loop run, and what counts as a skip or a jump.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowOptions {
    /// Give up after this many predictions.
    pub max_steps: usize,
    /// Give up after this many consecutive errors (the arm is stuck or going backwards).
    pub patience: usize,
    /// The largest forward advance of one prediction, in demonstrated samples, that still
    /// counts as following: a prediction whose nearest demonstrated sample lies more than
    /// this many samples ahead of the current one has skipped part of the demonstration and
    /// is an error (a memory that jumps from the start to the goal has not followed the task).
    pub max_advance: u32,
    /// A prediction that moves the arm less than this (Euclidean over the joints, degrees)
    /// is never a skip, however far ahead along the demonstration it lands: it passed over
    /// nothing, the demonstration's path turned back near it. At a cusp (the apex of an N, the
    /// vertices of a zigzag) the two strokes meet, and an arm that turns a little before the
    /// demonstration's apex is nearest to its return stroke, a stretch of arc twice the
    /// distance to the apex ahead. 0: every advance beyond `max_advance` is a skip.
    pub min_skip_deg: f64,
    /// A prediction farther than this (Euclidean over the joints, degrees) from its query is
    /// a jump and an error, whether or not the predictor flagged it; `None`: only the
    /// predictor's own flag ([`Answer::jump`]) counts.
    pub max_jump_deg: Option<f64>,
    /// Judge "stuck" by progress along the demonstrated joint path (consecutive samples
    /// joined linearly, see [`path_progress`]) instead of by the index of the nearest
    /// sample: a prediction is stuck when it does not move forward along the path. For
    /// judging a run against a demonstration the memory did not learn (another take, at
    /// another speed): there a prediction that advances less than one of its samples is not
    /// stuck, though its nearest sample stays the same.
    pub progress_on_path: bool,
    /// The end counts as reached once the current state is nearest to a demonstrated sample
    /// within this much joint arc (degrees, along the demonstration) of its last sample. 0:
    /// the last sample itself. A dense recording ends with samples that differ by little
    /// more than sensor noise while the arm comes to rest; an arm at the goal can be nearest
    /// to any of them.
    pub end_arc_deg: f64,
    /// Match progress monotonically: the demonstrated sample a state is at is found on the
    /// earliest repetition, from the previous match on, of the path the arm is nearest to
    /// (see [`monotone_index`]) — not as the nearest sample of the whole demonstration.
    ///
    /// Why: a demonstration that recurs (task E repeats one stroke four times; a figure 8
    /// passes its centre twice) holds the same states at several indices. Matched globally,
    /// an arm that really traverses stroke 2 is nearest to stroke 1's samples (ties go to the
    /// earlier one; sensor noise decides otherwise) and is judged stuck or, on reaching a
    /// sample of stroke 3, a skip. Matched from its progress on, it is where it is along
    /// the demonstration. A real skip (e.g. onto the ending after one stroke) still lands
    /// far ahead, a step back lands on the previous match (stuck), and a leap back to an
    /// earlier part of the path lands there. Off: the paper's nearest sample (Table I).
    pub monotone: bool,
}

impl FollowOptions {
    /// The smallest skip limit: advancing by up to three samples in one prediction is
    /// following, however sparse the recording (at the paper's 6–10 Hz samples lie 6–10°
    /// apart).
    pub const DEFAULT_MAX_ADVANCE: u32 = 3;

    /// The stretch of demonstrated path, in degrees of joint arc, that one prediction may
    /// advance over before it counts as a skip: two and a half default radii (r = 10°). A
    /// prediction cannot sensibly land farther ahead than about the radius plus one step.
    /// [`FollowOptions::for_states`] turns it into a number of samples.
    pub const SKIP_ARC_DEG: f64 = 25.0;

    /// The end zone of [`Self::for_states`]: the last half degree of joint arc, where the
    /// arm comes to rest (a tenth of the paper-rate dead-band's smallest step is 0.2°, so at
    /// the paper's rate the zone holds the last sample alone).
    pub const END_ARC_DEG: f64 = 0.5;

    /// The paper's judgement: enough steps to traverse `demo_len` samples three times,
    /// patience 3, no skip limit (an advance of any length is following, as in Table I's
    /// error definition); jumps only as the predictor flags them. The evaluation of DESIGN §8
    /// uses [`Self::for_states`], which also counts skips.
    pub fn for_demo(demo_len: usize) -> Self {
        Self {
            max_steps: 3 * demo_len.max(1),
            patience: 3,
            max_advance: u32::MAX,
            min_skip_deg: 0.0,
            max_jump_deg: None,
            progress_on_path: false,
            end_arc_deg: 0.0,
            monotone: false,
        }
    }

    /// As [`Self::for_demo`], with progress matched monotonically ([`Self::monotone`]) and
    /// a skip limit scaled to the demonstration's density so
    /// that the same motion recorded at 10, 100 or 1000 Hz is judged alike: the number of
    /// samples that [`Self::SKIP_ARC_DEG`] of joint arc spans at the demonstration's median
    /// step, and never fewer than [`Self::DEFAULT_MAX_ADVANCE`].
    pub fn for_states(demo: &[State]) -> Self {
        let mut steps: Vec<f64> = demo
            .windows(2)
            .map(|w| joint_distance(&w[0].joints, &w[1].joints))
            .filter(|d| d.is_finite())
            .collect();
        steps.sort_by(f64::total_cmp);
        let median = steps.get(steps.len() / 2).copied().unwrap_or(0.0);
        let max_advance = if median > 0.0 {
            let n = (Self::SKIP_ARC_DEG / median).ceil();
            if n >= f64::from(u32::MAX) {
                u32::MAX
            } else {
                (n as u32).max(Self::DEFAULT_MAX_ADVANCE)
            }
        } else {
            Self::DEFAULT_MAX_ADVANCE
        };
        Self {
            max_advance,
            end_arc_deg: Self::END_ARC_DEG,
            monotone: true,
            ..Self::for_demo(demo.len())
        }
    }
}

/// What a predictor answered for one closed-loop step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Answer<P> {
    /// The state to move to (`None`: nothing to follow).
    pub state: Option<State>,
    /// The predictor flagged the answer as a jump (e.g. the engine's `Prediction::jump`:
    /// farther than the memory's `max_step`, whether it was clamped or not).
    pub jump: bool,
    /// The predictor's full answer, e.g. with diagnostics.
    pub extra: P,
}

/// One closed-loop step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowStep<P> {
    /// The joints the prediction was asked from.
    pub query: [f64; MAX_JOINTS],
    /// What the predictor answered (`None`: nothing to follow).
    pub predicted: Option<State>,
    /// The predictor's full answer, e.g. with diagnostics.
    pub answer: P,
    /// Index of the demonstrated sample nearest to the query.
    pub current_index: u32,
    /// Index of the demonstrated sample nearest to the prediction.
    pub predicted_index: Option<u32>,
    /// The paper's error: the prediction does not move forward along the demonstration.
    pub stuck: bool,
    /// The prediction advanced more than [`FollowOptions::max_advance`] samples.
    pub skip: bool,
    /// The predictor flagged a jump, or the prediction moved farther than
    /// [`FollowOptions::max_jump_deg`].
    pub jump: bool,
    /// Any of the three: the step counts as an error.
    pub error: bool,
}

/// The result of following a demonstration.
#[derive(Debug, Clone, PartialEq)]
pub struct FollowReport<P> {
    /// Every step, in order.
    pub steps: Vec<FollowStep<P>>,
    /// Steps that were errors (stuck or backwards, a skip, or a jump).
    pub errors: u32,
    /// Steps that were jumps.
    pub jumps: u32,
    /// Steps that were skips.
    pub skips: u32,
    /// Demonstrated samples passed over by the skips: `predicted − current − 1` summed over
    /// the skip steps (samples passed over within [`FollowOptions::max_advance`] count as
    /// followed).
    pub skipped: u32,
    /// Whether the run came to the demonstration's last sample at all.
    pub arrived: bool,
    /// Whether the run reached the demonstration's last sample without a jump and without a
    /// skip: the task was followed to its end.
    pub reached_end: bool,
}

/// The index of the demonstrated sample nearest (Euclidean over the joints) to `joints`;
/// ties go to the earlier sample.
pub fn nearest_index(demo: &[State], joints: &[f64; MAX_JOINTS]) -> Option<u32> {
    let mut best: Option<(f64, u32)> = None;
    for s in demo {
        let d = joint_distance(&s.joints, joints);
        if best.is_none_or(|(bd, _)| d < bd) {
            best = Some((d, s.index));
        }
    }
    best.map(|(_, i)| i)
}

/// The sample `joints` is at when progress is matched monotonically (see
/// [`FollowOptions::monotone`]). The demonstration is taken as a path (consecutive samples
/// joined linearly): the earliest segment from index `from` on whose distance from `joints`
/// is at most `tolerance` above the least such distance is where the arm is, and the answer
/// is that segment's sample nearer to `joints`. Segments rather than samples, because the
/// repetitions of a recurring path are sampled at different points of it (a recorder's
/// clock does not divide a stroke): an arm on stroke 1 between two of its samples can be
/// nearer to a sample of stroke 3 than to either. The chords of sparse samples still differ
/// between repetitions by a degree or so, so the tolerance is a fraction of a step, and of
/// the segments within it only the first stretch of consecutive ones counts (the
/// repetition the arm is on), where the nearest segment decides — an earlier segment merely
/// within the tolerance would make the match trail behind the arm.
///
/// An arm that left the path from `from` on — it is nearer, by more than the tolerance, to
/// the path before `from` — is matched on the whole path the same way: it went back (a
/// memory that jumps back to an earlier part of the task is judged there, not stuck at its
/// old progress until it returns). `None` when nothing qualifies (an empty demonstration,
/// or NaN joints).
pub fn monotone_index(
    demo: &[State],
    joints: &[f64; MAX_JOINTS],
    from: u32,
    tolerance: f64,
) -> Option<u32> {
    if let [only] = demo {
        return (!joint_distance(&only.joints, joints).is_nan()).then_some(only.index);
    }
    // (first sample's index, distance to the segment, the segment's nearer sample), in
    // path order.
    let segments: Vec<(u32, f64, u32)> = demo
        .windows(2)
        .map(|w| {
            let (a, b) = (&w[0].joints, &w[1].joints);
            let ab: [f64; MAX_JOINTS] = std::array::from_fn(|j| b[j] - a[j]);
            let len2: f64 = ab.iter().map(|x| x * x).sum();
            let f = if len2 > 0.0 {
                let t: f64 = (0..MAX_JOINTS)
                    .map(|j| (joints[j] - a[j]) * ab[j])
                    .sum::<f64>()
                    / len2;
                t.clamp(0.0, 1.0)
            } else {
                0.0
            };
            let p: [f64; MAX_JOINTS] = std::array::from_fn(|j| a[j] + ab[j] * f);
            let nearer = if joint_distance(a, joints) <= joint_distance(b, joints) {
                w[0].index
            } else {
                w[1].index
            };
            (w[0].index, joint_distance(&p, joints), nearer)
        })
        .collect();
    let least = |segs: &[(u32, f64, u32)]| {
        segs.iter()
            .map(|&(_, d, _)| d)
            .filter(|d| !d.is_nan())
            .fold(f64::INFINITY, f64::min)
    };
    let ahead = segments
        .iter()
        .position(|&(i, _, _)| i >= from)
        .map_or(&segments[segments.len()..], |k| &segments[k..]);
    let (on, least_on) = match (least(&segments), least(ahead)) {
        (all, fwd) if all + tolerance < fwd => (&segments[..], all),
        (_, fwd) => (ahead, fwd),
    };
    // The earliest stretch of consecutive segments within the tolerance is the repetition
    // the arm is on; within it, the nearest segment says where.
    let near = |d: f64| d <= least_on + tolerance;
    let first = on.iter().position(|&(_, d, _)| near(d))?;
    on[first..]
        .iter()
        .take_while(|&&(_, d, _)| near(d))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|&(_, _, i)| i)
}

/// The largest tolerance of [`monotone_index`] in a closed loop, degrees: about the largest
/// difference between the chords of two repetitions of task E's stroke at the paper's rate.
pub const MATCH_TOLERANCE_DEG: f64 = 2.0;

/// The tolerance of [`monotone_index`] in a closed loop: half the median distance between
/// consecutive samples (the chords of two repetitions differ by less), at most
/// [`MATCH_TOLERANCE_DEG`].
fn match_tolerance(demo: &[State]) -> f64 {
    let mut steps: Vec<f64> = demo
        .windows(2)
        .map(|w| joint_distance(&w[0].joints, &w[1].joints))
        .filter(|d| d.is_finite())
        .collect();
    steps.sort_by(f64::total_cmp);
    steps
        .get(steps.len() / 2)
        .map_or(0.0, |m| (m / 2.0).min(MATCH_TOLERANCE_DEG))
}

/// Where along the demonstrated joint path (consecutive samples joined linearly) the point
/// nearest to `joints` lies, as a fractional sample index: `i_k + f·(i_k+1 − i_k)` for the
/// point `f` of the way from sample k to k + 1. `None` for an empty demonstration.
pub fn path_progress(demo: &[State], joints: &[f64; MAX_JOINTS]) -> Option<f64> {
    let first = demo.first()?;
    let mut best = (
        joint_distance(&first.joints, joints),
        f64::from(first.index),
    );
    for w in demo.windows(2) {
        let (a, b) = (&w[0].joints, &w[1].joints);
        let ab: [f64; MAX_JOINTS] = std::array::from_fn(|j| b[j] - a[j]);
        let len2: f64 = ab.iter().map(|x| x * x).sum();
        let f = if len2 > 0.0 {
            let t: f64 = (0..MAX_JOINTS)
                .map(|j| (joints[j] - a[j]) * ab[j])
                .sum::<f64>()
                / len2;
            t.clamp(0.0, 1.0)
        } else {
            0.0
        };
        let p: [f64; MAX_JOINTS] = std::array::from_fn(|j| a[j] + ab[j] * f);
        let d = joint_distance(&p, joints);
        if d < best.0 {
            let (i0, i1) = (f64::from(w[0].index), f64::from(w[1].index));
            best = (d, i0 + (i1 - i0) * f);
        }
    }
    Some(best.1)
}

/// The smallest sample index from which on the rest of the demonstration is at most
/// `arc_deg` of joint arc long (the end zone; `None` for an empty demonstration).
fn end_zone(demo: &[State], arc_deg: f64) -> Option<u32> {
    let mut zone = demo.last()?.index;
    let mut arc = 0.0;
    for w in demo.windows(2).rev() {
        arc += joint_distance(&w[0].joints, &w[1].joints);
        // NaN joints (a sentinel) end the zone, as a longer arc does.
        if arc
            .partial_cmp(&arc_deg)
            .is_none_or(|o| o == std::cmp::Ordering::Greater)
        {
            break;
        }
        zone = w[0].index;
    }
    Some(zone)
}

/// Follows `demo` from `start` in closed loop with a predictor that flags no jumps itself;
/// see [`follow_answers`]. `predict` returns the state to move to and any extra answer to
/// keep.
pub fn follow<P, E>(
    demo: &[State],
    start: &[f64; MAX_JOINTS],
    options: FollowOptions,
    mut predict: impl FnMut(&[f64; MAX_JOINTS]) -> Result<(Option<State>, P), E>,
) -> Result<FollowReport<P>, E> {
    follow_answers(demo, start, options, |q| {
        predict(q).map(|(state, extra)| Answer {
            state,
            jump: false,
            extra,
        })
    })
}

/// Follows `demo` from `start` in closed loop: each prediction's joints become the next query.
///
/// A step is an error when it is stuck — the demonstrated sample nearest to the prediction
/// has an index ≤ that of the sample nearest to the current state (paper Table I, DESIGN §2;
/// or, with [`FollowOptions::progress_on_path`], the prediction is no farther along the
/// demonstrated path) — or a skip (it lands more than [`FollowOptions::max_advance`] samples ahead) or a jump
/// (flagged by the predictor, or farther than [`FollowOptions::max_jump_deg`]). The run ends
/// when the current state is nearest to the demonstration's last sample (or one within
/// [`FollowOptions::end_arc_deg`] of it), when the predictor
/// has nothing to answer, after `patience` consecutive errors, or after `max_steps`. The end
/// counts as reached only when no step was a jump or a skip.
pub fn follow_answers<P, E>(
    demo: &[State],
    start: &[f64; MAX_JOINTS],
    options: FollowOptions,
    mut predict: impl FnMut(&[f64; MAX_JOINTS]) -> Result<Answer<P>, E>,
) -> Result<FollowReport<P>, E> {
    let mut report = FollowReport {
        steps: Vec::new(),
        errors: 0,
        jumps: 0,
        skips: 0,
        skipped: 0,
        arrived: false,
        reached_end: false,
    };
    let Some(last) = demo.iter().map(|s| s.index).max() else {
        return Ok(report);
    };
    let end_zone = end_zone(demo, options.end_arc_deg).unwrap_or(last);
    let tolerance = match_tolerance(demo);
    let at = |joints: &[f64; MAX_JOINTS], progress: u32| {
        if options.monotone {
            monotone_index(demo, joints, progress, tolerance)
        } else {
            nearest_index(demo, joints)
        }
    };
    let mut query = *start;
    let mut progress = 0;
    let mut streak = 0;
    for _ in 0..options.max_steps {
        let current_index = at(&query, progress).unwrap_or(0);
        progress = current_index;
        if current_index >= end_zone {
            report.arrived = true;
            break;
        }
        let answer = predict(&query)?;
        let predicted = answer.state;
        let predicted_index = predicted.and_then(|s| at(&s.joints, current_index));
        let stuck = if options.progress_on_path {
            let now = path_progress(demo, &query);
            let next = predicted.and_then(|s| path_progress(demo, &s.joints));
            match (now, next) {
                (Some(a), Some(b)) => b <= a,
                _ => true,
            }
        } else {
            predicted_index.is_none_or(|p| p <= current_index)
        };
        let advance = predicted_index.map_or(0, |p| p.saturating_sub(current_index));
        let moved = predicted.map_or(0.0, |p| joint_distance(&p.joints, &query));
        let skip = advance > options.max_advance && moved >= options.min_skip_deg;
        let too_far = match (predicted, options.max_jump_deg) {
            (Some(p), Some(limit)) => joint_distance(&p.joints, &query) > limit,
            _ => false,
        };
        let jump = answer.jump || too_far;
        let error = stuck || skip || jump;
        report.steps.push(FollowStep {
            query,
            predicted,
            answer: answer.extra,
            current_index,
            predicted_index,
            stuck,
            skip,
            jump,
            error,
        });
        if skip {
            report.skips += 1;
            report.skipped = report.skipped.saturating_add(advance - 1);
        }
        if jump {
            report.jumps += 1;
        }
        let Some(next) = predicted else { break };
        if error {
            report.errors += 1;
            streak += 1;
            if streak >= options.patience {
                break;
            }
        } else {
            streak = 0;
        }
        query = next.joints;
    }
    if !report.arrived {
        report.arrived = at(&query, progress).is_some_and(|i| i >= end_zone);
    }
    report.reached_end = report.arrived && report.jumps == 0 && report.skips == 0;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::state::pad;

    /// A straight demonstration along j1, `n` samples `step` degrees apart.
    fn line(n: u32, step: f64) -> Vec<State> {
        (0..n)
            .map(|i| {
                let mut j = [0.0; MAX_JOINTS];
                j[0] = f64::from(i) * step;
                State::new(1, i, j, [0.0; 6])
            })
            .collect()
    }

    /// A predictor that moves `by` samples ahead of the query's nearest sample.
    fn ahead(demo: &[State], by: u32) -> impl FnMut(&[f64; MAX_JOINTS]) -> Result<Answer<()>, ()> {
        move |q| {
            let i = nearest_index(demo, q).unwrap_or(0);
            let last = demo.len() as u32 - 1;
            Ok(Answer {
                state: Some(demo[(i + by).min(last) as usize]),
                jump: false,
                extra: (),
            })
        }
    }

    /// A loop traversed twice, then a way out: samples 0..12 and 12..24 pass the same
    /// twelve points of a circle in j1–j2, 24..30 leave along j3.
    fn recurring() -> Vec<State> {
        (0..30u32)
            .map(|i| {
                let mut j = [0.0; MAX_JOINTS];
                if i < 24 {
                    let phi = std::f64::consts::TAU * f64::from(i % 12) / 12.0;
                    j[0] = 20.0 * phi.cos();
                    j[1] = 20.0 * phi.sin();
                } else {
                    j[0] = 20.0;
                    j[2] = 8.0 * f64::from(i - 23);
                }
                State::new(1, i, j, [0.0; 6])
            })
            .collect()
    }

    /// A predictor that walks the demonstration sample by sample, whatever it is asked.
    fn walker(
        demo: &[State],
        then: u32,
    ) -> impl FnMut(&[f64; MAX_JOINTS]) -> Result<Answer<()>, ()> {
        let mut next = 0usize;
        let order: Vec<State> = demo
            .iter()
            .take(12)
            .chain(demo.iter().skip(then as usize))
            .copied()
            .collect();
        move |_| {
            next = (next + 1).min(order.len() - 1);
            Ok(Answer {
                state: Some(order[next]),
                jump: false,
                extra: (),
            })
        }
    }

    #[test]
    fn a_recurring_path_traversed_in_full_is_followed_when_matched_monotonically() {
        let demo = recurring();
        let opts = FollowOptions::for_states(&demo);
        assert!(opts.monotone);
        let r = follow_answers(&demo, &demo[0].joints, opts, walker(&demo, 12)).unwrap();
        assert!(r.reached_end, "{:?}", r.steps);
        assert_eq!((r.errors, r.skips, r.skipped), (0, 0, 0));
        // Matched globally, the second lap is the first lap again: stuck.
        let global = FollowOptions {
            monotone: false,
            ..opts
        };
        let r = follow_answers(&demo, &demo[0].joints, global, walker(&demo, 12)).unwrap();
        assert!(!r.reached_end);
        assert!(r.errors >= 1);
    }

    #[test]
    fn leaving_a_recurring_path_a_lap_early_is_a_skip_when_matched_monotonically() {
        let demo = recurring();
        let opts = FollowOptions {
            max_advance: 3,
            ..FollowOptions::for_states(&demo)
        };
        // One lap, then straight to the way out: the second lap is skipped.
        let r = follow_answers(&demo, &demo[0].joints, opts, walker(&demo, 24)).unwrap();
        assert!(!r.reached_end);
        assert_eq!(r.skips, 1);
        assert_eq!(r.skipped, 24 - 11 - 1);
    }

    #[test]
    fn a_short_step_across_a_cusp_is_no_skip_with_min_skip_deg() {
        // Up j1 by 1° a sample to 10°, then back down along j2 = 0.5°: a cusp at sample 10.
        let demo: Vec<State> = (0..21u32)
            .map(|i| {
                let mut j = [0.0; MAX_JOINTS];
                if i <= 10 {
                    j[0] = f64::from(i);
                } else {
                    j[0] = f64::from(20 - i);
                    j[1] = 0.5;
                }
                State::new(1, i, j, [0.0; 6])
            })
            .collect();
        // Straight up to 7°, across to the return stroke, then down along it.
        let path: Vec<[f64; MAX_JOINTS]> = (0..=7)
            .map(|i| pad(&[f64::from(i), 0.0]))
            .chain((0..=7).rev().map(|i| pad(&[f64::from(i), 0.5])))
            .collect();
        let walk = |q: &[f64; MAX_JOINTS]| {
            let k = path
                .iter()
                .position(|p| p == q)
                .map_or(path.len() - 1, |k| k + 1);
            Ok::<_, ()>(Answer {
                state: path.get(k).map(|p| State::new(1, 0, *p, [0.0; 6])),
                jump: false,
                extra: (),
            })
        };
        let opts = FollowOptions {
            max_advance: 3,
            ..FollowOptions::for_states(&demo)
        };
        let strict = follow_answers(&demo, &demo[0].joints, opts, walk).unwrap();
        assert!(
            strict.skips >= 1,
            "onto the return stroke is 6 samples ahead"
        );
        // Every step of the walk is at most 1°: none passes over any of the take.
        let lenient = FollowOptions {
            min_skip_deg: 1.5,
            ..opts
        };
        let r = follow_answers(&demo, &demo[0].joints, lenient, walk).unwrap();
        assert_eq!(r.skips, 0);
        assert!(r.reached_end);
    }

    #[test]
    fn one_sample_per_step_reaches_the_end_without_errors() {
        let demo = line(20, 8.0);
        let r = follow_answers(
            &demo,
            &demo[0].joints,
            FollowOptions::for_states(&demo),
            ahead(&demo, 1),
        )
        .unwrap();
        assert!(r.reached_end && r.arrived);
        assert_eq!((r.errors, r.skips, r.skipped, r.jumps), (0, 0, 0, 0));
        assert_eq!(r.steps.len(), 19);
    }

    #[test]
    fn a_leap_to_the_goal_is_a_skip_and_not_the_end_reached() {
        let demo = line(20, 8.0);
        let r = follow_answers(
            &demo,
            &demo[0].joints,
            FollowOptions::for_states(&demo),
            ahead(&demo, 19),
        )
        .unwrap();
        assert!(r.arrived);
        assert!(!r.reached_end);
        assert_eq!((r.errors, r.skips, r.skipped), (1, 1, 18));
        assert!(r.steps[0].skip && r.steps[0].error && !r.steps[0].stuck);
    }

    #[test]
    fn advances_within_the_limit_are_following() {
        let demo = line(30, 8.0);
        let opts = FollowOptions::for_states(&demo);
        let r =
            follow_answers(&demo, &demo[0].joints, opts, ahead(&demo, opts.max_advance)).unwrap();
        assert!(r.reached_end);
        assert_eq!((r.errors, r.skipped), (0, 0));
    }

    #[test]
    fn a_flagged_jump_is_an_error_and_spoils_the_end() {
        let demo = line(10, 8.0);
        let mut inner = ahead(&demo, 1);
        let mut n = 0;
        let r = follow_answers(&demo, &demo[0].joints, FollowOptions::for_demo(10), |q| {
            n += 1;
            inner(q).map(|a| Answer { jump: n == 3, ..a })
        })
        .unwrap();
        assert!(r.arrived && !r.reached_end);
        assert_eq!((r.errors, r.jumps), (1, 1));
        assert!(r.steps[2].jump && !r.steps[2].stuck);
    }

    #[test]
    fn a_move_beyond_max_jump_deg_is_a_jump() {
        let demo = line(10, 8.0);
        let opts = FollowOptions {
            max_jump_deg: Some(10.0),
            ..FollowOptions::for_demo(10)
        };
        let r = follow_answers(&demo, &demo[0].joints, opts, ahead(&demo, 2)).unwrap();
        assert_eq!(r.jumps as usize, r.steps.len());
        assert!(!r.reached_end);
    }

    #[test]
    fn the_skip_limit_scales_with_the_recording_rate() {
        assert_eq!(FollowOptions::for_states(&line(50, 8.0)).max_advance, 4);
        assert_eq!(FollowOptions::for_states(&line(50, 12.0)).max_advance, 3);
        assert_eq!(FollowOptions::for_states(&line(500, 0.8)).max_advance, 32);
        assert_eq!(
            FollowOptions::for_states(&line(5000, 0.08)).max_advance,
            313
        );
        assert_eq!(FollowOptions::for_states(&line(1, 1.0)).max_advance, 3);
    }

    #[test]
    fn the_papers_judgement_has_no_skip_limit() {
        let demo = line(20, 8.0);
        let r = follow_answers(
            &demo,
            &demo[0].joints,
            FollowOptions::for_demo(20),
            ahead(&demo, 19),
        )
        .unwrap();
        assert!(r.reached_end);
        assert_eq!((r.errors, r.skips), (0, 0));
    }

    #[test]
    fn progress_on_the_path_counts_advances_shorter_than_a_sample() {
        let demo = line(10, 8.0);
        // A predictor that moves 3° along the line: a sample every 2–3 steps.
        let step = |q: &[f64; MAX_JOINTS]| {
            let mut next = *q;
            next[0] = (q[0] + 3.0).min(72.0);
            Ok::<_, ()>(Answer {
                state: Some(State::new(1, 0, next, [0.0; 6])),
                jump: false,
                extra: (),
            })
        };
        let by_index =
            follow_answers(&demo, &demo[0].joints, FollowOptions::for_demo(10), step).unwrap();
        assert!(by_index.errors > 0, "the nearest sample repeats");
        let opts = FollowOptions {
            progress_on_path: true,
            ..FollowOptions::for_demo(10)
        };
        let on_path = follow_answers(&demo, &demo[0].joints, opts, step).unwrap();
        assert_eq!(on_path.errors, 0);
        assert!(on_path.reached_end);
        assert_eq!(path_progress(&demo, &pad(&[12.0])), Some(1.5));
    }

    #[test]
    fn an_arm_at_rest_near_the_last_samples_has_arrived() {
        // Ten samples 8° apart, then three that settle within 0.1°: an arm stopping at the
        // second-to-last is at the goal.
        let mut demo = line(10, 8.0);
        for (k, d) in [72.05, 72.08, 72.1].into_iter().enumerate() {
            let mut j = [0.0; MAX_JOINTS];
            j[0] = d;
            demo.push(State::new(1, 10 + k as u32, j, [0.0; 6]));
        }
        let stop_short = |q: &[f64; MAX_JOINTS]| {
            let mut next = *q;
            next[0] = (q[0] + 8.0).min(72.08);
            Ok::<_, ()>(Answer {
                state: Some(State::new(1, 0, next, [0.0; 6])),
                jump: false,
                extra: (),
            })
        };
        let exact = follow_answers(
            &demo,
            &demo[0].joints,
            FollowOptions::for_demo(13),
            stop_short,
        )
        .unwrap();
        assert!(!exact.arrived, "the paper's end is the last sample");
        let zoned = follow_answers(
            &demo,
            &demo[0].joints,
            FollowOptions::for_states(&demo),
            stop_short,
        )
        .unwrap();
        assert!(zoned.arrived && zoned.reached_end);
        assert_eq!(zoned.errors, 0);
        assert_eq!(end_zone(&demo, 0.5), Some(9));
        assert_eq!(end_zone(&demo, 0.0), Some(12));
    }

    #[test]
    fn stalling_is_the_papers_error() {
        let demo = line(10, 8.0);
        let r = follow_answers(
            &demo,
            &demo[0].joints,
            FollowOptions::for_demo(10),
            ahead(&demo, 0),
        )
        .unwrap();
        assert_eq!(r.errors, 3);
        assert!(r.steps.iter().all(|s| s.stuck && !s.skip && !s.jump));
        assert!(!r.arrived && !r.reached_end);
    }
}
