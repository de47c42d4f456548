//! Smoke tests of the MuJoCo install: a falling box, and the NeuroMechFly body from flygym.

use flypipe_sim::Sim;
use std::path::PathBuf;

const BOX_ON_PLANE: &str = r#"
<mujoco model="box_on_plane">
  <option timestep="0.002" gravity="0 0 -9.81"/>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <body name="box" pos="0 0 1">
      <freejoint/>
      <geom name="box" type="box" size="0.1 0.1 0.1" mass="1"/>
    </body>
  </worldbody>
</mujoco>
"#;

#[test]
fn box_falls_and_rests_on_the_plane() {
    let mut sim = Sim::from_xml_str(BOX_ON_PLANE).unwrap();
    assert_eq!(sim.model().nbody(), 2, "world + box");
    assert_eq!(sim.data().qpos()[2], 1.0);
    sim.step_n(1000);
    assert!((sim.time() - 2.0).abs() < 1e-9, "time {}", sim.time());
    let qpos = sim.data().qpos();
    let qvel = sim.data().qvel();
    // The centre rests at the half-size above the plane (soft contacts allow ~1e-4 of overlap).
    assert!((qpos[2] - 0.1).abs() < 2e-3, "box centre at z = {}", qpos[2]);
    assert!(qpos[0].abs() < 1e-6 && qpos[1].abs() < 1e-6, "box slid to {:?}", &qpos[..2]);
    // Upright (quaternion w, x, y, z ~ identity) and at rest.
    assert!((qpos[3].abs() - 1.0).abs() < 1e-6, "box tilted: {:?}", &qpos[3..7]);
    let speed = qvel.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!(speed < 1e-3, "box still moving: |qvel| = {speed}");
    assert_eq!(sim.warning_count(), 0);
}

fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn flygym_data_dir() -> PathBuf {
    flypipe_sim::flygym_data_dir(&workspace_root()).unwrap()
}

#[test]
fn neuromechfly_xml_compiles_and_steps() {
    let xml = flypipe_sim::neuromechfly_xml(&flygym_data_dir());
    let mut sim = Sim::from_file(&xml).unwrap();
    let m = sim.model();
    // The raw flygym 1.2.1 file as compiled by MuJoCo 3.17.0: 56 bodies counting the world
    // body (55 fly segments), 87 hinges and no free joint, 69 geoms, no actuators. flygym's
    // run-time model (notes: nbody 57, njnt 88, nq 94, nv 93, ngeom 70, nu 48) adds one body
    // (the attachment frame carrying the free joint: +1 joint, +7 qpos, +6 dofs), the floor
    // geom and the actuators.
    let counts = (m.nbody(), m.njnt(), m.nq(), m.nv(), m.ngeom(), m.nu());
    println!("nbody {} njnt {} nq {} nv {} ngeom {} nu {}", counts.0, counts.1, counts.2, counts.3, counts.4, counts.5);
    assert_eq!(counts, (56, 87, 87, 87, 69, 0));
    assert_eq!(m.opt().timestep, 1e-4);
    sim.step_n(10);
    assert!((sim.time() - 1e-3).abs() < 1e-12, "time {}", sim.time());
    assert!(sim.data().qpos().iter().all(|x| x.is_finite()));
    assert_eq!(sim.warning_count(), 0);
}
