//! [`Simulator`]: one unloading environment, driven from Python.

use crate::aim::Reach;
use crate::convert::{self, PickKeywords, PlaneBuffers, Planes};
use crate::worker;
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::{PyByteArray, PyDict};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use unload_sim::{EnvConfig, Observation, UnloadEnv};

/// One simulator: `reset(seed)` and `step(action)` as [`UnloadEnv`] defines them, with
/// the GIL released while the physics runs.
#[pyclass(module = "unload_gym._core")]
pub struct Simulator {
    env: UnloadEnv,
    observation: Option<Observation>,
    planes: Planes,
    reach: Reach,
}

impl Simulator {
    /// The observation the next decision is taken in.
    pub fn observation(&self) -> PyResult<&Observation> {
        self.observation
            .as_ref()
            .ok_or_else(|| PyRuntimeError::new_err("no episode is running: call reset() first"))
    }

    /// The config the simulator was built from.
    pub fn config(&self) -> &EnvConfig {
        self.env.config()
    }

    fn planes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let mut buffers = PlaneBuffers::default();
        let frame = self
            .env
            .frame()
            .expect("an observation comes with its frame");
        convert::push_planes(&mut buffers, self.observation()?, &frame.depth, self.planes);
        buffers.into_dict(py, self.planes)
    }
}

#[pymethods]
impl Simulator {
    /// A simulator of scene family `scene` ("paper", "mixed", "messy", "blend") with
    /// reward `reward` ("binary", "vertical", "parcel_centre"; None: the asset's
    /// `episode.toml`) and the approaches `approaches` (names, one channel each; None:
    /// the asset's), whose observations also carry depth and world points when asked,
    /// whose mask leaves out the faces of failed picks with `mask_failed`, which answers
    /// `reachable()` with `reach_check`, and which takes each action's `aim` ("none",
    /// "seal", "face_centre"; not "none" needs `reach_check`) where the arm reaches it.
    #[new]
    #[pyo3(signature = (scene = "paper", reward = None, depth = false, points = false, approaches = None, mask_failed = false, reach_check = false, aim = "none"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        scene: &str,
        reward: Option<&str>,
        depth: bool,
        points: bool,
        approaches: Option<Vec<String>>,
        mask_failed: bool,
        reach_check: bool,
        aim: &str,
    ) -> PyResult<Self> {
        let picks = PickKeywords {
            mask_failed,
            reach_check,
            aim,
        };
        let config = convert::env_config(scene, reward, approaches, picks)?;
        let env = UnloadEnv::new(config).map_err(convert::runtime)?;
        Ok(Self {
            reach: Reach::of(&env),
            env,
            observation: None,
            planes: Planes { depth, points },
        })
    }

    /// Starts the episode of `seed` (the same as `unload sim --seed`; a seed whose scene
    /// settles with nothing to pick is passed over, see [`worker::start_episode`]);
    /// returns the observation's planes.
    fn reset<'py>(&mut self, py: Python<'py>, seed: u64) -> PyResult<Bound<'py, PyDict>> {
        let env = &mut self.env;
        let mut stream = ChaCha8Rng::seed_from_u64(seed);
        self.observation = Some(py.detach(|| worker::start_episode(env, seed, &mut stream)));
        self.planes(py)
    }

    /// Takes decision `action` (pixel index v * 64 + u); returns (planes, reward, done,
    /// info).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: i64,
    ) -> PyResult<(Bound<'py, PyDict>, f32, bool, Bound<'py, PyDict>)> {
        let action = convert::action(action, self.env.config().episode.approaches.len())?;
        self.observation()?;
        if self.env.is_done() {
            return Err(PyRuntimeError::new_err(
                "the episode has ended: call reset() before stepping again",
            ));
        }
        let (env, reach, observation) = (&mut self.env, &mut self.reach, &self.observation);
        let result = py
            .detach(|| {
                let taken = observation
                    .as_ref()
                    .map_or(action, |o| reach.taken(o, action));
                env.step(taken)
            })
            .map_err(convert::runtime)?;
        self.observation = Some(result.observation);
        let info = convert::info(py, self.env.summary(), Some(&result.info))?;
        Ok((self.planes(py)?, result.reward, result.done, info))
    }

    /// Whether the arm reaches the whole path of the pick taken for `action` (its aim or
    /// itself) in the current observation, as the actors' reach check accepts a
    /// candidate; needs `reach_check`.
    fn reachable(&mut self, py: Python<'_>, action: i64) -> PyResult<bool> {
        let action = convert::action(action, self.env.config().episode.approaches.len())?;
        self.observation()?;
        let (reach, observation) = (&mut self.reach, &self.observation);
        py.detach(|| reach.reachable(observation.as_ref()?, action))
            .ok_or_else(|| {
                PyRuntimeError::new_err(
                    "reachable() needs the reach check: make the env with reach_check=True",
                )
            })
    }

    /// The episode so far as the info dict (without a "step" entry).
    fn info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        convert::info(py, self.env.summary(), None)
    }

    /// The approaches, one channel of the action each, in channel order.
    #[getter]
    fn approaches(&self) -> Vec<&'static str> {
        convert::approach_names(&self.env.config().episode.approaches)
    }

    /// Whether the episode has ended (True before the first reset too).
    #[getter]
    fn done(&self) -> bool {
        self.observation.is_none() || self.env.is_done()
    }

    /// The current scene as the camera's full picture: (rgb bytes, height, width), or
    /// None before the first reset.
    fn render_full<'py>(&self, py: Python<'py>) -> Option<(Bound<'py, PyByteArray>, usize, usize)> {
        let frame = py.detach(|| self.env.render_full())?;
        Some((PyByteArray::new(py, &frame.rgb), frame.height, frame.width))
    }
}
