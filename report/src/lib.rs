//! What a run leaves for people to look at: the training log (`metrics.csv`), charts as
//! PNG drawn without system fonts, and the statistics of results from few runs.

#![warn(missing_docs)]

pub mod charts;
pub mod stats;
pub mod training_log;
