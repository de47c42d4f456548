//! The held-out fit of a finished `il` instance per command and start, on every held-out
//! window of its dataset (the stage's `fit_r2_by_command` uses the validation windows it
//! trained with, a subset where `il.train.max_val_sequences` > 0): R^2 of the kept policy's
//! mean action against the expert's, per action block, joint targets in radians, and the RMSE
//! (rad for the joints), overall and per group from one pass. Where a
//! closed-loop miss has a good open-loop fit, the states the policy reaches are what differs
//! (compounding error); where the fit itself is poor, the model has not learned that command.
//! Nothing in the cache is written.
//!
//! ```text
//! cargo run --release -p stage-il --example fit -- IL_OUT ROLLOUTS CALIBRATE CONNECTOME CONTROLS [snapshot=DIR] [json=FILE]
//! ```
//!
//! The folders are the instance's and its inputs' output folders (`./flypipe show
//! 'il[model=mlp,seed=1]'` lists them). `snapshot=DIR` measures instead the kept weights of a
//! stopped or killed run's resume snapshot (`DIR` holds `il_resume.json`, e.g.
//! `cache/scratch/KEY/round3`); `IL_OUT` is then any finished instance of the same model
//! config (e.g. one of a single update), which supplies the config and graph.

use anyhow::{bail, Context, Result};
use flypipe_dataset::Dataset;
use flypipe_nn::checkpoint::Trained;
use flypipe_nn::il::{self, IlParams};
use flypipe_sim::calibrate::Calibration;
use std::path::Path;

fn main() -> Result<()> {
    let usage = "usage: fit IL_OUT ROLLOUTS CALIBRATE CONNECTOME CONTROLS [snapshot=DIR] [json=FILE]";
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (dirs, opts): (Vec<&String>, Vec<&String>) = args.iter().partition(|a| !a.contains('='));
    let [il_out, rollouts, calibrate, connectome, controls] = dirs.as_slice() else { bail!("{usage}") };
    let (mut json_out, mut snapshot) = (None, None);
    for o in opts {
        match o.split_once('=') {
            Some(("json", v)) => json_out = Some(v.to_string()),
            Some(("snapshot", v)) => snapshot = Some(v.to_string()),
            _ => bail!("unknown option `{o}` ({usage})"),
        }
    }
    tch::set_num_threads(1);
    let il_out = Path::new(il_out.as_str());
    let info_path = il_out.join("il.json");
    let info: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&info_path).with_context(|| format!("reading {}", info_path.display()))?)
        .with_context(|| format!("{}: not JSON", info_path.display()))?;
    let train: IlParams = serde_json::from_value(info["train"].clone()).with_context(|| format!("{}: field `train`", info_path.display()))?;
    // Every held-out window, not the training run's subset.
    let p = IlParams { max_val_sequences: 0, ..train };
    let trained = Trained::open(il_out, "policy", Path::new(connectome.as_str()), Path::new(controls.as_str()))?;
    let mut pol = trained.load(il_out, "policy")?;
    let weights = match &snapshot {
        Some(dir) => format!("{} in {dir}", il::resume::restore_kept(Path::new(dir), pol.as_mut())?),
        None => "the instance's kept weights".to_string(),
    };
    let data = Dataset::read(Path::new(rollouts.as_str()))?;
    let cal = Calibration::read(Path::new(calibrate.as_str()))?;
    let joints = cal.action.joint_ranges.len();
    let act_dim = data.summary.act_dim;
    if joints > act_dim {
        bail!("{}: {joints} joint ranges for {act_dim} action dimensions", calibrate);
    }
    let scale = cal.action.unit_scales(act_dim - joints);
    let wins = il::validation_windows(&data, &p)?;
    let (overall, fits) = il::fit_by_command(pol.as_mut(), &data, &wins, &p, &scale)?;

    println!("{}: {weights}; {} held-out windows of {} steps, {}", il_out.display(), wins.len(), p.seq_len, trained.data_source("the expert's held-out episodes")?);
    let blocks: Vec<&String> = fits.first().map(|f| f.r2.keys().collect()).unwrap_or_default();
    print!("{:>12} {:>7} {:>8} {:>8} {:>3} {:>6}", "split", "v cm/s", "psi", "start", "eps", "steps");
    for b in &blocks {
        let b: String = b.chars().take(6).collect();
        print!(" {:>9} {:>11}", format!("R2 {b}"), format!("RMSE {b}"));
    }
    println!();
    for f in &fits {
        print!("{:>12} {:>7.2} {:>8.2} {:>8} {:>3} {:>6}", f.split, f.v_cm_s, f.psi_rad_s, f.start, f.episodes, f.steps);
        for b in &blocks {
            print!(" {:>9.3} {:>11.4}", f.r2.get(*b).copied().unwrap_or(f64::NAN), f.rmse.get(*b).copied().unwrap_or(f64::NAN));
        }
        println!();
    }
    println!("all: {}", overall.blocks.iter().map(|(k, b)| format!("{k} R2 {:.3} RMSE {:.4}", b.r2, b.rmse)).collect::<Vec<_>>().join(", "));
    if let Some(path) = json_out {
        let out = serde_json::json!({"il_out": il_out, "weights": weights, "windows": wins.len(), "fit_r2": overall.r2(), "fit_rmse": overall.rmse(), "fit_r2_by_command": fits});
        std::fs::write(&path, serde_json::to_string_pretty(&out)? + "\n").with_context(|| format!("writing {path}"))?;
    }
    Ok(())
}
