//! The paper's figures from the study's outputs, as PNG and SVG with the same bytes on every
//! run: [`style`] (the repository's font, colours, sizes), [`table`] (numeric Parquet columns),
//! [`curves`] (lines with shaded bands: the IL and PPO curves of Fig. 3), [`trajectory`]
//! (top-down paths against the reference).

pub mod curves;
pub mod style;
pub mod table;
pub mod trajectory;
