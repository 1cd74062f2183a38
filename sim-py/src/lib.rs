//! `unload_gym._core`: the unloading simulator behind the Python package `unload_gym`.
//!
//! Three classes, each a thin shell over [`unload_sim`]: [`Simulator`] (one episode at a
//! time), [`VectorSimulator`] (N simulators, one Rust thread each, stepped together or
//! asynchronously with the GIL released, autoreset as Gymnasium 1.x's next-step mode) and [`Policy`] (the built-in scripted,
//! heuristic and random policies). The Gymnasium classes and the spaces live in Python
//! (`python/unload_gym/`); this module hands them raw planes and dicts.
//!
//! Errors are Python exceptions (`ValueError` for bad arguments, `RuntimeError` for a
//! call out of order); PyO3 turns a Rust panic into `pyo3_runtime.PanicException`, never
//! an abort.

#![warn(missing_docs)]

mod aim;
mod convert;
mod policy;
mod simulator;
mod vector;
mod worker;

use pyo3::prelude::*;

pub use policy::Policy;
pub use simulator::Simulator;
pub use vector::VectorSimulator;

/// The module `unload_gym._core`.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Simulator>()?;
    m.add_class::<VectorSimulator>()?;
    m.add_class::<Policy>()?;
    m.add_function(wrap_pyfunction!(convert::held_out_seed, m)?)?;
    m.add_function(wrap_pyfunction!(convert::training_seed, m)?)?;
    m.add("OBS_SIZE", unload_sim::OBS_SIDE)?;
    m.add("NUM_ACTIONS", unload_sim::NUM_ACTIONS)?;
    let camera = unload_sim::camera::CameraConfig::default();
    m.add("MAX_DEPTH", camera.far())?;
    m.add("POINT_BOUND", camera.point_bound())?;
    m.add(
        "SCENES",
        unload_sim::SceneFamily::all()
            .into_iter()
            .map(unload_sim::SceneFamily::name)
            .collect::<Vec<_>>(),
    )?;
    // The policies Python can run: those that need only the observation and the env.
    let policies = unload_sim::PolicyKind::all().into_iter();
    m.add(
        "POLICIES",
        policies
            .filter(|k| !k.def().needs_simulator)
            .map(unload_sim::PolicyKind::name)
            .collect::<Vec<_>>(),
    )?;
    Ok(())
}
