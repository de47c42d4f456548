//! The paper's tables from the study's records: [`study`] builds them from the evaluation's and
//! IL's JSON records (Table 1, the SNN table of App. F, the ablation table of App. G, and App. H's
//! Eval KL and average return per model), [`flight`] the flight table, [`render`] writes each as Markdown and LaTeX with the
//! best per column in bold, and [`paper`] holds the paper's own numbers printed beside ours.

#![deny(missing_docs)]

pub mod flight;
pub mod paper;
pub mod render;
pub mod study;

pub use render::{Better, Group, MetricRow, Table, Value};
pub use study::Records;
