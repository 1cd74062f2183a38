//! A piecewise-linear joint path timed with a quintic (minimum-jerk) speed profile.

use crate::kinematics::JointVector;

/// Peak of the quintic profile's speed relative to its mean speed.
const QUINTIC_PEAK: f64 = 1.875;

/// Joint references q_ref(t), qd_ref(t) along a path through joint waypoints.
#[derive(Debug, Clone)]
pub struct JointTrajectory {
    points: Vec<JointVector>,
    /// Cumulative path length (sum of per-segment largest joint changes) at each point.
    cumulative: Vec<f64>,
    duration: f64,
}

impl JointTrajectory {
    /// Times the path so that no joint exceeds `max_joint_speed` and the tool, whose path
    /// is `tool_length` long, does not exceed `tool_speed`. `points` must not be empty.
    pub fn new(
        points: Vec<JointVector>,
        max_joint_speed: f64,
        tool_length: f64,
        tool_speed: f64,
    ) -> Self {
        assert!(!points.is_empty(), "a trajectory needs at least one point");
        let mut cumulative = Vec::with_capacity(points.len());
        let mut length = 0.0;
        cumulative.push(0.0);
        for pair in points.windows(2) {
            length += (pair[1] - pair[0]).amax();
            cumulative.push(length);
        }
        let duration = QUINTIC_PEAK * (length / max_joint_speed).max(tool_length / tool_speed);
        Self {
            points,
            cumulative,
            duration,
        }
    }

    /// Planned duration (s).
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// The last point.
    pub fn goal(&self) -> &JointVector {
        self.points.last().expect("trajectories are never empty")
    }

    /// Reference position and velocity at time `t` (held at the goal after the end).
    pub fn sample(&self, t: f64) -> (JointVector, JointVector) {
        let length = *self.cumulative.last().expect("never empty");
        if t >= self.duration || length <= 0.0 {
            return (*self.goal(), JointVector::zeros());
        }
        let tau = (t / self.duration).max(0.0);
        let s = tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau));
        let s_dot = 30.0 * tau * tau * (1.0 - tau) * (1.0 - tau) / self.duration;
        let arc = s * length;
        let i = self
            .cumulative
            .partition_point(|&c| c <= arc)
            .clamp(1, self.points.len() - 1);
        let (a, b) = (&self.points[i - 1], &self.points[i]);
        let segment = self.cumulative[i] - self.cumulative[i - 1];
        if segment <= 0.0 {
            return (*b, JointVector::zeros());
        }
        let direction = (b - a) / segment;
        let q = a + direction * (arc - self.cumulative[i - 1]);
        (q, direction * (s_dot * length))
    }
}
