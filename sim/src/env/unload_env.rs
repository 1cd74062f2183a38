//! [`UnloadEnv`]: reset / step over the physics scene, the arm and the camera.

use super::faces;
use super::reach_check::Aim;
use super::{
    Action, EpisodeSummary, NUM_ACTIONS, OBS_SIDE, Observation, ReachCheck, SealAim, StepInfo,
    StepResult, StepTimings, Workspace,
};
use crate::camera::{Camera, Frame, SceneBox};
use crate::config::{Approach, EnvConfig, PickAim};
use crate::physics::{Grip, PhysicsScene, SceneLayout};
use crate::planner::{Contact, PickAxis, PickFailure, PickOutcome, Robot};
use anyhow::{Result, bail, ensure};
use nalgebra::Point3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rapier3d::math::Vector;
use std::time::Instant;

/// The largest share of a generated scene's cartons that may leave W_I while it settles.
pub const MAX_SETTLE_LOSS: f32 = 0.1;
/// How often a scene is drawn before the one that lost the fewest is kept.
pub const GENERATOR_ATTEMPTS: u64 = 8;

/// The robotic unloading task as an episodic environment. The same config, seed and
/// actions give bit-identical observations, rewards and metrics.
#[derive(Clone)]
pub struct UnloadEnv {
    config: EnvConfig,
    camera: Camera,
    pub(super) robot: Robot,
    pub(super) workspace: Workspace,
    pub(super) scene: Option<PhysicsScene>,
    frame: Option<Frame>,
    pub(super) observation: Option<Observation>,
    t: usize,
    done: bool,
    summary: EpisodeSummary,
    timings: StepTimings,
    /// The last step's approach, where its tool pressed on a parcel and the cups that
    /// sealed.
    contact: Option<(Approach, Contact)>,
    /// Per pixel on a face where a pick failed since the last success, the point it saw
    /// then ([`crate::config::EpisodeConfig::mask_failed`]).
    failed: Vec<Option<[f32; 3]>>,
}

impl UnloadEnv {
    /// Builds the environment; call [`Self::reset`] before stepping.
    pub fn new(config: EnvConfig) -> Result<Self> {
        config.validate()?;
        let robot = Robot::new(&config.robot, &config.scene)?;
        Ok(Self {
            camera: Camera::new(&config.camera),
            workspace: Workspace::new(&config.episode.workspace),
            robot,
            config,
            scene: None,
            frame: None,
            observation: None,
            t: 0,
            done: false,
            summary: EpisodeSummary::default(),
            timings: StepTimings::default(),
            contact: None,
            failed: vec![None; NUM_ACTIONS],
        })
    }

    /// Starts an episode: a fresh scene of the configured family from this seed, settled
    /// (parcels that came to rest outside W_I removed), the arm at the out-of-camera
    /// waypoint. The episode's horizon T is the number of parcels left.
    ///
    /// A generated scene that loses more than [`MAX_SETTLE_LOSS`] of its cartons while
    /// settling is drawn again, from the next ChaCha stream of the same seed (at most
    /// [`GENERATOR_ATTEMPTS`] draws; then the draw that lost the smallest share), so the episode
    /// still comes from the seed alone.
    pub fn reset(&mut self, seed: u64) -> Observation {
        self.robot.reset();
        self.contact = None;
        self.failed.fill(None);
        let start = Instant::now();
        let mut best: Option<(PhysicsScene, SceneLayout, usize, f32)> = None;
        let mut retries = 0;
        for attempt in 0..GENERATOR_ATTEMPTS {
            retries = attempt as usize;
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(attempt);
            let (scene, layout, lost) = self.settled_scene(&mut rng);
            let share = super::types::settle_loss_share(lost, layout.parcels.len());
            let stands = share <= MAX_SETTLE_LOSS;
            if best.as_ref().is_none_or(|(_, _, _, least)| share < *least) {
                best = Some((scene, layout, lost, share));
            }
            if stands {
                break;
            }
        }
        self.timings.physics += start.elapsed();
        let (scene, layout, lost, _) = best.expect("at least one attempt");
        let parcels = scene.parcels().len();
        self.scene = Some(scene);
        self.t = 0;
        self.done = parcels == 0;
        self.summary = EpisodeSummary {
            seed,
            family: layout.family,
            parcels,
            generated: layout.parcels.len(),
            settle_lost: lost,
            generator_retries: retries,
            ..EpisodeSummary::default()
        };
        self.render()
    }

    /// One draw of the configured family from `rng`, settled, with the parcels that came
    /// to rest outside W_I removed (their number the third value).
    fn settled_scene(&self, rng: &mut ChaCha8Rng) -> (PhysicsScene, SceneLayout, usize) {
        let layout = SceneLayout::generate(&self.config.scene, rng);
        let base = &self.config.robot.base;
        let mut scene = PhysicsScene::new(
            &self.config.scene,
            &layout,
            self.robot.geometry(),
            Grip::new(&self.config.robot.tool, layout.family),
            (base.radius, base.height),
            &self.robot.poses(),
        );
        scene.settle();
        let lost = remove_outside(&mut scene, &self.workspace);
        (scene, layout, lost)
    }

    /// Takes one decision; an error (not a panic) for a pixel outside the image, a step
    /// after the episode ended or before the first reset.
    pub fn step(&mut self, action: Action) -> Result<StepResult> {
        ensure!(
            action.is_valid(),
            "action ({}, {}) is outside the {OBS_SIDE} x {OBS_SIDE} image: u and v must be 0..{}",
            action.u,
            action.v,
            OBS_SIDE - 1
        );
        let approaches = &self.config.episode.approaches;
        let Some(&approach) = approaches.get(usize::from(action.channel)) else {
            bail!(
                "action channel {} is outside the episode's {} approaches {approaches:?}: the \
                 channel must be 0..{}",
                action.channel,
                approaches.len(),
                approaches.len() - 1
            );
        };
        if self.done {
            bail!("the episode has ended: call reset before stepping again");
        }
        let (Some(scene), Some(observation)) = (self.scene.as_mut(), self.observation.as_ref())
        else {
            bail!("no episode is running: call reset before the first step");
        };
        let pick_point = observation.point(action);
        let in_workspace = self.workspace.contains(pick_point);
        let before: Vec<(u32, Vector)> = scene
            .parcels()
            .iter()
            .map(|p| (p.id, scene.pose(p).translation))
            .collect();

        let mut failure = None;
        let mut failure_kind = None;
        let mut placed = None;
        let (mut grasped_other, mut arm_contacts, mut arm_below_floor) = (false, 0, 0.0);
        let mut exempt = Vec::new();
        let start = Instant::now();
        self.contact = None;
        if in_workspace {
            let [x, y, z] = pick_point.map(f64::from);
            let p = Point3::new(x, y, z);
            let outcome = match pick_axis(
                &self.config,
                self.camera.position().into(),
                observation,
                action,
                approach,
            ) {
                Some(axis) => self.robot.pick(scene, p, &axis),
                None => PickOutcome::not_tried(PickFailure::NoNormal),
            };
            placed = outcome.placed;
            failure_kind = outcome.failure.as_ref().map(PickFailure::kind);
            failure = outcome.failure.map(|f| f.to_string());
            grasped_other = outcome.grasped.is_some() && outcome.grasped != outcome.under;
            arm_contacts = outcome.log.touched.len();
            arm_below_floor = outcome.log.below_floor as f32;
            exempt.extend(placed);
            self.contact = outcome.contact.map(|c| (approach, c));
        } else {
            self.summary.out_of_workspace += 1;
        }
        if placed.is_none() {
            exempt.extend(remove_top(scene, self.config.episode.top_tolerance));
        }
        let settle_steps = scene.settle();
        let sim_seconds =
            (self.robot.take_clock() + settle_steps as f64 * f64::from(scene.dt())) as f32;
        let threshold = self.config.episode.disturbed_distance;
        let disturbed = before
            .iter()
            .filter(|(id, _)| !exempt.contains(id))
            .filter(|(id, c)| {
                scene
                    .center(*id)
                    .is_some_and(|now| now.distance(*c) > threshold)
            })
            .count();
        let fallen_out = remove_outside(scene, &self.workspace);
        let ik = self.robot.take_ik_time();
        self.timings.ik += ik;
        self.timings.physics += start.elapsed().saturating_sub(ik);
        let success = placed.is_some();
        let removed = before.len() - scene.parcels().len();
        let remaining = scene.parcels().len();
        let z_parcel = before
            .iter()
            .find(|(id, _)| Some(*id) == placed)
            .map_or(0.0, |(_, centre)| centre.z);
        let reward = self.config.episode.reward(success, pick_point[2], z_parcel);
        let info = StepInfo {
            t: self.t,
            action,
            approach,
            pick_point,
            in_workspace,
            success,
            reward,
            removed,
            remaining,
            disturbed,
            fallen_out,
            failure,
            grasped_other,
            arm_contacts,
            arm_below_floor,
            sim_seconds,
        };
        self.t += removed;
        let s = &mut self.summary;
        self.done = remaining == 0 || self.t >= s.parcels;
        s.steps += 1;
        s.sim_seconds += sim_seconds;
        s.picks += usize::from(success);
        s.fallen += fallen_out;
        s.disturbed += disturbed;
        s.grasped_other += usize::from(grasped_other);
        s.arm_contacts += arm_contacts;
        s.arm_below_floor = s.arm_below_floor.max(arm_below_floor);
        if let Some(kind) = failure_kind {
            *s.failures.entry(kind).or_default() += 1;
        }
        s.episode_return += reward;
        let parcels = s.parcels.max(1) as f32;
        s.pick_rate = s.picks as f32 / parcels;
        s.out_of_workspace_rate = s.out_of_workspace as f32 / parcels;
        self.timings.decisions += 1;
        self.remember_failure(action, success, in_workspace);
        let observation = self.render();
        Ok(StepResult {
            observation,
            reward,
            done: self.done,
            info,
        })
    }

    /// Metrics of the current episode.
    pub fn summary(&self) -> &EpisodeSummary {
        &self.summary
    }

    /// Whether the current episode has ended.
    pub fn is_done(&self) -> bool {
        self.done
    }

    /// The time step t (parcels removed so far).
    pub fn t(&self) -> usize {
        self.t
    }

    /// The latest observation's full rendered frame (64 x 64, with depth).
    pub fn frame(&self) -> Option<&Frame> {
        self.frame.as_ref()
    }

    /// Renders the current scene as the full 720 x 1280 picture.
    pub fn render_full(&self) -> Option<Frame> {
        self.scene
            .as_ref()
            .map(|s| self.camera.render_full(&s.scene_boxes()))
    }

    /// The last step's approach, where its tool pressed on a parcel and which cups
    /// sealed (None: the pick touched no parcel, or no step since the reset).
    pub fn last_contact(&self) -> Option<(Approach, &Contact)> {
        self.contact.as_ref().map(|(a, c)| (*a, c))
    }

    /// A check of actions against the arm's reach in this environment's episodes
    /// ([`ReachCheck`]).
    pub fn reach_check(&self) -> ReachCheck {
        ReachCheck::new(
            self.config.clone(),
            self.camera.position().into(),
            self.workspace,
            self.robot.clone(),
            match self.config.episode.aim {
                PickAim::None => None,
                PickAim::Seal => Some(Aim::Seal(Box::new(self.seal_aim()))),
                PickAim::FaceCentre => Some(Aim::FaceCentre),
            },
        )
    }

    /// The seal estimate and aim of this environment's pad and camera ([`SealAim`]).
    pub fn seal_aim(&self) -> SealAim {
        let grip = Grip::new(&self.config.robot.tool, self.config.scene.family);
        SealAim::new(self.config.clone(), self.camera.clone(), grip.pad())
    }

    /// The pixels a policy picks among in `observation`, one bool per pixel (on every
    /// channel): its W_I mask, or with `mask_centres` on the centre of each face it
    /// shows ([`faces::face_centres`]).
    pub fn pick_mask(&self, observation: &Observation) -> Vec<bool> {
        if self.config.episode.mask_centres {
            faces::face_centres(observation)
        } else {
            observation.workspace_mask.clone()
        }
    }

    /// The config the environment was built from.
    pub fn config(&self) -> &EnvConfig {
        &self.config
    }

    /// Wall-clock profile accumulated since the environment was built.
    pub fn timings(&self) -> StepTimings {
        self.timings
    }

    /// The camera.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// The physics scene of the running episode.
    pub fn scene(&self) -> Option<&PhysicsScene> {
        self.scene.as_ref()
    }

    /// Moves parcel `id` to `center` (for scenarios and tests), lets the scene settle and
    /// renders a new observation. Fails if the parcel is not in the scene.
    pub fn place_parcel(&mut self, id: u32, center: [f32; 3]) -> Result<Observation> {
        let Some(scene) = self.scene.as_mut() else {
            bail!("no episode is running: call reset first");
        };
        ensure!(
            scene.place(id, Vector::from(center)),
            "parcel {id} is not in the scene"
        );
        scene.settle();
        Ok(self.render())
    }

    /// Renders the observation of the current scene and keeps it for the next step.
    /// Forgets the failed faces after a success; with `mask_failed` on, remembers the face
    /// of a pick tried in W_I that failed (from the observation it was chosen in).
    fn remember_failure(&mut self, action: Action, success: bool, tried: bool) {
        if success {
            self.failed.fill(None);
            return;
        }
        let Some(observation) = self.observation.as_ref() else {
            return;
        };
        if self.config.episode.mask_failed && tried {
            for i in faces::failed_pixels(observation, action.index()) {
                self.failed[i] = Some(faces::point(observation, i));
            }
        }
    }

    fn render(&mut self) -> Observation {
        let start = Instant::now();
        let boxes: Vec<SceneBox> = self
            .scene
            .as_ref()
            .map(PhysicsScene::scene_boxes)
            .unwrap_or_default();
        let frame = self.camera.render_observation(&boxes);
        let workspace = self.workspace;
        let mut observation = Observation::from_frame(&frame, |p| workspace.contains(p));
        if self.failed.iter().any(Option::is_some) {
            let kept: Vec<bool> = (0..NUM_ACTIONS)
                .map(|i| {
                    let now = faces::point(&observation, i);
                    observation.workspace_mask[i]
                        && !self.failed[i].is_some_and(|then| faces::still_sees(then, now))
                })
                .collect();
            if kept.contains(&true) {
                observation.workspace_mask = kept;
            }
        }
        self.timings.render += start.elapsed();
        self.frame = Some(frame);
        self.observation = Some(observation.clone());
        observation
    }
}

/// How the pick of `action` comes in with `approach`; `None` for the normal approach
/// where the observation gives no surface normal.
pub(super) fn pick_axis(
    config: &EnvConfig,
    viewer: [f32; 3],
    observation: &Observation,
    action: Action,
    approach: Approach,
) -> Option<PickAxis> {
    Some(match approach {
        Approach::Front => PickAxis::front(&config.robot.planner),
        Approach::Top => PickAxis::top(),
        Approach::Normal => {
            let normal = observation.surface_normal(action.index(), viewer)?;
            PickAxis::along(-normal.map(f64::from))
        }
    })
}

/// Removes the parcels whose boxes lie entirely outside W_I; returns how many.
fn remove_outside(scene: &mut PhysicsScene, workspace: &Workspace) -> usize {
    let gone: Vec<u32> = scene
        .parcels()
        .iter()
        .filter(|p| workspace.excludes(&scene.aabb(p)))
        .map(|p| p.id)
        .collect();
    for &id in &gone {
        scene.remove(id);
    }
    gone.len()
}

/// Removes the top parcel (the last created among those within `tolerance` of the
/// highest centre) and returns its id.
fn remove_top(scene: &mut PhysicsScene, tolerance: f32) -> Option<u32> {
    let heights: Vec<(u32, f32)> = scene
        .parcels()
        .iter()
        .map(|p| (p.id, scene.pose(p).translation.z))
        .collect();
    let highest = heights
        .iter()
        .map(|h| h.1)
        .fold(f32::NEG_INFINITY, f32::max);
    let top = heights
        .iter()
        .filter(|h| h.1 >= highest - tolerance)
        .map(|h| h.0)
        .max()?;
    scene.remove(top);
    Some(top)
}
