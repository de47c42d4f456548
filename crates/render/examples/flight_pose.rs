//! Renders the flight body at rest from the side and from the front, with a flight tuck given
//! as JSON (`[{"joint": "joint_LFFemur", "deg": -120}, ...]`; `[]` the tripod pose; none: ours,
//! `flight::body::flight_tuck`), to choose the tuck by eye; prints the rigid body's centre of
//! mass and inertia.
//! `cargo run --release -p flypipe-render --example flight_pose -- out_prefix '[...]'`.

use flypipe_render::{Camera, Snapshotter};
use flypipe_sim::flight::body::{FlightBody, FlightConfig};
use std::path::PathBuf;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let prefix = args.get(1).map(String::as_str).unwrap_or("flight_pose");
    let tuck = match args.get(2) {
        Some(j) => serde_json::from_str(j)?,
        None => flypipe_sim::flight::body::flight_tuck(),
    };
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let body = FlightBody::build(&flypipe_sim::flygym_data_dir(&root)?, &FlightConfig { leg_tuck: tuck, ..FlightConfig::default() })?;
    let data = body.data();
    let sub = data.subtree_com()[body.thorax];
    println!("mass {:.3e} g", body.mass());
    let m = &*body.model;
    // Joint-less bodies are fused into the thorax when the model compiles: the tuck moves the
    // one rigid body's centre of mass and inertia.
    println!("principal axes (quaternion in the thorax frame; about y alone when left and right mirror) {:.4?}", m.body_iquat()[body.thorax]);
    println!("centre of mass in the thorax frame (mm) {:.3?}, principal inertia (g mm^2) {}", m.body_ipos()[body.thorax], m.body_inertia()[body.thorax].map(|i| format!("{i:.4e}")).join(" "));
    let mut s = Snapshotter::new(&body.model, 400, 300)?;
    for (name, az, el) in [("side", 90.0, -10.0), ("front", 0.0, -10.0), ("below", 90.0, 60.0), ("ventral", 0.0, 80.0)] {
        let f = s.frame(data.qpos(), sub, 0.0, &Camera { distance: 6.0, azimuth_deg: az, elevation_deg: el })?;
        let out = format!("{prefix}_{name}.png");
        f.write_png(std::path::Path::new(&out))?;
        println!("{out} (fly coverage {:.3})", f.fly_coverage);
    }
    Ok(())
}
