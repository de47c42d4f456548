//! The paper's figures from the study's outputs, as PNG and SVG with the same bytes on every
//! run: [`style`] (the repository's font, colours, sizes), [`table`] (numeric Parquet columns),
//! [`curves`] (lines with shaded bands: the IL and PPO curves of Fig. 3), [`trajectory`]
//! (top-down paths against the reference), [`connectome`] (Fig. 2: the aggregated synapse graph
//! and the force-directed layout), [`gait`] (Fig. 7: coxa angles and commands with phase lines), [`representation`] (Figs. 6c, 8:
//! the neurons' reduced representation over an episode), [`snapshots`] (strips of rendered frames).

#![deny(missing_docs)]

pub mod connectome;
pub mod curves;
pub mod gait;
pub mod representation;
pub mod snapshots;
pub mod style;
pub mod table;
pub mod trajectory;
