//! Stage `snapshots`: the fly rendered offscreen (`flypipe_render`: MuJoCo through EGL) at evenly
//! spaced moments of the first episode of chosen evaluation conditions, for the listed models
//! (their first seed, one checkpoint) and the expert: the frames of the paper's snapshot strips
//! (walking, gait initiation, turning, the composite sequence of Fig. 6b). The `figures` stage
//! lays them out.
//!
//! Inputs: every `eval` instance and `eval_expert` (`trajectories.parquet`: MuJoCo's whole `qpos`
//! per step, the thorax, the reference heading; `eval.json`: horizon and control step), and
//! `rollouts` (`env.json`: the body's physics options, for the model).
//!
//! Outputs: `frames/{who}__{condition}__{k}.png` (RGB) and `snapshots.json`: per strip the
//! moments (step, ms) and files; a moment after the episode ended (the fly fell) has no file and
//! says so, and the strip records how long the episode ran.

use anyhow::{ensure, Context, Result};
use flypipe_figures::table::Columns;
use flypipe_render::{strip, Camera, Snapshotter};
use flypipe_sim::world::EnvSpec;
use flypipe_sim::{Body, NeuroMechFly};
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
    /// Which checkpoint of theirs (`il` or `ppo`).
    checkpoint: String,
    /// Evaluation conditions, by resolved name.
    conditions: Vec<String>,
    /// Moments per strip, evenly spaced from the first step to the horizon's last.
    frames: usize,
    /// Frame size in pixels (width, height).
    size: [u32; 2],
    camera: Camera,
}

/// One episode's steps in a `trajectories.parquet`: `qpos` rows, thorax, reference heading.
struct Episode {
    qpos: Vec<Vec<f64>>,
    thorax: Vec<[f64; 3]>,
    heading0: f64,
}

/// The first episode of `condition` for `checkpoint` in `file` (`None` if it has none).
fn episode(c: &Columns, file: &Path, checkpoint: &str, condition: &str, nq: usize) -> Result<Option<Episode>> {
    let (ck, cond, ep) = (c.text("checkpoint")?, c.text("condition")?, c.get("episode")?);
    let rows: Vec<usize> = (0..ck.len()).filter(|&k| ck[k] == checkpoint && cond[k] == condition).collect();
    let Some(&first) = rows.first() else { return Ok(None) };
    let rows: Vec<usize> = rows.into_iter().filter(|&k| ep[k] == ep[first]).collect();
    let q: Vec<&[f64]> = (0..nq).map(|k| c.get(&format!("qpos_{k}"))).collect::<Result<_>>().with_context(|| format!("{}: the model has nq = {nq}", file.display()))?;
    let (x, y, z, rh) = (c.get("thorax_x_mm")?, c.get("thorax_y_mm")?, c.get("thorax_z_mm")?, c.get("ref_heading_rad")?);
    Ok(Some(Episode {
        qpos: rows.iter().map(|&r| q.iter().map(|col| col[r]).collect()).collect(),
        thorax: rows.iter().map(|&r| [x[r], y[r], z[r]]).collect(),
        heading0: rh[first],
    }))
}

fn main() {
    flypipe_stage::run(|job| {
        let p: Params = job.params()?;
        ensure!(p.frames >= 1, "snapshots: frames must be at least 1");
        ensure!(p.checkpoint == "il" || p.checkpoint == "ppo", "snapshots: checkpoint must be il or ppo, not {}", p.checkpoint);
        let env_spec = EnvSpec::read(job.input("rollouts")?)?;
        let fly = NeuroMechFly::build(&flypipe_sim::flygym_data_dir(&job.project_dir)?, &env_spec.fly_config(), &env_spec.physics)?;
        let nq = fly.spawn().qpos().len();
        let expert_dir = job.input("eval_expert")?;
        let expert = read_json(&expert_dir.join("eval.json"))?;
        let horizon = expert["horizon_steps"].as_u64().context("eval_expert eval.json: no horizon_steps")? as usize;
        let dt_ms = expert["control_dt_s"].as_f64().context("eval_expert eval.json: no control_dt_s")? * 1000.0;
        // Who is drawn: the expert, then each model's first seed.
        let mut who: Vec<(String, String, std::path::PathBuf, String)> = vec![("expert".into(), "Expert".into(), expert_dir.join("trajectories.parquet"), "expert".into())];
        let mut sources = vec![];
        for m in &p.models {
            let Some(i) = Input::first_seed(job.inputs("eval"), m) else { continue };
            let rec = read_json(&i.dir.join("eval.json"))?;
            sources.push(rec["data_source"].as_str().unwrap_or("not recorded").to_string());
            who.push((m.clone(), format!("{} (seed {}, {})", display_name(m), i.seed(), if p.checkpoint == "il" { "IL" } else { "IL + PPO" }), i.dir.join("trajectories.parquet"), p.checkpoint.clone()));
        }
        let moments = strip::moments(p.frames, horizon);
        let out = job.out_dir();
        std::fs::create_dir_all(out.join("frames"))?;
        let mut snap = Snapshotter::new(fly.model(), p.size[0], p.size[1])?;
        let mut strips = Vec::new();
        for (key, label, file, checkpoint) in &who {
            let cols = Columns::read(file)?;
            for condition in &p.conditions {
                let Some(ep) = episode(&cols, file, checkpoint, condition, nq)? else {
                    eprintln!("snapshots: {key} has no episode of {condition} in {}", file.display());
                    continue;
                };
                let poses = strip::Poses { qpos: &ep.qpos, lookat: &ep.thorax, heading: ep.heading0 };
                strips.push(strip::render(&mut snap, out, key, label, checkpoint, condition, &poses, &moments, horizon, dt_ms, &p.camera)?);
            }
        }
        let rendered: usize = strips.iter().map(|s| s.frames.iter().filter(|f| f.file.is_some()).count()).sum();
        sources.sort();
        sources.dedup();
        let data_source = format!("neuromechfly body; policies: {}", if sources.is_empty() { "none".to_string() } else { sources.join("; ") });
        write_json(
            &out.join("snapshots.json"),
            &json!({"data_source": data_source, "horizon_steps": horizon, "control_dt_s": dt_ms / 1000.0, "size": p.size, "camera": p.camera, "strips": strips}),
        )?;
        job.write_metrics(&json!({"data_source": data_source, "strips": strips.len(), "frames_rendered": rendered}))
    })
}
