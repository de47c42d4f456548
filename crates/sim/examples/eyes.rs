//! Writes both eye images of the spawn pose at a few headings as raw RGB (`eyes_{yaw}.rgb`,
//! left then right, `render_px^2 * 3` bytes each) into the folder given, to look at the arena
//! through the eyes: `cargo run --release -p flypipe-sim --example eyes -- DIR [render_px]`.

use flypipe_sim::vision::{Eyes, VisionConfig};
use flypipe_sim::{Body, FlyConfig, NeuroMechFly, Physics};
use std::path::PathBuf;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let dir = PathBuf::from(args.get(1).map(String::as_str).unwrap_or("."));
    let px: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(32);
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let fly = NeuroMechFly::build(&flypipe_sim::flygym_data_dir(&root)?, &FlyConfig::default(), &Physics::from_file())?;
    let cfg = VisionConfig { enabled: true, render_px: px, out_px: 1, ..VisionConfig::default() };
    let mut eyes = Eyes::new(fly.model(), &cfg)?;
    for deg in [0, 90, 180, 270] {
        let mut d = fly.spawn();
        let q = fly.layout().free_qpos;
        let yaw = (deg as f64).to_radians();
        d.qpos_mut()[q + 3..q + 7].copy_from_slice(&[(yaw / 2.0).cos(), 0.0, 0.0, (yaw / 2.0).sin()]);
        d.forward();
        let [l, r] = eyes.rgb(&mut d)?;
        std::fs::write(dir.join(format!("eyes_{deg}.rgb")), [l, r].concat())?;
    }
    Ok(())
}
