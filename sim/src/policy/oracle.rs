//! The search oracle: a privileged policy that tries candidate picks on copies of the
//! simulator and keeps the best. It is the ceiling of what the tool can do on a scene,
//! beside which the learned policy and the baselines are read.
//!
//! At each decision it tries, on a copy of the whole simulator state, [`POINTS`] points on
//! the visible front face of every parcel in view (the pixels nearest the middles of the
//! face's lower, middle and upper thirds) that lie in W_I. It keeps the candidate whose
//! pick succeeds, then disturbs and drops the fewest other parcels, then earns the most
//! reward; ties go to the first tried. The lookahead is one pick: a pick costs about as
//! much as a decision of the real episode, and with ~100 candidates a second pick of
//! lookahead would cost ~100 times more, out of reach on a CPU.

use super::{Policy, ScriptedPolicy, aim_at_face, front_faces};
use crate::config::ScriptedConfig;
use crate::env::{Action, OBS_SIDE, Observation, UnloadEnv};
use std::time::Instant;

/// Candidate points tried per visible face.
pub const POINTS: usize = 3;

/// What the oracle has spent so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct OracleCost {
    /// Decisions taken.
    pub decisions: usize,
    /// Candidate picks simulated.
    pub tried: usize,
    /// Wall-clock seconds spent searching.
    pub seconds: f64,
}

/// The search oracle (privileged: it copies the simulator).
#[derive(Debug, Clone)]
pub struct SearchOracle {
    /// Used where no simulator state is at hand ([`Policy::act`]) or no candidate lies
    /// in W_I.
    fallback: ScriptedPolicy,
    face_tolerance: f32,
    cost: OracleCost,
}

/// How good one tried pick was: compared field by field, larger is better.
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd)]
struct Score {
    success: bool,
    kept: i64,
    reward: f32,
}

impl SearchOracle {
    /// The oracle; `scripted` gives its face tolerance and its fallback.
    pub fn new(scripted: ScriptedConfig) -> Self {
        Self {
            face_tolerance: scripted.face_tolerance,
            fallback: ScriptedPolicy::new(scripted),
            cost: OracleCost::default(),
        }
    }

    /// What the search has cost so far.
    pub fn cost(&self) -> OracleCost {
        self.cost
    }

    /// The candidate actions of `observation`, ordered by parcel id, then bottom to top.
    pub fn candidates(&self, observation: &Observation) -> Vec<Action> {
        let faces = front_faces(observation, self.face_tolerance, |i| {
            observation.workspace_mask[i]
        });
        let mut actions = Vec::new();
        for mut face in faces.into_values() {
            // Bottom (largest row) to top.
            face.sort_by_key(|&i| std::cmp::Reverse(i / OBS_SIDE));
            for third in face.chunks(face.len().div_ceil(POINTS).max(1)) {
                let action = aim_at_face(third, 0.0);
                if !actions.contains(&action) {
                    actions.push(action);
                }
            }
        }
        actions
    }

    /// The best candidate pick in `env`'s running episode, tried on copies of it.
    pub fn choose(&mut self, env: &UnloadEnv, observation: &Observation) -> Action {
        let start = Instant::now();
        let mut best: Option<(Score, Action)> = None;
        for action in self.candidates(observation) {
            let mut copy = env.clone();
            let Ok(result) = copy.step(action) else {
                continue;
            };
            self.cost.tried += 1;
            let info = &result.info;
            let score = Score {
                success: info.success,
                kept: -((info.disturbed + info.fallen_out) as i64),
                reward: result.reward,
            };
            if best.is_none_or(|(b, _)| score > b) {
                best = Some((score, action));
            }
        }
        self.cost.decisions += 1;
        self.cost.seconds += start.elapsed().as_secs_f64();
        best.map_or_else(|| self.fallback.act(observation), |(_, action)| action)
    }
}

impl Policy for SearchOracle {
    /// Without the simulator state the oracle cannot search: it plays the scripted
    /// policy.
    fn act(&mut self, observation: &Observation) -> Action {
        self.fallback.act(observation)
    }

    fn act_in(&mut self, env: &UnloadEnv, observation: &Observation) -> Action {
        self.choose(env, observation)
    }
}
