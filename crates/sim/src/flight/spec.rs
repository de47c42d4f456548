//! The flight set-up a dataset was made under (`flight.json` beside the flight rollouts): the
//! body, the task and the expert's gains, so that IL, PPO and evaluation rebuild the same world.

use super::body::{FlightBody, FlightConfig};
use super::controller::Gains;
use super::task::{FlightTask, REF_FRAMES};
use anyhow::{Context, Result};
use std::path::Path;

/// What the data source of every flight output says: never flybody.
pub const DATA_SOURCE: &str = "neuromechfly-fluid-flight-expert (NeuroMechFly with MuJoCo fluid forces, our wing-beat generator and flight controller; not flybody)";

/// The file name.
pub const FILE: &str = "flight.json";

/// Body, task and expert.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlightSpec {
    /// The flight body.
    pub body: FlightConfig,
    /// The task.
    pub task: FlightTask,
    /// The expert controller's gains.
    pub gains: Gains,
}

impl FlightSpec {
    /// Writes `dir/flight.json`.
    pub fn write(&self, dir: &Path) -> Result<()> {
        std::fs::write(dir.join(FILE), serde_json::to_string_pretty(self)? + "\n").with_context(|| format!("writing {}", dir.join(FILE).display()))
    }

    /// Reads `dir/flight.json`.
    pub fn read(dir: &Path) -> Result<FlightSpec> {
        let p = dir.join(FILE);
        let s = std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
        serde_json::from_str(&s).with_context(|| format!("{}: not a flight set-up", p.display()))
    }

    /// The body it names, from flygym's data files.
    pub fn build_body(&self, flygym_data_dir: &Path) -> Result<FlightBody> {
        FlightBody::build(flygym_data_dir, &self.body)
    }
}

/// The observation's blocks: (name, size, doc), in order; sizes add up to
/// [`super::task::OBS_DIM`].
pub fn obs_layout() -> Vec<(&'static str, usize, &'static str)> {
    vec![
        ("accelerometer", 3, "the thorax's proper acceleration over the last control step, thorax frame (mm/s^2)"),
        ("gyro", 3, "angular velocity, thorax frame (rad/s)"),
        ("velocimeter", 3, "linear velocity, thorax frame (mm/s)"),
        ("world_z", 3, "the world's z axis in the thorax frame"),
        ("wing_joint_positions", 6, "left yaw, roll, pitch, then right (rad)"),
        ("wing_joint_velocities", 6, "the same joints (rad/s)"),
        ("reference", REF_FRAMES * 7, "frames ahead: displacement from the centre of mass in the thorax frame (mm, 3) and orientation relative to the thorax (quaternion, 4)"),
    ]
}
