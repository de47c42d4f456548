//! Stage `flight_snapshots`: the flying fly rendered offscreen (`flypipe_render`: MuJoCo through
//! EGL) at evenly spaced moments of the first held-out episode of one flight command, for the
//! expert and the listed models (their first seed, one checkpoint): the frames of the paper's
//! Fig. 5b strip (straight flight at 20 cm/s). The `figures` stage lays them out. The body is
//! NeuroMechFly's with our wing joints and MuJoCo's fluid ellipsoids on the wings (drawn
//! translucent: they are the wings the forces act on), not flybody's.
//!
//! Inputs: `flight_rollouts` (`flight.json`: the body, the task), every `flight_il` instance
//! (`trajectories.parquet`: the expert's and the policy's held-out episodes, MuJoCo's `qpos` per
//! step) and every `flight_ppo` instance (the policy after PPO, the same starts).
//!
//! Outputs: `frames/{who}__{condition}__{k}.png` (RGB) and `snapshots.json` (the walking
//! `snapshots` stage's format: per strip the moments, their files, how long the episode ran).

use anyhow::{bail, ensure, Context, Result};
use flypipe_figures::table::Columns;
use flypipe_render::{strip, Camera, Snapshotter};
use flypipe_sim::flight::spec::{FlightSpec, DATA_SOURCE};
use flypipe_stage::{read_json, write_json, Input};
use flypipe_tables::paper::display_name;
use serde::Deserialize;
use serde_json::json;
use std::path::Path;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    /// Models drawn besides the expert (first seed of each).
    models: Vec<String>,
    /// Which checkpoint of theirs: `il` (flight_il's episodes) or `ppo` (flight_ppo's).
    checkpoint: String,
    /// The straight-flight command whose first held-out episode is drawn (mm/s).
    speed_mm_s: f64,
    /// Moments per strip, evenly spaced from the first step to the horizon's last.
    frames: usize,
    /// Frame size in pixels (width, height).
    size: [u32; 2],
    camera: Camera,
}

/// One episode's poses from a flight `trajectories.parquet`.
struct Episode {
    qpos: Vec<Vec<f64>>,
    com: Vec<[f64; 3]>,
    heading0: f64,
}

/// The first episode of `flyer` at `speed` (straight) in `file`; `None` if it has none.
fn episode(file: &Path, flyer: &str, speed: f64) -> Result<Option<Episode>> {
    let c = Columns::read(file).with_context(|| format!("reading {}", file.display()))?;
    let (who, ep, v, yaw) = (c.text("flyer")?, c.get("episode")?, c.get("speed_mm_s")?, c.get("yaw_rate_rad_s")?);
    let Some(first) = (0..who.len()).find(|&r| who[r] == flyer && v[r] == speed && yaw[r] == 0.0) else { return Ok(None) };
    let rows: Vec<usize> = (first..who.len()).take_while(|&r| who[r] == flyer && ep[r] == ep[first]).collect();
    let mut q: Vec<&[f64]> = Vec::new();
    while let Some(col) = c.num.get(&format!("qpos_{}", q.len())) {
        q.push(col);
    }
    ensure!(!q.is_empty(), "{}: no qpos_0 column (written before flight trajectories carried the pose?)", file.display());
    let (x, y, z, h) = (c.get("x")?, c.get("y")?, c.get("z")?, c.get("ref_heading_rad")?);
    Ok(Some(Episode { qpos: rows.iter().map(|&r| q.iter().map(|col| col[r]).collect()).collect(), com: rows.iter().map(|&r| [x[r], y[r], z[r]]).collect(), heading0: h[first] }))
}

fn main() {
    flypipe_stage::run(|job| {
        let p: Params = job.params()?;
        ensure!(p.frames >= 1, "flight_snapshots: frames must be at least 1");
        let (stage, label_ck) = match p.checkpoint.as_str() {
            "il" => ("flight_il", "IL"),
            "ppo" => ("flight_ppo", "IL + PPO"),
            other => bail!("flight_snapshots: checkpoint must be il or ppo, not {other}"),
        };
        let spec = FlightSpec::read(job.input("flight_rollouts")?)?;
        let body = spec.build_body(&flypipe_sim::flygym_data_dir(&job.project_dir)?)?;
        let (_, dt, horizon) = spec.task.steps(spec.body.timestep);
        let dt_ms = dt * 1000.0;
        let Some(expert_in) = job.inputs("flight_il").iter().min_by_key(|i| (i.model().to_string(), i.seed())) else { bail!("flight_snapshots: no flight_il instance to take the expert's episodes from") };
        // Who is drawn: the expert, then each model's first seed.
        let mut who = vec![("expert".to_string(), "Expert".to_string(), expert_in.dir.join("trajectories.parquet"), "expert")];
        let mut sources = vec![];
        for m in &p.models {
            let Some(i) = Input::first_seed(job.inputs(stage), m) else { continue };
            // A policy's source is "{graph}; {the dataset's}": the dataset's is said once, below.
            let source = read_json(&i.dir.join(format!("{stage}.json")))?["data_source"].as_str().unwrap_or("not recorded").to_string();
            sources.push(source.replace(&format!("; {DATA_SOURCE}"), ""));
            who.push((m.clone(), format!("{} (seed {}, {label_ck})", display_name(m), i.seed()), i.dir.join("trajectories.parquet"), "policy"));
        }
        let condition = format!("flight_{:.0}mm_s", p.speed_mm_s);
        let moments = strip::moments(p.frames, horizon);
        let out = job.out_dir();
        std::fs::create_dir_all(out.join("frames"))?;
        let mut snap = Snapshotter::new(&body.model, p.size[0], p.size[1])?;
        let mut strips = Vec::new();
        for (key, label, file, flyer) in &who {
            let Some(ep) = episode(file, flyer, p.speed_mm_s)? else {
                bail!("flight_snapshots: {} has no straight episode at {} mm/s of {flyer} (flight_rollouts.commands lists the speeds)", file.display(), p.speed_mm_s)
            };
            let checkpoint = if key == "expert" { "expert" } else { p.checkpoint.as_str() };
            let poses = strip::Poses { qpos: &ep.qpos, lookat: &ep.com, heading: ep.heading0 };
            strips.push(strip::render(&mut snap, out, key, label, checkpoint, &condition, &poses, &moments, horizon, dt_ms, &p.camera)?);
        }
        let rendered: usize = strips.iter().map(|s| s.frames.iter().filter(|f| f.file.is_some()).count()).sum();
        sources.sort();
        sources.dedup();
        let data_source = format!("{DATA_SOURCE}; the policies' graphs: {}", if sources.is_empty() { "none".to_string() } else { sources.join("; ") });
        write_json(
            &out.join("snapshots.json"),
            &json!({"data_source": data_source, "speed_mm_s": p.speed_mm_s, "horizon_steps": horizon, "control_dt_s": dt, "size": p.size, "camera": p.camera, "strips": strips}),
        )?;
        job.write_metrics(&json!({"data_source": data_source, "strips": strips.len(), "frames_rendered": rendered}))
    })
}
