//! Writes inputs for timing one `il` instance at demo size without the physics stages: the
//! synthetic demo connectome (2,000 neurons, through the real synthetic -> connectome ->
//! controls code) and a TEST dataset of the real shape (obs 224, act 48; 48 episodes x 500
//! steps, the rollouts stage's demo defaults) from a fixed tanh teacher. Labelled test data.
//!
//! `cargo run --release -p stage-il --example demo_inputs -- DIR` -> DIR/{connectome,controls,rollouts}

use flypipe_connectome::pipeline::{self, ConnectomeParams, ControlsParams};
use flypipe_connectome::synthetic::{FeatherCompression, Format, SyntheticParams};
use flypipe_dataset::Demonstrations;
use std::path::PathBuf;

fn main() -> anyhow::Result<()> {
    let root = PathBuf::from(std::env::args().nth(1).expect("usage: demo_inputs DIR"));
    let p = SyntheticParams { neurons: 2000, formats: vec![Format::Feather], feather_compression: FeatherCompression::Lz4, ..Default::default() };
    pipeline::synthetic_stage(&root.join("synthetic"), &p)?;
    pipeline::connectome_stage(&root.join("synthetic"), &root.join("connectome"), &ConnectomeParams::default())?;
    pipeline::controls_stage(&root.join("connectome"), &root.join("controls"), &ControlsParams::default())?;
    let (od, ad, eps, len) = (224usize, 48usize, 48usize, 500usize);
    let spec = Demonstrations { obs_dim: od, act_dim: ad, episodes: eps, len, start: "walking", control_dt: 0.002, data_source: "test teacher", obs_doc: "test data", heldout: eps / 5 };
    let data = spec.build(|e, t| {
        let o: Vec<f32> = (0..od).map(|i| ((0.02 + 0.001 * i as f32) * t as f32 + 0.3 * e as f32 + i as f32).sin()).collect();
        let mean: Vec<f32> = (0..ad).map(|k| ((0..od).step_by(7).map(|i| ((k * od + i) as f32 * 0.37).sin() * o[i]).sum::<f32>() * 0.3).tanh()).collect();
        (o, mean, vec![0.05; ad])
    });
    std::fs::create_dir_all(root.join("rollouts"))?;
    data.write(&root.join("rollouts"))?;
    println!("wrote {}", root.display());
    Ok(())
}
