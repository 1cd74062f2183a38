//! A piecewise-linear joint path timed with a quintic (minimum-jerk) speed profile.

use crate::kinematics::JointVector;

/// Peak of the quintic profile's speed relative to its mean speed.
const QUINTIC_PEAK: f64 = 1.875;

/// Peak of the quintic profile's acceleration: 10 / sqrt(3) times length / duration^2.
const QUINTIC_PEAK_ACCELERATION: f64 = 5.773_502_691_896_258;

/// The reference of the joint controller at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference {
    /// Joint angles (rad).
    pub q: JointVector,
    /// Joint rates (rad/s).
    pub qd: JointVector,
    /// Joint accelerations (rad/s^2): the controller's feedforward.
    pub qdd: JointVector,
}

/// Joint references q_ref(t), qd_ref(t), qdd_ref(t) along a path through joint waypoints.
#[derive(Debug, Clone)]
pub struct JointTrajectory {
    points: Vec<JointVector>,
    /// Cumulative path length (sum of per-segment largest joint changes) at each point.
    cumulative: Vec<f64>,
    duration: f64,
}

impl JointTrajectory {
    /// Times the path so that no joint exceeds `max_joint_speed` or `max_joint_acceleration`
    /// and the tool, whose path is `tool_length` long, does not exceed `tool_speed`.
    /// `points` must not be empty.
    pub fn new(
        points: Vec<JointVector>,
        max_joint_speed: f64,
        max_joint_acceleration: f64,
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
        let duration = (QUINTIC_PEAK * (length / max_joint_speed).max(tool_length / tool_speed))
            .max((QUINTIC_PEAK_ACCELERATION * length / max_joint_acceleration).sqrt());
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

    /// The reference at time `t` (held at the goal after the end).
    pub fn sample(&self, t: f64) -> Reference {
        let length = *self.cumulative.last().expect("never empty");
        let rest = |q: JointVector| Reference {
            q,
            qd: JointVector::zeros(),
            qdd: JointVector::zeros(),
        };
        if t >= self.duration || length <= 0.0 {
            return rest(*self.goal());
        }
        let d = self.duration;
        let tau = (t / d).max(0.0);
        let s = tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau));
        let s_dot = 30.0 * tau * tau * (1.0 - tau) * (1.0 - tau) / d;
        let s_ddot = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / (d * d);
        let arc = s * length;
        let i = self
            .cumulative
            .partition_point(|&c| c <= arc)
            .clamp(1, self.points.len() - 1);
        let (a, b) = (&self.points[i - 1], &self.points[i]);
        let segment = self.cumulative[i] - self.cumulative[i - 1];
        if segment <= 0.0 {
            return rest(*b);
        }
        let direction = (b - a) / segment;
        Reference {
            q: a + direction * (arc - self.cumulative[i - 1]),
            qd: direction * (s_dot * length),
            qdd: direction * (s_ddot * length),
        }
    }
}
