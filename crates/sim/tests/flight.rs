//! Flight, stage 1 (issue 38): the NeuroMechFly body with wing joints and MuJoCo's ellipsoid
//! fluid model. The tuned stroke holds the body up (lift within 10% of its weight on a body held
//! in place) with no large thrust or pitch torque; flybody's own template lifts much less on
//! this body; wings held still make no force; a left-right amplitude difference yaws the body
//! toward the weaker wing. Numbers and their commands: docs/findings/flight.md.

use flypipe_sim::flight::body::{FlightBody, FlightConfig};
use flypipe_sim::flight::forces::mean_wrench;
use flypipe_sim::flight::wingbeat::{Stroke, WingBeat, BEAT_HZ};
use std::path::PathBuf;

fn body() -> FlightBody {
    let dir = flypipe_sim::flygym_data_dir(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")).unwrap();
    FlightBody::build(&dir, &FlightConfig::default()).unwrap()
}

#[test]
fn the_body_has_the_flys_mass_and_wings() {
    let b = body();
    // NeuroMechFly's 1.03 mg with flybody's 8 ug wings (a fly: about 1 mg).
    assert!((0.9e-3..1.2e-3).contains(&b.mass()), "mass {} g", b.mass());
    for (m, inertia, com) in b.wings() {
        assert_eq!(m, 8e-6, "the wing's mass is its inertial box's (the ellipsoid and mesh are massless)");
        assert!(inertia.iter().all(|&i| i > 0.0) && (1.0..2.0).contains(&com), "{inertia:?} {com}");
    }
    assert_eq!((b.model.opt().timestep, b.model.nu()), (5e-5, 6));
}

#[test]
fn the_tuned_stroke_holds_the_body_up_and_flybodys_lifts_less() {
    let b = body();
    let tuned = mean_wrench(&b, &WingBeat::symmetric(Stroke::TUNED, BEAT_HZ), 4, 6).unwrap();
    let w = tuned.wrench;
    assert!((0.9..1.1).contains(&w.lift), "tuned lift / weight {}", w.lift);
    assert!(w.thrust.abs() < 0.1 && w.pitch.abs() < 0.1 && w.side.abs() < 0.02, "{w:?}");
    assert!(tuned.tracking_rms.iter().all(|&e| e < 0.05), "the servo follows the template: {:?}", tuned.tracking_rms);
    assert!(tuned.overrun < 0.02, "the tuned template stays within the joint ranges: {}", tuned.overrun);
    let flybody = mean_wrench(&b, &WingBeat::symmetric(Stroke::FLYBODY, BEAT_HZ), 4, 6).unwrap().wrench;
    assert!((0.3..0.8).contains(&flybody.lift), "flybody's template: lift / weight {}", flybody.lift);
}

#[test]
fn still_wings_make_no_force_and_a_weaker_right_wing_turns_right() {
    let b = body();
    let still = mean_wrench(&b, &WingBeat::symmetric(Stroke::TUNED, 0.0), 1, 1).unwrap().wrench;
    assert!([still.lift, still.thrust, still.side, still.roll, still.pitch, still.yaw].iter().all(|x| x.abs() < 1e-3), "{still:?}");
    let mut beat = WingBeat::symmetric(Stroke::TUNED, BEAT_HZ);
    beat.left = Stroke::TUNED.scaled(1.1);
    beat.right = Stroke::TUNED.scaled(0.9);
    let turn = mean_wrench(&b, &beat, 4, 4).unwrap().wrench;
    assert!(turn.yaw < -0.05 && turn.roll > 0.02, "more stroke on the left: nose right (yaw < 0), roll right-down (roll > 0): {turn:?}");
}

#[test]
fn the_expert_holds_hover_and_straight_flight_and_open_loop_does_not() {
    use flypipe_sim::flight::controller::Gains;
    use flypipe_sim::flight::episode::run;
    use flypipe_sim::flight::task::{FlightCommand, FlightTask};
    let b = body();
    let task = FlightTask::default();
    // Hover, 10 cm/s and the paper's 20 cm/s straight flight.
    for speed in [0.0, 100.0, 200.0] {
        for seed in [1000, 1001] {
            let m = run(&b, &Gains::default(), &task, FlightCommand { speed, yaw_rate: 0.0 }, seed).unwrap();
            assert!(m.success && m.flown > 0.59, "{speed} mm/s, seed {seed}: {m:?}");
            assert!(m.height_error < 0.5 && m.distance_max < task.max_distance && m.heading_error_deg < 15.0 && (m.speed_late - speed).abs() < 30.0, "{speed} mm/s, seed {seed}: {m:?}");
        }
    }
    // Without feedback the body tumbles and falls out of the reference's 2 cm well before 0.6 s.
    let zero = Gains { pitch: [0.0; 3], height: [0.0; 3], roll: [0.0; 2], yaw: [0.0; 3], speed: [0.0; 2], ..Gains::default() };
    let open = run(&b, &zero, &FlightTask { tracking: [0.0, 0.0], ..task }, FlightCommand { speed: 0.0, yaw_rate: 0.0 }, 1000).unwrap();
    assert!(!open.success && open.flown < 0.3, "{open:?}");
}

#[test]
fn the_observation_has_the_bodys_parts_and_the_reward_follows_the_reference() {
    use flypipe_sim::flight::controller::Gains;
    use flypipe_sim::flight::episode::run_with;
    use flypipe_sim::flight::task::{reward, FlightCommand, FlightTask, OBS_DIM};
    let b = body();
    let task = FlightTask::default();
    let mut steps = 0usize;
    let m = run_with(&b, &Gains::default(), &task, FlightCommand { speed: 100.0, yaw_rate: 0.0 }, 1000, |obs, r| {
        assert_eq!(obs.len(), OBS_DIM);
        assert!(obs.iter().all(|x| x.is_finite()) && (0.0..=1.0).contains(&r));
        // The world's z axis in the thorax frame, pitched nose up by about 47.5 deg (the body
        // swings by tens of degrees): about (sin, 0, cos).
        assert!((0.3..0.95).contains(&obs[9]) && (0.3..0.95).contains(&obs[11]) && obs[10].abs() < 0.4, "{:?}", &obs[9..12]);
        steps += 1;
    })
    .unwrap();
    assert_eq!((OBS_DIM, steps), (66, 3000));
    assert!(m.reward_mean > 0.2, "a flight within a few mm of the reference is rewarded: {m:?}");
    // flybody's tolerances: 0.1 at the margins, 1 on the reference.
    assert!((reward(4.0, 0.0, &task) - 0.1).abs() < 1e-12 && (reward(0.0, 0.5, &task) - 0.1).abs() < 1e-12 && reward(0.0, 0.0, &task) == 1.0);
}

/// The policy's action interface (stage 3): the expert's labels, replayed as actions from the
/// same start, fly the same flight (they differ from the expert's own beat only by f32
/// rounding), and a null action (the nominal stroke, no feedback) leaves the 2 cm.
#[test]
fn the_experts_labels_replayed_as_actions_fly_as_the_expert() {
    use flypipe_sim::flight::controller::Gains;
    use flypipe_sim::flight::episode::{Drive, FlightEpisode};
    use flypipe_sim::flight::task::{FlightCommand, FlightTask};
    let b = body();
    let task = FlightTask { duration: 0.15, ..FlightTask::default() };
    let cmd = FlightCommand { speed: 200.0, yaw_rate: 0.0 };
    let mut expert = FlightEpisode::new(&b, &Gains::default(), &task, cmd, 7).unwrap();
    let mut labels = Vec::new();
    while !expert.done() {
        labels.push(expert.step(Drive::Expert).unwrap().label);
    }
    assert_eq!(labels.len(), expert.horizon());
    assert!(labels.iter().flatten().all(|x| x.abs() <= 1.0 + 1e-6), "the expert's actions lie in [-1, 1]");
    let mut replay = FlightEpisode::new(&b, &Gains::default(), &task, cmd, 7).unwrap();
    for a in &labels {
        replay.step(Drive::Action(a)).unwrap();
    }
    let (e, r) = (expert.metrics(), replay.metrics());
    assert!(e.success && r.success, "{e:?} {r:?}");
    let end = |ep: &FlightEpisode| ep.trace.last().unwrap().com;
    let gap: f64 = (0..3).map(|i| (end(&expert)[i] - end(&replay)[i]).powi(2)).sum::<f64>().sqrt();
    assert!(gap < 0.05, "the replay ends {gap} mm from the expert");
    let mut null = FlightEpisode::new(&b, &Gains::default(), &FlightTask { duration: 0.6, ..task }, cmd, 7).unwrap();
    while !null.done() {
        null.step(Drive::Action(&[0.0; 7])).unwrap();
    }
    assert!(!null.metrics().success, "the nominal stroke without feedback flies off: {:?}", null.metrics());
}
