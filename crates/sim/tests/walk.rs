//! The walking task: observation layout, action mapping, reference geometry, and terminations
//! (including a numerical blow-up, which is reported, never a crash).

use flypipe_sim::walk::{default_obs_size, obs_layout, wrap, Command, EndReason, Reference, Segment, WalkConfig, WalkEnv};
use flypipe_sim::{Body, FlyConfig, NeuroMechFly, Physics};
use std::f64::consts::PI;
use std::path::PathBuf;

fn fly() -> NeuroMechFly {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    NeuroMechFly::build(&flypipe_sim::flygym_data_dir(&root).unwrap(), &FlyConfig::default(), &Physics::fast()).unwrap()
}

#[test]
fn reference_geometry() {
    let r = Reference::constant(Command { v: 10.0, psi: 0.0 }, [1.0, 2.0], PI / 2.0);
    let (p, h) = r.at(0.5);
    assert!((p[0] - 1.0).abs() < 1e-9 && (p[1] - 7.0).abs() < 1e-9 && h == PI / 2.0);
    // A full circle: radius v / psi, back at the start after 2 pi / psi.
    let r = Reference::constant(Command { v: 20.0, psi: 4.0 }, [0.0, 0.0], 0.3);
    let (p, h) = r.at(2.0 * PI / 4.0);
    assert!(p[0].abs() < 1e-9 && p[1].abs() < 1e-9 && (h - 0.3 - 2.0 * PI).abs() < 1e-9);
    let (q, _) = r.at(PI / 4.0); // half a turn: the opposite point, 2 radii away
    assert!(((q[0].powi(2) + q[1].powi(2)).sqrt() - 2.0 * 20.0 / 4.0).abs() < 1e-9);
    assert!((wrap(3.0 * PI) - PI).abs() < 1e-12 && (wrap(-0.5) + 0.5).abs() < 1e-12);
}

/// A schedule by hand: 0.5 s straight along +y at 10 mm/s, then a quarter circle to the left
/// at 20 mm/s and pi rad/s (0.5 s, radius 20 / pi), then straight again along -x.
#[test]
fn scheduled_reference() {
    let seg = |d: f64, v: f64, psi: f64| Segment { duration_s: d, cmd: Command { v, psi } };
    let r = Reference::scheduled(&[seg(0.5, 10.0, 0.0), seg(0.5, 20.0, PI), seg(0.5, 10.0, 0.0)], [1.0, 2.0], PI / 2.0);
    let close = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9;
    let (p, h) = r.at(0.5);
    assert!(close(p, [1.0, 7.0]) && (h - PI / 2.0).abs() < 1e-12, "{p:?} {h}");
    // The quarter circle ends one radius left and one radius ahead, heading -x.
    let rad = 20.0 / PI;
    let (p, h) = r.at(1.0);
    assert!(close(p, [1.0 - rad, 7.0 + rad]) && (h - PI).abs() < 1e-9, "{p:?} {h}");
    // Continuous at each switch, and the last segment holds beyond its duration.
    for t in [0.5, 1.0] {
        let (a, ha) = r.at(t - 1e-9);
        let (b, hb) = r.at(t + 1e-9);
        assert!((a[0] - b[0]).abs() < 1e-6 && (a[1] - b[1]).abs() < 1e-6 && (ha - hb).abs() < 1e-6);
    }
    let (p, _) = r.at(2.0);
    assert!(close(p, [1.0 - rad - 10.0, 7.0 + rad]), "{p:?}");
    assert_eq!(r.command_at(0.2), Command { v: 10.0, psi: 0.0 });
    assert_eq!(r.command_at(0.7), Command { v: 20.0, psi: PI });
    assert_eq!(r.first_command(), Command { v: 10.0, psi: 0.0 });
    // Over 1.5 s: mean speed (5 + 10 + 5) / 1.5, mean yaw rate (pi / 2) / 1.5.
    let m = r.mean_command(1.5);
    assert!((m.v - 20.0 / 1.5).abs() < 1e-12 && (m.psi - PI / 2.0 / 1.5).abs() < 1e-12, "{m:?}");
    // A horizon shorter than the schedule counts only what it covers.
    assert!((r.mean_command(0.25).v - 10.0).abs() < 1e-12);
    let c = Command { v: 7.0, psi: 0.3 };
    assert_eq!(Reference::constant(c, [0.0, 0.0], 0.0).mean_command(1.0), c);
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
