//! Speed and expert gait under physics variants: `cargo run -p flypipe-sim --release --example physics_variants`.
use flypipe_sim::expert::ExpertConfig;
use flypipe_sim::rollout::{run_episode, Drive, EpisodeConfig, StartKind};
use flypipe_sim::steps::PreprogrammedSteps;
use flypipe_sim::walk::{Command, WalkConfig};
use flypipe_sim::{FlyConfig, NeuroMechFly, Physics};
fn main() {
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = flypipe_sim::flygym_data_dir(&root).unwrap();
    let steps = PreprogrammedSteps::load(&dir).unwrap();
    let f = Physics::from_file();
    let variants = vec![
        ("file", f.clone()),
        ("noslip0", Physics { noslip_iterations: 0, ..f.clone() }),
        ("it100_tol1e-8", Physics { iterations: 100, tolerance: 1e-8, ..f.clone() }),
        ("noslip0_it100", Physics { noslip_iterations: 0, iterations: 100, tolerance: 1e-8, ..f.clone() }),
        ("dt2e-4_noslip0_it100", Physics { timestep: 2e-4, noslip_iterations: 0, iterations: 100, tolerance: 1e-8, ..f.clone() }),
    ];
    let walk = WalkConfig { episode_steps: 250, max_distance: f64::INFINITY, ..WalkConfig::default() };
    for (name, ph) in variants {
        let fly = NeuroMechFly::build(&dir, &FlyConfig::default(), &ph).unwrap();
        for drive in [[1.0, 1.0], [1.2, 0.4]] {
            let t = std::time::Instant::now();
            let r = run_episode(&fly, &steps, &walk, &ExpertConfig::default(), &EpisodeConfig::default(), Command { v: 0.0, psi: 0.0 }, Drive::Fixed(drive), StartKind::Walking, 5);
            let m = &r.metrics;
            println!("{name:22} drive {drive:?}: {:.2} cm/s {:.2} rad/s ok {} in {:.1} s", m.forward_speed_cm_s, m.yaw_rate_rad_s, m.success, t.elapsed().as_secs_f64());
        }
    }
}
