//! Stage `calibrate`: measures the hybrid turning controller's forward speed and yaw rate over a
//! grid of descending drives (mean m x half-difference delta; `repeats` walks per point, averaged)
//! at each CPG frequency, reports the
//! envelope, picks the CPG frequency and the scaled command grid nearest to the paper's, and
//! writes `calibration.json` (read by `rollouts` and `ppo`), with the action interface (the
//! per-joint ranges, `flypipe_sim::action`) the maps were measured under.

use flypipe_sim::action::{ActionInterface, ActionRange};
use flypipe_sim::calibrate::{measure, CalibPoint, Calibration, DriveMap};
use flypipe_sim::expert::ExpertConfig;
use flypipe_sim::rollout::EpisodeConfig;
use flypipe_sim::steps::PreprogrammedSteps;
use flypipe_sim::walk::WalkConfig;
use flypipe_sim::{FlyConfig, NeuroMechFly, Physics};
use serde::Deserialize;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    physics: Physics,
    cpg_freqs: Vec<f64>,
    ms: Vec<f64>,
    deltas: Vec<f64>,
    warmup_s: f64,
    measure_steps: usize,
    repeats: usize,
    control_dt: f64,
    paper_grid: Vec<[f64; 2]>,
    margin: f64,
    seed: u64,
    action_range: ActionRange,
}

fn main() {
    flypipe_stage::run(|job| {
        let p: Params = job.params()?;
        if p.repeats == 0 {
            anyhow::bail!("calibrate.repeats must be at least 1 (measurement walks per grid point)");
        }
        let dir = flypipe_sim::flygym_data_dir(&job.project_dir)?;
        let steps = PreprogrammedSteps::load(&dir)?;
        let action = ActionInterface::new(p.action_range.clone(), &steps)?;
        let fly = NeuroMechFly::build(&dir, &FlyConfig::default(), &p.physics)?.with_action_ranges(action.joint_ranges.clone())?;
        let walk = WalkConfig { control_dt: p.control_dt, ..WalkConfig::default() };
        let ep = EpisodeConfig { warmup_s: p.warmup_s, ..EpisodeConfig::default() };
        let mut maps = vec![];
        for &f in &p.cpg_freqs {
            let ex = ExpertConfig { cpg_freq: f, ..ExpertConfig::default() };
            let cells: Vec<(f64, f64)> = p.ms.iter().flat_map(|&m| p.deltas.iter().map(move |&d| (m, d))).collect();
            let t = std::time::Instant::now();
            // Walk k of cell i has seed seed + i * repeats + k (its own initial CPG phases).
            let walks = flypipe_sim::par::par_map(cells.len() * p.repeats, job.threads, |j| {
                let i = j / p.repeats;
                measure(&fly, &steps, &walk, &ex, &ep, cells[i].0, cells[i].1, p.measure_steps, p.seed + j as u64)
            });
            let points: Vec<CalibPoint> = walks.chunks(p.repeats).map(CalibPoint::mean_of).collect();
            for q in &points {
                eprintln!(
                    "f {f} Hz m {:.2} delta {:+.2} -> {:.3} +- {:.3} cm/s {:+.3} +- {:.3} rad/s ({} walks) ok {}",
                    q.m, q.delta, q.speed_cm_s, q.speed_sd_cm_s, q.yaw_rate_rad_s, q.yaw_rate_sd_rad_s, q.repeats, q.ok
                );
            }
            eprintln!("{f} Hz: {} points in {:.1} s", points.len(), t.elapsed().as_secs_f64());
            let map = DriveMap::new(f, p.ms.clone(), p.deltas.clone(), points)?;
            maps.push(map);
        }
        let cal = Calibration::choose(maps, &p.paper_grid, p.margin, action)?;
        std::fs::write(job.out_dir().join(Calibration::FILE), serde_json::to_string_pretty(&cal)?)?;
        job.write_metrics(&serde_json::json!({
            "data_source": "neuromechfly-hybrid-cpg-expert",
            "cpg_freq_hz": cal.cpg_freq,
            "envelopes": cal.envelopes,
            "speed_scale": cal.speed_scale,
            "yaw_scale": cal.yaw_scale,
            "grid": cal.grid,
            "paper_grid": cal.paper_grid,
            "action_range": cal.action.rule,
        }))
    })
}

