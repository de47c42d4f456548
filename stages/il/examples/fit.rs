//! The held-out fit of a finished `il` instance per command and start, on every held-out
//! window of its dataset (the stage's `fit_r2_by_command` uses the validation windows it
//! trained with, a subset where `il.train.max_val_sequences` > 0): R^2 of the kept policy's
//! mean action against the expert's, per action block, joint targets in radians, and the RMSE
//! it implies (rad for the joints). Where a
//! closed-loop miss has a good open-loop fit, the states the policy reaches are what differs
//! (compounding error); where the fit itself is poor, the model has not learned that command.
//! Nothing in the cache is written.
//!
//! ```text
//! cargo run --release -p stage-il --example fit -- IL_OUT ROLLOUTS CALIBRATE CONNECTOME CONTROLS [json=FILE]
//! ```
//!
//! The folders are the instance's and its inputs' output folders (`./flypipe show
//! 'il[model=mlp,seed=1]'` lists them).

use anyhow::{bail, Context, Result};
use flypipe_dataset::Dataset;
use flypipe_nn::checkpoint::Trained;
use flypipe_nn::il::{self, IlParams};
use flypipe_sim::calibrate::Calibration;
use std::path::Path;

fn main() -> Result<()> {
    let usage = "usage: fit IL_OUT ROLLOUTS CALIBRATE CONNECTOME CONTROLS [json=FILE]";
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (dirs, opts): (Vec<&String>, Vec<&String>) = args.iter().partition(|a| !a.contains('='));
    let [il_out, rollouts, calibrate, connectome, controls] = dirs.as_slice() else { bail!("{usage}") };
    let mut json_out = None;
    for o in opts {
        match o.split_once('=') {
            Some(("json", v)) => json_out = Some(v.to_string()),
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
    let data = Dataset::read(Path::new(rollouts.as_str()))?;
    let cal = Calibration::read(Path::new(calibrate.as_str()))?;
    let joints = cal.action.joint_ranges.len();
    let act_dim = data.summary.act_dim;
    if joints > act_dim {
        bail!("{}: {joints} joint ranges for {act_dim} action dimensions", calibrate);
    }
    // Joint targets: rad per normalised unit (half the range); adhesion levels: 0.5 per unit.
    let scale: Vec<f64> = cal.action.joint_ranges.iter().map(|r| 0.5 * (r[1] - r[0])).chain(std::iter::repeat_n(0.5, act_dim - joints)).collect();
    let wins = il::validation_windows(&data, &p)?;
    let fits = il::fit_by_command(pol.as_mut(), &data, &wins, &p, &scale)?;
    // RMSE per group and block (joint targets in rad): (1 - R^2) x the group's SST about its own
    // means, per step and dimension. R^2 alone misleads across commands: a slow gait's smaller
    // excursions lower it at the same error.
    let by_id: std::collections::HashMap<i32, &flypipe_dataset::Episode> = data.episodes.iter().map(|e| (e.episode, e)).collect();
    let ad = act_dim;
    let rmse: Vec<std::collections::BTreeMap<String, f64>> = fits
        .iter()
        .map(|f| {
            let rows: Vec<usize> = wins
                .iter()
                .filter(|w| {
                    let e = by_id[&data.steps.episode[w.start]];
                    e.split == f.split && e.start == f.start && ((e.cmd_speed as f64) / 10.0 - f.v_cm_s).abs() < 1e-4 && (e.cmd_yaw_rate as f64 - f.psi_rad_s).abs() < 1e-4
                })
                .flat_map(|w| w.start..w.start + p.seq_len)
                .collect();
            let mut d0 = 0;
            let mut out = std::collections::BTreeMap::new();
            for b in &data.summary.act_layout {
                let mut sst = 0.0;
                for d in d0..d0 + b.size {
                    let v = |r: usize| data.steps.expert_mean[r * ad + d] as f64 * scale[d];
                    let mean = rows.iter().map(|&r| v(r)).sum::<f64>() / rows.len() as f64;
                    sst += rows.iter().map(|&r| (v(r) - mean).powi(2)).sum::<f64>();
                }
                let r2 = f.r2.get(&b.name).copied().unwrap_or(f64::NAN);
                out.insert(b.name.clone(), ((1.0 - r2) * sst / (rows.len() * b.size) as f64).sqrt());
                d0 += b.size;
            }
            out
        })
        .collect();
    let overall = il::fit_by_block(pol.as_mut(), &data, &wins, &p, &scale)?;

    println!("{}: {} held-out windows of {} steps, {}", il_out.display(), wins.len(), p.seq_len, trained.data_source("the expert's held-out episodes")?);
    let blocks: Vec<&String> = fits.first().map(|f| f.r2.keys().collect()).unwrap_or_default();
    print!("{:>12} {:>7} {:>8} {:>8} {:>3} {:>6}", "split", "v cm/s", "psi", "start", "eps", "steps");
    for b in &blocks {
        let b: String = b.chars().take(6).collect();
        print!(" {:>9} {:>11}", format!("R2 {b}"), format!("RMSE {b}"));
    }
    println!();
    for (f, e) in fits.iter().zip(&rmse) {
        print!("{:>12} {:>7.2} {:>8.2} {:>8} {:>3} {:>6}", f.split, f.v_cm_s, f.psi_rad_s, f.start, f.episodes, f.steps);
        for b in &blocks {
            print!(" {:>9.3} {:>11.4}", f.r2.get(*b).copied().unwrap_or(f64::NAN), e.get(*b).copied().unwrap_or(f64::NAN));
        }
        println!();
    }
    println!("all: {}", overall.iter().map(|(k, v)| format!("{k} {v:.3}")).collect::<Vec<_>>().join(", "));
    if let Some(path) = json_out {
        let out = serde_json::json!({"il_out": il_out, "windows": wins.len(), "fit_r2": overall.into_iter().collect::<std::collections::BTreeMap<_, _>>(), "fit_r2_by_command": fits, "rmse_by_command": rmse});
        std::fs::write(&path, serde_json::to_string_pretty(&out)? + "\n").with_context(|| format!("writing {path}"))?;
    }
    Ok(())
}
