//! The search oracle: a privileged policy that tries candidate picks on copies of the
//! simulator and keeps the best. It is the ceiling of what the tool can do on a scene,
//! beside which the learned policy and the baselines are read.
//!
//! At each decision it tries, on a copy of the whole simulator state, every visible
//! parcel's faces in W_I with each of the episode's approaches: the front approach at
//! [`POINTS`] points of the front face (the pixels nearest the middles of its lower,
//! middle and upper thirds), the top approach at [`POINTS`] points of the top face (its
//! left, middle and right thirds), the normal approach at the middle of each of the two
//! faces and of all the parcel's visible pixels. It keeps the candidate whose
//! pick succeeds, then disturbs and drops the fewest other parcels, then earns the most
//! reward; ties go to the first tried. The lookahead is one pick: a pick costs about as
//! much as a decision of the real episode, and with ~100 candidates a second pick of
//! lookahead would cost ~100 times more, out of reach on a CPU.

use super::{Policy, ScriptedPolicy, aim_at_face, front_faces, top_faces};
use crate::config::{Approach, ScriptedConfig};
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

    /// The candidate actions of `observation` for the channels of `approaches`: by
    /// channel, then parcel id, then bottom to top (front) or left to right (top).
    pub fn candidates(&self, observation: &Observation, approaches: &[Approach]) -> Vec<Action> {
        let inside = |i: usize| observation.workspace_mask[i];
        let front = front_faces(observation, self.face_tolerance, inside);
        let top = top_faces(observation, self.face_tolerance, inside);
        let mut actions = Vec::new();
        let mut add = |channel: usize, aim: Action| {
            let action = Action::at(channel, aim.index());
            if !actions.contains(&action) {
                actions.push(action);
            }
        };
        for (channel, approach) in approaches.iter().enumerate() {
            match approach {
                Approach::Front => {
                    for face in front.values() {
                        // Bottom (largest row) to top.
                        let mut face = face.clone();
                        face.sort_by_key(|&i| std::cmp::Reverse(i / OBS_SIDE));
                        for third in face.chunks(face.len().div_ceil(POINTS).max(1)) {
                            add(channel, aim_at_face(third, 0.0));
                        }
                    }
                }
                Approach::Top => {
                    for face in top.values() {
                        // Left (smallest column) to right.
                        let mut face = face.clone();
                        face.sort_by_key(|&i| (i % OBS_SIDE, i / OBS_SIDE));
                        for third in face.chunks(face.len().div_ceil(POINTS).max(1)) {
                            add(channel, aim_at_face(third, 0.0));
                        }
                    }
                }
                Approach::Normal => {
                    for (id, face) in &front {
                        add(channel, aim_at_face(face, 0.0));
                        if let Some(top) = top.get(id) {
                            add(channel, aim_at_face(top, 0.0));
                        }
                        let all: Vec<usize> = (0..observation.segmentation.len())
                            .filter(|&i| observation.segmentation[i] == *id && inside(i))
                            .collect();
                        add(channel, aim_at_face(&all, 0.0));
                    }
                }
            }
        }
        actions
    }

    /// The best candidate pick in `env`'s running episode, tried on copies of it.
    pub fn choose(&mut self, env: &UnloadEnv, observation: &Observation) -> Action {
        let start = Instant::now();
        let mut best: Option<(Score, Action)> = None;
        for action in self.candidates(observation, &env.config().episode.approaches) {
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
