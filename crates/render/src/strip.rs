//! One snapshot strip (paper Figs. 4-6, 5b): a recorded episode's poses rendered at evenly spaced
//! moments, the frames written as PNG, and the strip's record for `snapshots.json` (what the
//! `figures` stage lays out). Shared by the walking `snapshots` stage and `flight_snapshots`.

use crate::{Camera, Snapshotter};
use anyhow::{Context, Result};
use serde::Serialize;
use std::path::Path;

/// The steps of `frames` moments evenly spaced from the first step to the horizon's last
/// (rounded to the nearest step).
pub fn moments(frames: usize, horizon: usize) -> Vec<usize> {
    let last = horizon.saturating_sub(1);
    (0..frames).map(|k| if frames == 1 { 0 } else { (k * last + (frames - 1) / 2) / (frames - 1) }).collect()
}

/// One recorded episode, step by step: the whole `qpos`, the point the camera looks at (mm) and
/// the heading the camera's azimuth follows (rad; the reference heading at the start).
pub struct Poses<'a> {
    /// MuJoCo's `qpos` after each step the episode ran.
    pub qpos: &'a [Vec<f64>],
    /// The look-at point after each step (the thorax or the centre of mass).
    pub lookat: &'a [[f64; 3]],
    /// The camera's heading.
    pub heading: f64,
}

/// One moment of a strip.
#[derive(Debug, Clone, Serialize)]
pub struct Moment {
    /// Its index in the strip.
    pub k: usize,
    /// The control step.
    pub step: usize,
    /// Time after the episode's start (ms): `(step + 1) * dt`.
    pub t_ms: f64,
    /// The frame's file, relative to the output folder; `None` when the episode had ended.
    pub file: Option<String>,
    /// The episode had ended before this step.
    pub ended: bool,
    /// The frame's share of fly pixels ([`crate::Frame::fly_coverage`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fly_coverage: Option<f64>,
}

/// One strip's record in `snapshots.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Strip {
    /// Who acted (a file-name key: `expert`, `flygm`, ...).
    pub who: String,
    /// Who acted, for the figure (model, seed, checkpoint).
    pub label: String,
    /// Which checkpoint's episode (`il`, `ppo`, or `expert`).
    pub checkpoint: String,
    /// The condition (a file-name key).
    pub condition: String,
    /// Control steps the episode ran.
    pub steps_run: usize,
    /// It ran to the horizon.
    pub survived: bool,
    /// The moments.
    pub frames: Vec<Moment>,
}

/// Renders `poses` at `steps` (from [`moments`]) with `snap` and writes each frame to
/// `out/frames/{who}__{condition}__{k}.png` (the folder must exist); a step after the episode's
/// last has no frame. `horizon` is the episode length a survivor reaches.
#[allow(clippy::too_many_arguments)]
pub fn render(snap: &mut Snapshotter, out: &Path, who: &str, label: &str, checkpoint: &str, condition: &str, poses: &Poses, steps: &[usize], horizon: usize, dt_ms: f64, camera: &Camera) -> Result<Strip> {
    anyhow::ensure!(poses.qpos.len() == poses.lookat.len(), "{who}, {condition}: {} poses and {} look-at points", poses.qpos.len(), poses.lookat.len());
    let mut frames = Vec::with_capacity(steps.len());
    for (k, &step) in steps.iter().enumerate() {
        let t_ms = (step + 1) as f64 * dt_ms;
        if step >= poses.qpos.len() {
            frames.push(Moment { k, step, t_ms, file: None, ended: true, fly_coverage: None });
            continue;
        }
        let f = snap.frame(&poses.qpos[step], poses.lookat[step], poses.heading, camera).with_context(|| format!("{who}, {condition}, step {step}"))?;
        let name = format!("frames/{who}__{condition}__{k}.png");
        f.write_png(&out.join(&name))?;
        frames.push(Moment { k, step, t_ms, file: Some(name), ended: false, fly_coverage: Some(f.fly_coverage) });
    }
    let steps_run = poses.qpos.len();
    Ok(Strip { who: who.into(), label: label.into(), checkpoint: checkpoint.into(), condition: condition.into(), steps_run, survived: steps_run >= horizon, frames })
}

#[cfg(test)]
mod tests {
    use super::moments;

    #[test]
    fn moments_span_the_horizon_evenly() {
        assert_eq!(moments(6, 1000), vec![0, 200, 400, 599, 799, 999]);
        assert_eq!(moments(1, 1000), vec![0]);
        assert_eq!(moments(3, 3), vec![0, 1, 2]);
        assert_eq!(moments(2, 0), vec![0, 0]);
    }
}
