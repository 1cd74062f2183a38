//! [`Policy`]: the simulator's built-in policies, for Python users to compare with.

use crate::simulator::Simulator;
use crate::vector::VectorSimulator;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::sync::Mutex;
use unload_sim::config::EpisodeConfig;
use unload_sim::{Observation, PolicyKind};

/// A built-in policy: "scripted" (privileged: it reads the ground-truth segmentation),
/// "heuristic" (the observation only), "random", "random-safe" (random inside W_I).
#[pyclass(module = "unload_gym._core")]
pub struct Policy {
    kind: PolicyKind,
    seed: u64,
    /// One policy per simulator it acts for (a vector's slot i draws from seed + i).
    inner: Mutex<Vec<Box<dyn unload_sim::Policy + Send>>>,
}

impl Policy {
    /// The actions (flat indices over the channels) for `observations` of simulators
    /// (index, observation) of episodes of `episode`, the simulators' config.
    fn act_all<'a>(
        &self,
        episode: &EpisodeConfig,
        observations: impl Iterator<Item = (usize, &'a Observation)>,
    ) -> Vec<usize> {
        let mut inner = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        observations
            .map(|(i, observation)| {
                while inner.len() <= i {
                    let seed = self.seed.wrapping_add(inner.len() as u64);
                    inner.push(self.kind.build(seed, episode));
                }
                inner[i].act(observation).flat()
            })
            .collect()
    }
}

#[pymethods]
impl Policy {
    /// The policy `kind`; the random ones draw from `seed`.
    #[new]
    #[pyo3(signature = (kind, seed = 0))]
    fn new(kind: &str, seed: u64) -> PyResult<Self> {
        let kind: PolicyKind = kind
            .parse()
            .map_err(|e: anyhow::Error| PyValueError::new_err(e.to_string()))?;
        if kind.def().needs_simulator {
            let name = kind.name();
            return Err(PyValueError::new_err(format!(
                "the {name} policy searches copies of the simulator, which the Python package \
                 does not hand to a policy: run it with `unload sim --policy {name}` or \
                 `unload generalize`"
            )));
        }
        Ok(Self {
            kind,
            seed,
            inner: Mutex::new(Vec::new()),
        })
    }

    /// The action (pixel index) for the simulator's current observation.
    fn act(&self, simulator: PyRef<'_, Simulator>) -> PyResult<usize> {
        let observation = simulator.observation()?;
        let episode = &simulator.config().episode;
        Ok(self.act_all(episode, std::iter::once((0, observation)))[0])
    }

    /// One action per simulator of the vector (or per id of `env_ids`), for their
    /// current observations; simulator i's policy draws from seed + i.
    #[pyo3(signature = (vector, env_ids = None))]
    fn act_vector(
        &self,
        vector: PyRef<'_, VectorSimulator>,
        env_ids: Option<Vec<usize>>,
    ) -> PyResult<Vec<usize>> {
        let ids = env_ids.unwrap_or_else(|| (0..vector.num_envs()).collect());
        let observations = vector.observations(&ids)?;
        let episode = &vector.config().episode;
        Ok(self.act_all(episode, ids.iter().copied().zip(observations)))
    }

    /// The policy's name.
    #[getter]
    fn kind(&self) -> &'static str {
        self.kind.name()
    }
}
