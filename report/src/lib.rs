//! What a run leaves for people to look at: the training log (`metrics.csv`) and charts
//! as PNG, drawn without system fonts.

#![warn(missing_docs)]

pub mod charts;
pub mod training_log;
