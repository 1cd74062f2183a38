//! [`VectorSimulator`]: N simulators, one thread each, stepped together (`step`) or
//! asynchronously (`send` / `recv`, EnvPool's design), with autoreset.

use crate::convert::{self, PlaneBuffers, Planes};
use crate::worker::{self, Command, Done, Outcome};
use crossbeam_channel::{Receiver, RecvTimeoutError, Sender};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::thread::JoinHandle;
use std::time::Duration;
use unload_sim::{EnvConfig, Observation, UnloadEnv};

/// How often a wait for the simulators lets Python handle signals (Ctrl-C).
const SIGNAL_CHECK: Duration = Duration::from_millis(50);

/// What `step` and `recv` return: (env ids, planes, rewards, terminated, infos).
type Results<'py> = (
    Vec<usize>,
    Bound<'py, PyDict>,
    Vec<f32>,
    Vec<bool>,
    Vec<Bound<'py, PyDict>>,
);

/// N simulators of one config, each on its own thread. `step` steps all of them and
/// returns when all are done; `send` hands some of them an action and `recv` returns the
/// first ones to finish. A simulator whose episode ended resets on its next step (that
/// step's action is ignored, its reward is 0), as Gymnasium's next-step autoreset does.
#[pyclass(module = "unload_gym._core")]
pub struct VectorSimulator {
    commands: Vec<Sender<Command>>,
    results: Receiver<Done>,
    workers: Vec<JoinHandle<()>>,
    /// Each simulator's last outcome (None before its first reset).
    latest: Vec<Option<Outcome>>,
    /// Which simulators have a command whose result was not received yet.
    pending: Vec<bool>,
    config: EnvConfig,
    planes: Planes,
    /// The process that started the threads (a forked copy has none).
    pid: u32,
}

impl VectorSimulator {
    /// The observations the next decisions of simulators `ids` are taken in.
    pub fn observations(&self, ids: &[usize]) -> PyResult<Vec<&Observation>> {
        ids.iter()
            .map(|&id| match self.latest.get(id) {
                None => Err(self.unknown(id)),
                Some(Some(latest)) if !self.pending[id] => Ok(&latest.observation),
                Some(_) => Err(PyRuntimeError::new_err(format!(
                    "environment {id} has no observation now: reset() first, and recv() \
                     what was sent"
                ))),
            })
            .collect()
    }

    /// The config the simulators were built from.
    pub fn config(&self) -> &EnvConfig {
        &self.config
    }

    fn unknown(&self, id: usize) -> PyErr {
        PyValueError::new_err(format!(
            "environment {id} does not exist: ids are 0..{}",
            self.latest.len() - 1
        ))
    }

    fn all(&self) -> Vec<usize> {
        (0..self.latest.len()).collect()
    }

    /// Sends `command(i)` to each simulator of `ids` (distinct, idle, and reset unless
    /// the command is a reset).
    fn send_to(
        &mut self,
        ids: &[usize],
        command: impl Fn(usize) -> PyResult<Command>,
    ) -> PyResult<()> {
        self.same_process()?;
        let mut seen = vec![false; self.latest.len()];
        for &id in ids {
            if id >= seen.len() {
                return Err(self.unknown(id));
            }
            if std::mem::replace(&mut seen[id], true) {
                return Err(PyValueError::new_err(format!(
                    "environment {id} appears twice in env_ids"
                )));
            }
            if self.pending[id] {
                return Err(PyRuntimeError::new_err(format!(
                    "environment {id} is already stepping: recv() its result first"
                )));
            }
        }
        let commands = (0..ids.len()).map(command).collect::<PyResult<Vec<_>>>()?;
        for (&id, command) in ids.iter().zip(&commands) {
            if matches!(command, Command::Step(_)) && self.latest[id].is_none() {
                return Err(PyRuntimeError::new_err(format!(
                    "environment {id} has no episode: call reset() first"
                )));
            }
        }
        for (&id, command) in ids.iter().zip(commands) {
            self.commands[id]
                .send(command)
                .map_err(|_| PyRuntimeError::new_err(format!("environment {id}'s thread ended")))?;
            self.pending[id] = true;
        }
        Ok(())
    }

    /// Waits for `count` results (GIL released), keeps them and returns the ids of their
    /// simulators in arrival order.
    fn wait(&mut self, py: Python<'_>, count: usize) -> PyResult<Vec<usize>> {
        self.same_process()?;
        let mut done: Vec<Done> = Vec::with_capacity(count);
        let mut interrupted = None;
        while done.len() < count {
            let results = &self.results;
            match py.detach(|| results.recv_timeout(SIGNAL_CHECK)) {
                Ok(d) => done.push(d),
                Err(RecvTimeoutError::Timeout) => {
                    // Ctrl-C and other signals are seen here, between two waits.
                    if let Err(e) = py.check_signals() {
                        interrupted = Some(e);
                        break;
                    }
                }
                Err(RecvTimeoutError::Disconnected) => {
                    return Err(PyRuntimeError::new_err("the simulator threads ended"));
                }
            }
        }
        let mut ids = Vec::with_capacity(count);
        let mut failures = Vec::new();
        for Done { id, outcome } in done {
            self.pending[id] = false;
            match outcome {
                Ok(outcome) => {
                    self.latest[id] = Some(outcome);
                    ids.push(id);
                }
                Err(e) => failures.push(format!("environment {id}: {e}")),
            }
        }
        if let Some(e) = interrupted {
            return Err(e);
        }
        if !failures.is_empty() {
            return Err(PyRuntimeError::new_err(failures.join("; ")));
        }
        Ok(ids)
    }

    /// Fails in a forked copy, whose simulator threads stayed in the parent.
    fn same_process(&self) -> PyResult<()> {
        if std::process::id() != self.pid {
            return Err(PyRuntimeError::new_err(
                "this vector env was made in another process (before a fork): its threads \
                 are not here; make the env in the process that uses it",
            ));
        }
        Ok(())
    }

    /// Waits for every pending result and drops them.
    fn drain(&mut self, py: Python<'_>) -> PyResult<()> {
        let waiting = self.pending.iter().filter(|&&p| p).count();
        if waiting > 0 {
            self.wait(py, waiting)?;
        }
        Ok(())
    }

    /// The latest results of simulators `ids`, in that order.
    fn results<'py>(&self, py: Python<'py>, ids: Vec<usize>) -> PyResult<Results<'py>> {
        let mut buffers = PlaneBuffers::default();
        let (mut rewards, mut terminated, mut infos) = (Vec::new(), Vec::new(), Vec::new());
        for &id in &ids {
            let latest = self.latest[id].as_ref().expect("received");
            convert::push_planes(
                &mut buffers,
                &latest.observation,
                &latest.depth,
                self.planes,
            );
            rewards.push(latest.reward);
            terminated.push(latest.done);
            infos.push(convert::info(py, &latest.summary, latest.step.as_ref())?);
        }
        Ok((
            ids,
            buffers.into_dict(py, self.planes)?,
            rewards,
            terminated,
            infos,
        ))
    }

    /// Fails unless `call` got one `what` per simulator.
    fn one_per_simulator(&self, call: &str, what: &str, got: usize) -> PyResult<()> {
        if got != self.latest.len() {
            return Err(PyValueError::new_err(format!(
                "{call} needs one {what} per simulator: {got} {what}s for {} simulators",
                self.latest.len()
            )));
        }
        Ok(())
    }

    fn ensure_idle(&self) -> PyResult<()> {
        if self.pending.iter().any(|&p| p) {
            return Err(PyRuntimeError::new_err(
                "environments are still stepping: recv() what was sent first",
            ));
        }
        Ok(())
    }
}

#[pymethods]
impl VectorSimulator {
    /// `num_envs` simulators, each as `Simulator(scene, reward, depth, points,
    /// approaches, mask_failed, reach_check, aim)`.
    #[new]
    #[pyo3(signature = (num_envs, scene = "paper", reward = None, depth = false, points = false, approaches = None, mask_failed = false, reach_check = false, aim = "none"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        num_envs: usize,
        scene: &str,
        reward: Option<&str>,
        depth: bool,
        points: bool,
        approaches: Option<Vec<String>>,
        mask_failed: bool,
        reach_check: bool,
        aim: &str,
    ) -> PyResult<Self> {
        if num_envs == 0 {
            return Err(PyValueError::new_err("num_envs must be at least 1, got 0"));
        }
        let picks = convert::PickKeywords {
            mask_failed,
            reach_check,
            aim,
        };
        let config = convert::env_config(scene, reward, approaches, picks)?;
        let (done_tx, results) = crossbeam_channel::unbounded();
        let (mut commands, mut workers) = (Vec::new(), Vec::new());
        for id in 0..num_envs {
            let env = UnloadEnv::new(config.clone()).map_err(convert::runtime)?;
            let (tx, rx) = crossbeam_channel::bounded(1);
            let done = done_tx.clone();
            let thread = std::thread::Builder::new()
                .name(format!("unload-env-{id}"))
                .spawn(move || worker::run(id, env, depth, rx, done))
                .map_err(|e| PyRuntimeError::new_err(format!("cannot start a thread: {e}")))?;
            commands.push(tx);
            workers.push(thread);
        }
        Ok(Self {
            commands,
            results,
            workers,
            latest: (0..num_envs).map(|_| None).collect(),
            pending: vec![false; num_envs],
            config,
            planes: Planes { depth, points },
            pid: std::process::id(),
        })
    }

    /// Resets simulator i with `seeds[i]` (after finishing and dropping any step sent and
    /// not received); returns the batched planes and the infos.
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: Vec<u64>,
    ) -> PyResult<(Bound<'py, PyDict>, Vec<Bound<'py, PyDict>>)> {
        self.one_per_simulator("reset", "seed", seeds.len())?;
        // Steps still running are finished and their results dropped.
        self.drain(py)?;
        self.send_to(&self.all(), |i| Ok(Command::Reset(seeds[i])))?;
        self.wait(py, seeds.len())?;
        let (_, planes, _, _, infos) = self.results(py, self.all())?;
        Ok((planes, infos))
    }

    /// Steps simulator i with `actions[i]` and waits for all; returns (planes, rewards,
    /// terminated, infos).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: Vec<i64>,
    ) -> PyResult<(
        Bound<'py, PyDict>,
        Vec<f32>,
        Vec<bool>,
        Vec<Bound<'py, PyDict>>,
    )> {
        self.ensure_idle()?;
        self.one_per_simulator("step", "action", actions.len())?;
        let channels = self.config.episode.approaches.len();
        self.send_to(&self.all(), |i| {
            Ok(Command::Step(convert::action(actions[i], channels)?))
        })?;
        self.wait(py, actions.len())?;
        let (_, planes, rewards, terminated, infos) = self.results(py, self.all())?;
        Ok((planes, rewards, terminated, infos))
    }

    /// Hands simulator `env_ids[i]` the action `actions[i]` and returns at once.
    fn send(&mut self, actions: Vec<i64>, env_ids: Vec<usize>) -> PyResult<()> {
        if actions.len() != env_ids.len() {
            return Err(PyValueError::new_err(format!(
                "send needs one action per environment id: {} actions for {} ids",
                actions.len(),
                env_ids.len()
            )));
        }
        let channels = self.config.episode.approaches.len();
        self.send_to(&env_ids, |i| {
            Ok(Command::Step(convert::action(actions[i], channels)?))
        })
    }

    /// Waits for the first `count` simulators sent to finish (all of them when fewer
    /// are stepping); returns (env ids, planes, rewards, terminated, infos) in the order
    /// they finished.
    fn recv<'py>(&mut self, py: Python<'py>, count: usize) -> PyResult<Results<'py>> {
        let waiting = self.pending.iter().filter(|&&p| p).count();
        if waiting == 0 {
            return Err(PyRuntimeError::new_err(
                "no environment is stepping: send() actions first",
            ));
        }
        if count == 0 {
            return Err(PyValueError::new_err(
                "recv(0): ask for at least one result",
            ));
        }
        let ids = self.wait(py, count.min(waiting))?;
        self.results(py, ids)
    }

    /// The approaches, one channel of the action each, in channel order.
    #[getter]
    fn approaches(&self) -> Vec<&'static str> {
        convert::approach_names(&self.config.episode.approaches)
    }

    /// The number of simulators.
    #[getter]
    pub fn num_envs(&self) -> usize {
        self.latest.len()
    }
}

impl Drop for VectorSimulator {
    fn drop(&mut self) {
        // Closing the command channels ends each worker after its current command.
        self.commands.clear();
        for worker in self.workers.drain(..) {
            let _ = worker.join();
        }
    }
}
