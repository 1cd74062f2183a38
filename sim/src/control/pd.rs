//! PD joint controller over unit-inertia joint dynamics.

use super::Reference;
use crate::config::ControllerConfig;
use crate::kinematics::{Chain, JointVector};

/// Joint positions and velocities of the arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointState {
    /// Joint angles (rad).
    pub q: JointVector,
    /// Joint rates (rad/s).
    pub qd: JointVector,
}

impl JointState {
    /// At rest at `q`.
    pub fn at_rest(q: JointVector) -> Self {
        Self {
            q,
            qd: JointVector::zeros(),
        }
    }
}

/// Tracks joint references: qdd = kp (q_ref - q) + kd (qd_ref - qd), clamped to the
/// actuators' acceleration, integrated semi-implicitly; joints stop at their limits.
#[derive(Debug, Clone)]
pub struct PdController {
    kp: f64,
    kd: f64,
    max_acceleration: f64,
}

impl PdController {
    /// A controller with the configured gains.
    pub fn new(config: &ControllerConfig) -> Self {
        Self {
            kp: config.kp,
            kd: config.kd,
            max_acceleration: config.max_acceleration,
        }
    }

    /// Advances `state` by `dt` towards the reference: its acceleration as feedforward plus
    /// the PD correction of the position and rate errors.
    pub fn step(&self, chain: &Chain, state: &mut JointState, reference: &Reference, dt: f64) {
        let acceleration = (reference.qdd
            + self.kp * (reference.q - state.q)
            + self.kd * (reference.qd - state.qd))
            .map(|a| a.clamp(-self.max_acceleration, self.max_acceleration));
        state.qd += acceleration * dt;
        let moved = state.q + state.qd * dt;
        state.q = chain.clamp(&moved);
        for i in 0..state.q.len() {
            if state.q[i] != moved[i] {
                state.qd[i] = 0.0;
            }
        }
    }
}
