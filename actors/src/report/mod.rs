//! What a training run leaves for people to look at.

pub mod line_chart;
pub mod training_log;
