//! Flight as PPO's environment (issue 38, stage 3): episodes reset themselves by a round robin
//! over the tasks, a flight that leaves the 2 cm is terminated and one that lasts the horizon
//! truncated, and a carried set of running episodes continues bit for bit in a new
//! environment.

use flypipe_rl::env::VecEnvironment;
use flypipe_rl::flight_env::FlightVecEnv;
use flypipe_sim::flight::body::{FlightBody, FlightConfig};
use flypipe_sim::flight::controller::Gains;
use flypipe_sim::flight::spec::FlightSpec;
use flypipe_sim::flight::task::{FlightCommand, FlightTask};
use std::path::PathBuf;

fn setup() -> (FlightBody, FlightSpec) {
    let dir = flypipe_sim::flygym_data_dir(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")).unwrap();
    let spec = FlightSpec { body: FlightConfig::default(), task: FlightTask { duration: 0.01, ..FlightTask::default() }, gains: Gains::default() };
    (FlightBody::build(&dir, &spec.body).unwrap(), spec)
}

#[test]
fn flight_episodes_reset_themselves_and_carry_over_bit_for_bit() {
    let (body, spec) = setup();
    let tasks = vec![FlightCommand { speed: 0.0, yaw_rate: 0.0 }, FlightCommand { speed: 200.0, yaw_rate: 0.0 }];
    let mut env = FlightVecEnv::new(&body, &spec, tasks.clone(), 2, 9).unwrap();
    let horizon = 50; // 0.01 s at 2e-4 s
    // The nominal stroke (action 0) stays within the 2 cm over the short horizon.
    let zero = vec![0.0f32; 14];
    let mut ends = 0;
    for t in 0..horizon {
        let tr = env.step(&zero).unwrap();
        if t + 1 < horizon {
            assert!(tr.ended.iter().all(Option::is_none), "step {t}");
        } else {
            assert!(tr.truncated.iter().all(|&x| x) && tr.terminated.iter().all(|&x| !x), "the horizon truncates");
            assert!(tr.final_obs.iter().all(Option::is_some));
            ends += tr.ended.iter().flatten().filter(|e| e.success && e.length == horizon).count();
        }
        assert!(tr.teacher.as_ref().unwrap().iter().any(|&x| x != 0.0), "the expert's labels ride along");
    }
    assert_eq!(ends, 2);
    // Some steps into the second episodes, carry; a fresh env restores and steps on identically.
    let a: Vec<f32> = (0..14).map(|k| 0.3 * ((k as f32) * 0.7).sin()).collect();
    for _ in 0..17 {
        env.step(&a).unwrap();
    }
    let carry = env.carry().unwrap();
    let mut other = FlightVecEnv::new(&body, &spec, tasks.clone(), 2, 9).unwrap();
    other.restore(&carry).unwrap();
    assert_eq!(other.observe(), env.observe());
    for _ in 0..40 {
        let (x, y) = (env.step(&a).unwrap(), other.step(&a).unwrap());
        assert_eq!(x.obs.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), y.obs.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
        assert_eq!(x.reward, y.reward);
        assert_eq!(x.terminated, y.terminated);
    }
    // Another seed is another environment: the restore refuses it.
    let mut wrong = FlightVecEnv::new(&body, &spec, tasks, 2, 10).unwrap();
    let e = wrong.restore(&carry).unwrap_err().to_string();
    assert!(e.contains("not the same environment"), "{e}");
}
