//! Writes inputs for timing one `il` instance at demo size without the physics stages: the
//! synthetic demo connectome (2,000 neurons, through the real synthetic -> connectome ->
//! controls code) and a TEST dataset of the real shape (obs 224, act 48; 48 episodes x 500
//! steps, the rollouts stage's demo defaults) from a fixed tanh teacher. Labelled test data.
//!
//! `cargo run --release -p stage-il --example demo_inputs -- DIR` -> DIR/{connectome,controls,rollouts}

use flypipe_connectome::pipeline::{self, ConnectomeParams, ControlsParams};
use flypipe_connectome::synthetic::{FeatherCompression, Format, SyntheticParams};
use flypipe_dataset::{Dataset, Episode, ObsField, Steps, Summary};
use std::path::PathBuf;

fn main() -> anyhow::Result<()> {
    let root = PathBuf::from(std::env::args().nth(1).expect("usage: demo_inputs DIR"));
    let p = SyntheticParams { neurons: 2000, formats: vec![Format::Feather], feather_compression: FeatherCompression::Lz4, ..Default::default() };
    pipeline::synthetic_stage(&root.join("synthetic"), &p)?;
    pipeline::connectome_stage(&root.join("synthetic"), &root.join("connectome"), &ConnectomeParams::default())?;
    pipeline::controls_stage(&root.join("connectome"), &root.join("controls"), &ControlsParams::default())?;
    let (od, ad, eps, len) = (224usize, 48usize, 48usize, 500usize);
    let mut s = Steps::default();
    let mut episodes = vec![];
    for e in 0..eps {
        for t in 0..len {
            let o: Vec<f32> = (0..od).map(|i| ((0.02 + 0.001 * i as f32) * t as f32 + 0.3 * e as f32 + i as f32).sin()).collect();
            for k in 0..ad {
                let z: f32 = (0..od).step_by(7).map(|i| ((k * od + i) as f32 * 0.37).sin() * o[i]).sum::<f32>() * 0.3;
                s.expert_mean.push(z.tanh());
                s.expert_std.push(0.05);
                s.action.push(z.tanh());
            }
            s.obs.extend(o);
            s.episode.push(e as i32);
            s.step.push(t as i32);
            s.reward.push(0.0);
            s.cmd_speed.push(0.0);
            s.cmd_yaw_rate.push(0.0);
            s.start.push("walking".into());
        }
        episodes.push(Episode {
            episode: e as i32, seed: 0, cmd_speed: 0.0, cmd_yaw_rate: 0.0, start: "walking".into(), length: len as i32, success: true,
            kept: true, drop_reason: String::new(), angle_error_deg: 0.0, position_error_mm: 0.0, forward_speed_mm_s: 0.0,
            yaw_rate_rad_s: 0.0, episode_return: 0.0,
        });
    }
    let summary = Summary {
        obs_dim: od, act_dim: ad, obs_layout: vec![ObsField { name: "sines".into(), size: od, doc: "test data".into() }],
        control_dt: 0.002, episodes_run: eps, episodes_kept: eps, dropped: Default::default(), steps: eps * len,
        data_source: "test teacher".into(),
    };
    std::fs::create_dir_all(root.join("rollouts"))?;
    Dataset { summary, steps: s, episodes }.write(&root.join("rollouts"))?;
    println!("wrote {}", root.display());
    Ok(())
}
