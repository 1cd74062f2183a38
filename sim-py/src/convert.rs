//! Arguments from Python (scene, reward, seeds, actions) and results to Python (the
//! observation's planes, the info dict).

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyByteArray, PyDict};
use unload_sim::config::check_approaches;
use unload_sim::{
    Action, Approach, EnvConfig, EpisodeSummary, NUM_ACTIONS, Observation, PickAim, RewardKind,
    SceneFamily, StepInfo, seeds,
};

/// The keywords of a simulator that shape how its picks are taken.
#[derive(Debug, Clone, Copy)]
pub struct PickKeywords<'a> {
    /// The failed-face mask ([`EnvConfig::with_mask_failed`]).
    pub mask_failed: bool,
    /// The reach check: `reachable()` answers, and an aim is taken where it is reachable.
    pub reach_check: bool,
    /// The aim's name ([`PickAim`]).
    pub aim: &'a str,
}

/// The simulator's config for a scene family, a reward and the approaches (`None`: the
/// asset's defaults), with the failed-face mask, the reach check and the aim asked for,
/// or a `ValueError` that says what is wrong.
pub fn env_config(
    scene: &str,
    reward: Option<&str>,
    approaches: Option<Vec<String>>,
    picks: PickKeywords<'_>,
) -> PyResult<EnvConfig> {
    let value_error = |e: anyhow::Error| PyValueError::new_err(e.to_string());
    let family: SceneFamily = scene.parse().map_err(value_error)?;
    let aim: PickAim = picks.aim.parse().map_err(value_error)?;
    let mut config = EnvConfig::default()
        .with_scene(family)
        .with_mask_failed(picks.mask_failed)
        .with_reach_check(picks.reach_check)
        .with_aim(aim);
    if let Some(reward) = reward {
        let reward: RewardKind = reward
            .parse()
            .map_err(|e: anyhow::Error| PyValueError::new_err(e.to_string()))?;
        config = config.with_reward(reward);
    }
    if let Some(names) = approaches {
        let approaches = names
            .iter()
            .map(|name| name.parse::<Approach>())
            .collect::<anyhow::Result<Vec<_>>>()
            .and_then(|list| check_approaches("approaches", &list).map(|()| list))
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        config = config.with_approaches(approaches);
    }
    config.episode.validate().map_err(value_error)?;
    Ok(config)
}

/// The names of `approaches`.
pub fn approach_names(approaches: &[Approach]) -> Vec<&'static str> {
    approaches.iter().map(|a| a.name()).collect()
}

/// The action of a flat index channel * 4096 + v * 64 + u over `channels` approaches, or
/// a `ValueError` naming the valid range.
pub fn action(index: i64, channels: usize) -> PyResult<Action> {
    let all = channels * NUM_ACTIONS;
    match usize::try_from(index) {
        Ok(i) if i < all => Ok(Action::from_flat(i)),
        _ => Err(PyValueError::new_err(format!(
            "action {index} is outside Discrete({all}): an index approach * {NUM_ACTIONS} + \
             v * 64 + u in 0..={}",
            all - 1
        ))),
    }
}

/// A simulator error (a call out of order) as a `RuntimeError`.
pub fn runtime(error: anyhow::Error) -> PyErr {
    PyRuntimeError::new_err(format!("{error:#}"))
}

/// Which planes besides RGB and the W_I mask an observation carries.
#[derive(Debug, Clone, Copy)]
pub struct Planes {
    /// Metres along the optical axis, float32, 0 where the pixel sees nothing.
    pub depth: bool,
    /// World points (x, y, z), float32, 0 where the pixel sees nothing.
    pub points: bool,
}

/// Appends the planes of `observation` (with its `depth` plane) that `planes` asks for
/// to `buffers`, so that N observations make one batch.
pub fn push_planes(
    buffers: &mut PlaneBuffers,
    observation: &Observation,
    depth: &[f32],
    planes: Planes,
) {
    buffers.rgb.extend_from_slice(&observation.rgb);
    buffers
        .mask
        .extend(observation.workspace_mask.iter().map(|&m| u8::from(m)));
    // A pixel that sees nothing reads 0, as a depth camera's pixel without a return does.
    let seen = |v: f32| if v.is_finite() { v } else { 0.0 };
    if planes.depth {
        for &d in depth {
            buffers.depth.extend_from_slice(&seen(d).to_ne_bytes());
        }
    }
    if planes.points {
        for &v in &observation.xyz {
            buffers.points.extend_from_slice(&seen(v).to_ne_bytes());
        }
    }
}

/// The raw bytes of one or more observations' planes.
#[derive(Debug, Default)]
pub struct PlaneBuffers {
    rgb: Vec<u8>,
    mask: Vec<u8>,
    depth: Vec<u8>,
    points: Vec<u8>,
}

impl PlaneBuffers {
    /// The planes as a dict of bytearrays (native-endian float32 for depth and points).
    pub fn into_dict<'py>(self, py: Python<'py>, planes: Planes) -> PyResult<Bound<'py, PyDict>> {
        let dict = PyDict::new(py);
        dict.set_item("rgb", PyByteArray::new(py, &self.rgb))?;
        dict.set_item("mask", PyByteArray::new(py, &self.mask))?;
        if planes.depth {
            dict.set_item("depth", PyByteArray::new(py, &self.depth))?;
        }
        if planes.points {
            dict.set_item("points", PyByteArray::new(py, &self.points))?;
        }
        Ok(dict)
    }
}

/// The episode so far as the info dict: the summary's fields, plus the step's under
/// "step" when there was one.
pub fn info<'py>(
    py: Python<'py>,
    summary: &EpisodeSummary,
    step: Option<&StepInfo>,
) -> PyResult<Bound<'py, PyDict>> {
    let info = PyDict::new(py);
    info.set_item("seed", summary.seed)?;
    info.set_item("scene", summary.family.name())?;
    info.set_item("parcels", summary.parcels)?;
    info.set_item("steps", summary.steps)?;
    info.set_item("picks", summary.picks)?;
    info.set_item("pick_rate", summary.pick_rate)?;
    info.set_item("out_of_workspace", summary.out_of_workspace)?;
    info.set_item("out_of_workspace_rate", summary.out_of_workspace_rate)?;
    info.set_item("fallen", summary.fallen)?;
    info.set_item("disturbed", summary.disturbed)?;
    info.set_item("grasped_other", summary.grasped_other)?;
    info.set_item("arm_contacts", summary.arm_contacts)?;
    info.set_item("failures", summary.failures.clone())?;
    info.set_item("return", summary.episode_return)?;
    info.set_item("sim_seconds", summary.sim_seconds)?;
    if let Some(step) = step {
        let s = PyDict::new(py);
        s.set_item("t", step.t)?;
        s.set_item("action", step.action.flat())?;
        s.set_item("approach", step.approach.name())?;
        let seen = step.pick_point.iter().all(|v| v.is_finite());
        s.set_item("pick_point", seen.then_some(step.pick_point))?;
        s.set_item("in_workspace", step.in_workspace)?;
        s.set_item("success", step.success)?;
        s.set_item("failure", step.failure.clone())?;
        s.set_item("removed", step.removed)?;
        s.set_item("remaining", step.remaining)?;
        s.set_item("disturbed", step.disturbed)?;
        s.set_item("fallen_out", step.fallen_out)?;
        s.set_item("grasped_other", step.grasped_other)?;
        s.set_item("arm_contacts", step.arm_contacts)?;
        s.set_item("sim_seconds", step.sim_seconds)?;
        info.set_item("step", s)?;
    }
    Ok(info)
}

/// `held_out_seed(scene, i)`: the i-th held-out evaluation seed of a scene family, as
/// `unload eval` and `unload generalize` use them.
#[pyfunction]
pub fn held_out_seed(scene: &str, i: u64) -> PyResult<u64> {
    let family: SceneFamily = scene
        .parse()
        .map_err(|e: anyhow::Error| PyValueError::new_err(e.to_string()))?;
    Ok(seeds::held_out(family, i))
}

/// `training_seed(bits)`: the training seed made from any 64 bits (bit 63 cleared, so it
/// never meets a held-out seed).
#[pyfunction]
pub fn training_seed(bits: u64) -> u64 {
    seeds::training(bits)
}
