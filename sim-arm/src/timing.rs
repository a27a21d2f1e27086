//! Time laws of the tasks: a planned joint path (a polyline of legs) is blended at its corners
//! and moved along at a brisk, nearly constant speed, limited by the joints' speed limits, a
//! tangential and a normal acceleration bound, starting and ending at rest.

use crate::arm::{ArmModel, MAX_JOINTS};
use crate::trajectory::Slots;
use crate::trajectory::joint_distance;

/// Spacing of the nodes of a timed path along its joint-space arc length, degrees.
pub(crate) const NODE_SPACING_DEG: f64 = 0.25;

/// How briskly a path is moved along.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct TimeLaw {
    /// Cruise speed: cap on the Euclidean joint speed, degrees per second.
    pub(crate) cruise_deg_s: f64,
    /// Fraction of each joint's speed limit the motion may use.
    pub(crate) speed_margin: f64,
    /// Bound on the acceleration along the path, degrees per second squared.
    pub(crate) accel_deg_s2: f64,
    /// Bound on the normal ("centripetal") acceleration in joint space, °/s².
    pub(crate) normal_accel_deg_s2: f64,
    /// Half-length (joint-space arc length, degrees) of the blend that rounds each corner
    /// between legs; shortened where a leg is short.
    pub(crate) blend_deg: f64,
}

/// A joint path with its time law applied: nodes, their arc length, speed and time.
#[derive(Debug, Clone)]
pub(crate) struct TimedPath {
    nodes: Vec<Slots>,
    time: Vec<f64>,
}

impl TimedPath {
    /// Blends `nodes` at the `corners` (node indices where legs join), resamples the result
    /// at [`NODE_SPACING_DEG`] and computes the speed profile and the time of every node.
    pub(crate) fn new(arm: &ArmModel, nodes: &[Slots], corners: &[usize], law: &TimeLaw) -> Self {
        let blended = blend(nodes, corners, law.blend_deg);
        let nodes = resample(&blended, NODE_SPACING_DEG);
        let n = nodes.len();
        if n < 2 {
            return Self {
                time: vec![0.0; n],
                nodes,
            };
        }
        let seg: Vec<f64> = nodes
            .windows(2)
            .map(|w| joint_distance(&w[0], &w[1]))
            .collect();
        // Speed caps per node: cruise, joint speed limits (per adjacent chord) and curvature.
        let mut v = vec![law.cruise_deg_s; n];
        for (i, vi) in v.iter_mut().enumerate() {
            let mut cap = law.cruise_deg_s;
            for k in [i.wrapping_sub(1), i] {
                if k >= n - 1 || seg[k] <= 0.0 {
                    continue;
                }
                for (j, joint) in arm.joints().iter().enumerate() {
                    let dir = (nodes[k + 1][j] - nodes[k][j]).abs() / seg[k];
                    if dir > 1e-12 {
                        cap = cap.min(law.speed_margin * joint.max_speed_deg_s / dir);
                    }
                }
            }
            if i > 0 && i < n - 1 && seg[i - 1] > 0.0 && seg[i] > 0.0 {
                let kappa = turn_angle(&nodes[i - 1], &nodes[i], &nodes[i + 1])
                    / (0.5 * (seg[i - 1] + seg[i]));
                if kappa > 1e-12 {
                    cap = cap.min((law.normal_accel_deg_s2 / kappa).sqrt());
                }
            }
            *vi = cap;
        }
        v[0] = 0.0;
        v[n - 1] = 0.0;
        // Tangential acceleration: forward and backward passes.
        for i in 0..n - 1 {
            let reach = (v[i] * v[i] + 2.0 * law.accel_deg_s2 * seg[i]).sqrt();
            v[i + 1] = v[i + 1].min(reach);
        }
        for i in (0..n - 1).rev() {
            let reach = (v[i + 1] * v[i + 1] + 2.0 * law.accel_deg_s2 * seg[i]).sqrt();
            v[i] = v[i].min(reach);
        }
        let mut time = Vec::with_capacity(n);
        let mut t = 0.0;
        time.push(t);
        for i in 0..n - 1 {
            let mean = 0.5 * (v[i] + v[i + 1]);
            if mean > 0.0 {
                t += seg[i] / mean;
            }
            time.push(t);
        }
        Self { nodes, time }
    }

    /// The same nodes with their arc length as their "time": `joints_at(s)` is the point at
    /// arc length s (the relative variation's stroke profile times the path itself).
    pub(crate) fn by_arc(&self) -> Self {
        Self {
            time: arc_lengths(&self.nodes),
            nodes: self.nodes.clone(),
        }
    }

    /// Duration of the motion, seconds.
    pub(crate) fn duration_s(&self) -> f64 {
        self.time.last().copied().unwrap_or(0.0)
    }

    /// The joints at time `t` (clamped to the motion's start and end).
    pub(crate) fn joints_at(&self, t: f64) -> Slots {
        let n = self.nodes.len();
        if n == 0 {
            return [0.0; MAX_JOINTS];
        }
        if t <= 0.0 || n == 1 {
            return self.nodes[0];
        }
        let k = self.time.partition_point(|&x| x <= t);
        if k >= n {
            return self.nodes[n - 1];
        }
        let (t0, t1) = (self.time[k - 1], self.time[k]);
        let f = if t1 > t0 { (t - t0) / (t1 - t0) } else { 1.0 };
        let (a, b) = (&self.nodes[k - 1], &self.nodes[k]);
        std::array::from_fn(|j| a[j] + (b[j] - a[j]) * f)
    }

    /// The nodes of the blended path.
    pub(crate) fn nodes(&self) -> &[Slots] {
        &self.nodes
    }

    /// Mean speed of each interval between nodes, °/s.
    #[cfg(test)]
    pub(crate) fn interval_speeds(&self) -> Vec<f64> {
        self.nodes
            .windows(2)
            .zip(self.time.windows(2))
            .map(|(q, t)| joint_distance(&q[0], &q[1]) / (t[1] - t[0]))
            .collect()
    }

    /// Largest speed of the profile, °/s.
    #[cfg(test)]
    pub(crate) fn peak_speed(&self) -> f64 {
        self.interval_speeds().into_iter().fold(0.0, f64::max)
    }
}

/// Angle (radians) between the chords a→b and b→c.
fn turn_angle(a: &Slots, b: &Slots, c: &Slots) -> f64 {
    let u: Slots = std::array::from_fn(|j| b[j] - a[j]);
    let w: Slots = std::array::from_fn(|j| c[j] - b[j]);
    let dot: f64 = u.iter().zip(&w).map(|(x, y)| x * y).sum();
    let nu = u.iter().map(|x| x * x).sum::<f64>().sqrt();
    let nw = w.iter().map(|x| x * x).sum::<f64>().sqrt();
    if nu == 0.0 || nw == 0.0 {
        return 0.0;
    }
    (dot / (nu * nw)).clamp(-1.0, 1.0).acos()
}

/// Cumulative arc length of a polyline.
fn arc_lengths(nodes: &[Slots]) -> Vec<f64> {
    let mut s = Vec::with_capacity(nodes.len());
    let mut acc = 0.0;
    for (i, q) in nodes.iter().enumerate() {
        if i > 0 {
            acc += joint_distance(&nodes[i - 1], q);
        }
        s.push(acc);
    }
    s
}

/// The point at arc length `at` of a polyline with cumulative lengths `s`.
fn point_at(nodes: &[Slots], s: &[f64], at: f64) -> Slots {
    let n = nodes.len();
    let k = s.partition_point(|&x| x <= at);
    if k == 0 {
        return nodes[0];
    }
    if k >= n {
        return nodes[n - 1];
    }
    let (s0, s1) = (s[k - 1], s[k]);
    let f = if s1 > s0 { (at - s0) / (s1 - s0) } else { 0.0 };
    let (a, b) = (&nodes[k - 1], &nodes[k]);
    std::array::from_fn(|j| a[j] + (b[j] - a[j]) * f)
}

fn push_distinct(out: &mut Vec<Slots>, q: Slots) {
    if out.last().is_none_or(|p| joint_distance(p, &q) > 1e-9) {
        out.push(q);
    }
}

/// Rounds every corner with a quadratic Bézier from `b` before it to `b` after it (control
/// point: the corner), `b` = `blend` or less where the neighbouring legs are short.
fn blend(nodes: &[Slots], corners: &[usize], blend: f64) -> Vec<Slots> {
    if nodes.len() < 3 || corners.is_empty() || blend <= 0.0 {
        return nodes.to_vec();
    }
    let s = arc_lengths(nodes);
    let total = s[s.len() - 1];
    let corner_s: Vec<f64> = corners
        .iter()
        .filter(|&&c| c > 0 && c < nodes.len() - 1)
        .map(|&c| s[c])
        .collect();
    let mut out = Vec::with_capacity(nodes.len() + 64 * corner_s.len());
    let mut cursor = 0.0;
    let mut next_node = 0;
    for (j, &sc) in corner_s.iter().enumerate() {
        let before = if j == 0 { 0.0 } else { corner_s[j - 1] };
        let after = corner_s.get(j + 1).copied().unwrap_or(total);
        let b = blend.min(0.4 * (sc - before)).min(0.4 * (after - sc));
        if b <= 1e-6 {
            continue;
        }
        let (a_s, c_s) = (sc - b, sc + b);
        push_distinct(&mut out, point_at(nodes, &s, cursor));
        while next_node < nodes.len() && s[next_node] < a_s {
            if s[next_node] > cursor {
                push_distinct(&mut out, nodes[next_node]);
            }
            next_node += 1;
        }
        let a = point_at(nodes, &s, a_s);
        let p = point_at(nodes, &s, sc);
        let c = point_at(nodes, &s, c_s);
        let steps = ((2.0 * b / (0.5 * NODE_SPACING_DEG)).ceil() as usize).max(4);
        for k in 0..=steps {
            let u = k as f64 / steps as f64;
            let (w0, w1, w2) = ((1.0 - u) * (1.0 - u), 2.0 * u * (1.0 - u), u * u);
            push_distinct(
                &mut out,
                std::array::from_fn(|i| w0 * a[i] + w1 * p[i] + w2 * c[i]),
            );
        }
        cursor = c_s;
        while next_node < nodes.len() && s[next_node] <= cursor {
            next_node += 1;
        }
    }
    push_distinct(&mut out, point_at(nodes, &s, cursor));
    for (k, q) in nodes.iter().enumerate().skip(next_node) {
        if s[k] > cursor {
            push_distinct(&mut out, *q);
        }
    }
    out
}

/// The polyline resampled at equal arc-length steps of `h` (the last step may be shorter).
fn resample(nodes: &[Slots], h: f64) -> Vec<Slots> {
    if nodes.len() < 2 {
        return nodes.to_vec();
    }
    let s = arc_lengths(nodes);
    let total = s[s.len() - 1];
    let count = (total / h).floor() as usize;
    let mut out: Vec<Slots> = (0..=count)
        .map(|k| point_at(nodes, &s, k as f64 * h))
        .collect();
    if total - count as f64 * h > 1e-9 {
        out.push(nodes[nodes.len() - 1]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::six;

    fn law() -> TimeLaw {
        TimeLaw {
            cruise_deg_s: 60.0,
            speed_margin: 0.75,
            accel_deg_s2: 400.0,
            normal_accel_deg_s2: 1200.0,
            blend_deg: 8.0,
        }
    }

    fn line(from: [f64; 6], to: [f64; 6], n: usize) -> Vec<Slots> {
        let (from, to) = (six(from), six(to));
        (0..=n)
            .map(|k| {
                let f = k as f64 / n as f64;
                std::array::from_fn(|j| from[j] + (to[j] - from[j]) * f)
            })
            .collect()
    }

    #[test]
    fn straight_path_accelerates_cruises_and_stops() {
        let arm = ArmModel::pa10_6c();
        let a = [0.0, 10.0, 90.0, 0.0, 40.0, 0.0];
        let b = [0.0, 10.0, 120.0, 0.0, 100.0, 0.0];
        let p = TimedPath::new(&arm, &line(a, b, 10), &[], &law());
        // E1 and W1 at 60·(30, 60)/67 °/s, within 75 % of 114 °/s: the cruise speed binds.
        assert!((p.peak_speed() - 60.0).abs() < 1e-6, "{}", p.peak_speed());
        let len = joint_distance(&a, &b);
        // Ramps of v²/2a = 4.5° each take v/a = 0.15 s; the rest cruises.
        let expected = 2.0 * 0.15 + (len - 9.0) / 60.0;
        assert!(
            (p.duration_s() - expected).abs() < 0.01,
            "{}",
            p.duration_s()
        );
        assert_eq!(p.joints_at(0.0), six(a));
        let end = p.joints_at(p.duration_s() + 1.0);
        assert!(joint_distance(&end, &b) < 1e-9);
    }

    #[test]
    fn joint_speed_limits_bind() {
        let arm = ArmModel::pa10_6c();
        // S1 alone: 75 % of 57 °/s.
        let p = TimedPath::new(
            &arm,
            &line(
                [0.0, 10.0, 90.0, 0.0, 40.0, 0.0],
                [80.0, 10.0, 90.0, 0.0, 40.0, 0.0],
                8,
            ),
            &[],
            &law(),
        );
        assert!((p.peak_speed() - 0.75 * 57.0).abs() < 1e-6);
    }

    #[test]
    fn corners_are_blended_without_stopping() {
        let arm = ArmModel::pa10_6c();
        let a = [0.0, 10.0, 90.0, 0.0, 40.0, 0.0];
        let b = [0.0, 10.0, 130.0, 0.0, 40.0, 0.0];
        let c = [0.0, 10.0, 130.0, 0.0, 80.0, 0.0];
        let mut nodes = line(a, b, 10);
        nodes.extend(line(b, c, 10).into_iter().skip(1));
        let p = TimedPath::new(&arm, &nodes, &[10], &law());
        // The corner is cut: no node is at b, the closest is b/√2·(1/2)… away.
        let closest = p
            .nodes()
            .iter()
            .map(|q| joint_distance(q, &b))
            .fold(f64::INFINITY, f64::min);
        assert!(closest > 2.0, "{closest}");
        // Speed never drops to zero between the ends; a 90° blend of half-length 8 has
        // radius 8/√2, so v ≥ √(1200 · 5.66) ≈ 82 > cruise: no slowdown at all.
        let speeds = p.interval_speeds();
        let inner = &speeds[1..speeds.len() - 1];
        let min_mid = inner[inner.len() / 4..3 * inner.len() / 4]
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        assert!(min_mid > 59.0, "{min_mid}");
    }
}
