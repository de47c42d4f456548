//! The walking task: observation layout, action mapping, reference geometry, and terminations
//! (including a numerical blow-up, which is reported, never a crash).

use flypipe_sim::walk::{default_obs_size, obs_layout, wrap, Command, EndReason, Reference, WalkConfig, WalkEnv};
use flypipe_sim::{Body, FlyConfig, NeuroMechFly, Physics};
use std::f64::consts::PI;
use std::path::PathBuf;

fn fly() -> NeuroMechFly {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    NeuroMechFly::build(&flypipe_sim::flygym_data_dir(&root).unwrap(), &FlyConfig::default(), &Physics::fast()).unwrap()
}

#[test]
fn reference_geometry() {
    let r = Reference { cmd: Command { v: 10.0, psi: 0.0 }, p0: [1.0, 2.0], h0: PI / 2.0 };
    let (p, h) = r.at(0.5);
    assert!((p[0] - 1.0).abs() < 1e-9 && (p[1] - 7.0).abs() < 1e-9 && h == PI / 2.0);
    // A full circle: radius v / psi, back at the start after 2 pi / psi.
    let r = Reference { cmd: Command { v: 20.0, psi: 4.0 }, p0: [0.0, 0.0], h0: 0.3 };
    let (p, h) = r.at(2.0 * PI / 4.0);
    assert!(p[0].abs() < 1e-9 && p[1].abs() < 1e-9 && (h - 0.3 - 2.0 * PI).abs() < 1e-9);
    let (q, _) = r.at(PI / 4.0); // half a turn: the opposite point, 2 radii away
    assert!(((q[0].powi(2) + q[1].powi(2)).sqrt() - 2.0 * 20.0 / 4.0).abs() < 1e-9);
    assert!((wrap(3.0 * PI) - PI).abs() < 1e-12 && (wrap(-0.5) + 0.5).abs() < 1e-12);
}

#[test]
fn observation_action_and_terminations() {
    let fly = fly();
    let cfg = WalkConfig::default();
    assert_eq!(default_obs_size(), 224);
    assert_eq!(obs_layout(&cfg, 42, 6).len(), 10);
    let mut env = WalkEnv::new(&fly, cfg.clone(), fly.spawn(), Command { v: 10.0, psi: 0.0 });
    assert_eq!(env.n_substeps, 20);
    let o = env.observe();
    assert_eq!(o.len(), 224);
    assert!(o.iter().all(|x| x.is_finite()));
    // Reference frame k = 1 lies ahead of the fly on its forward axis: dx = v * 8 ms = 0.08 mm.
    let r0 = 224 - 64;
    assert!((o[r0] - 0.08).abs() < 1e-4 && o[r0 + 1].abs() < 1e-4 && (o[r0 + 3] - 1.0).abs() < 1e-6, "{:?}", &o[r0..r0 + 4]);
    // Action mapping round trip.
    let q: Vec<f64> = (0..42).map(|i| -1.0 + 0.05 * i as f64).collect();
    let a = env.normalise(&q, &[0.0, 1.0, 0.0, 1.0, 0.0, 1.0]);
    assert_eq!(a.len(), 48);
    env.step(&a);
    let l = fly.layout();
    for (i, &act) in l.joint_actuator.iter().enumerate() {
        assert!((env.data.ctrl()[act] - q[i]).abs() < 1e-12);
    }
    assert_eq!(env.data.ctrl()[l.adhesion_actuator[1]], 1.0);
    assert_eq!(env.data.ctrl()[l.adhesion_actuator[0]], 0.0);

    // A numerical blow-up ends the episode with `physics`, without panicking.
    let mut env = WalkEnv::new(&fly, cfg.clone(), fly.spawn(), Command { v: 10.0, psi: 0.0 });
    env.data.qvel_mut()[l.free_dof] = f64::NAN;
    let hold = env.normalise(&l.init_pose, &[0.0; 6]);
    let r = env.step(&hold);
    assert_eq!(env.done, Some(EndReason::Physics));
    assert_eq!(r, 0.0);
    assert!(!env.metrics().success && env.metrics().end_reason == "physics");

    // Upside down: flip.
    let mut d = fly.spawn();
    d.qpos_mut()[l.free_qpos + 2] = 3.0;
    d.qpos_mut()[l.free_qpos + 3..l.free_qpos + 7].copy_from_slice(&[0.0, 1.0, 0.0, 0.0]);
    d.forward();
    let mut env = WalkEnv::new(&fly, cfg.clone(), d, Command { v: 10.0, psi: 0.0 });
    env.step(&hold);
    assert_eq!(env.done, Some(EndReason::Flip));

    // Far from the reference: a reference that runs away at 10 m/s.
    let mut env = WalkEnv::new(&fly, cfg.clone(), fly.spawn(), Command { v: 1e4, psi: 0.0 });
    while env.done.is_none() {
        env.step(&hold);
    }
    assert_eq!(env.done, Some(EndReason::TooFar));
    assert!(env.metrics().length <= 2);

    // Time limit = success.
    let mut env = WalkEnv::new(&fly, WalkConfig { episode_steps: 3, max_distance: f64::INFINITY, min_height: -1.0, ..cfg }, fly.spawn(), Command { v: 0.0, psi: 0.0 });
    while env.done.is_none() {
        env.step(&hold);
    }
    assert_eq!(env.done, Some(EndReason::TimeLimit));
    assert!(env.metrics().success && env.metrics().length == 3);
}
