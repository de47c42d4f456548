//! Renders the body's spawn pose to a PNG: a check that offscreen rendering works on this
//! machine. `cargo run --release -p flypipe-render --example pose -- out.png [width height]`.

use flypipe_render::{Camera, Snapshotter};
use flypipe_sim::{Body, FlyConfig, NeuroMechFly, Physics};
use std::path::PathBuf;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let out = PathBuf::from(args.get(1).map(String::as_str).unwrap_or("pose.png"));
    let w: u32 = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(320);
    let h: u32 = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(240);
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let fly = NeuroMechFly::build(&flypipe_sim::flygym_data_dir(&root)?, &FlyConfig::default(), &Physics::fast())?;
    let data = fly.spawn();
    let thorax = data.site_xpos()[fly.layout().thorax_site];
    let mut s = Snapshotter::new(fly.model(), w, h)?;
    let f = s.frame(data.qpos(), thorax, 0.0, &Camera { distance: 6.0, azimuth_deg: 120.0, elevation_deg: -25.0 })?;
    f.write_png(&out)?;
    println!("{} ({w} x {h}, fly coverage {:.3})", out.display(), f.fly_coverage);
    Ok(())
}
