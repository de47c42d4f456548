//! MuJoCo physics for flypipe, through `mujoco-rs` (MuJoCo 3.17.0).
//!
//! - the body: [`body`] (the [`Body`] trait, [`Physics`] settings), [`neuromechfly`] (flygym's
//!   NeuroMechFly), [`pickle`] (flygym's data files), [`steps`] (preprogrammed steps);
//! - the expert: [`cpg`], [`expert`] (the hybrid turning controller), [`calibrate`] (drive map
//!   and tracking loop), [`rollout`] (expert episodes for the dataset);
//! - the task: [`walk`] (one walking episode: observation, reward, terminations), [`metrics`]
//!   (what an episode measured, over the steps survived and over the evaluation horizon),
//!   [`action`] (the per-joint ranges the normalised action maps onto),
//!   [`start_bank`] (start states captured once, so a reset simulates nothing), [`vec_env`]
//!   (N episodes stepped together in parallel, with the expert as an optional teacher and
//!   auto-reset: what a learned policy and PPO drive), [`world`] (the dataset's task set-up,
//!   `env.json`, rebuilt into a body, teacher and start bank for the `il` and `ppo` stages),
//!   [`vision`] (the eye cameras, the arena they see and the eye images);
//! - flight: [`flight`] (the NeuroMechFly body with wing joints and MuJoCo's fluid forces, the
//!   wing-beat generator, the mean wrench of a beat);
//! - plumbing: [`par`] (deterministic parallel map), [`rng`] (seeded SplitMix64), and [`Sim`],
//!   a bare MJCF model plus state.
//!
//! Every entry point first calls [`init`], which stops MuJoCo from writing `MUJOCO_LOG.TXT` into
//! the working directory (warnings still go to the console).

#![deny(missing_docs)]

use anyhow::{Context, Result};
use mujoco_rs::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Once};

pub use mujoco_rs;

pub mod action;
pub mod body;
pub mod calibrate;
pub mod cpg;
pub mod expert;
pub mod flight;
pub mod metrics;
pub mod neuromechfly;
pub mod par;
pub mod pickle;
pub mod rng;
pub mod rollout;
pub mod start_bank;
pub mod steps;
pub mod tracking;
pub mod vec_env;
pub mod vision;
pub mod walk;
pub mod world;

pub use body::{Body, BodyLayout, Data, Physics, LEGS};
pub use neuromechfly::{FlyConfig, NeuroMechFly};

/// The NeuroMechFly body shipped by flygym 1.2.1, relative to its `data/` folder.
pub const NEUROMECHFLY_XML: &str = "mjcf/neuromechfly_seqik_kinorder_ypr.xml";

/// Path of the NeuroMechFly MJCF below a flygym `data/` folder (`flygym_data_dir` in
/// `.flypipe/paths.json`).
pub fn neuromechfly_xml(flygym_data_dir: &Path) -> PathBuf {
    flygym_data_dir.join(NEUROMECHFLY_XML)
}

/// `flygym_data_dir` from `<project>/.flypipe/paths.json` (written by scripts/setup.sh).
pub fn flygym_data_dir(project_dir: &Path) -> Result<PathBuf> {
    let p = project_dir.join(".flypipe/paths.json");
    let text = std::fs::read_to_string(&p).with_context(|| format!("reading {} (run scripts/setup.sh)", p.display()))?;
    let v: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("parsing {}", p.display()))?;
    let d = v["flygym_data_dir"].as_str().ok_or_else(|| anyhow::anyhow!("{}: no flygym_data_dir", p.display()))?;
    Ok(PathBuf::from(d))
}

static INIT: Once = Once::new();

/// Process-wide MuJoCo setup, done once: turn off MuJoCo's log file (`MUJOCO_LOG.TXT` in the
/// working directory); console output stays on. Called by every loader here; call it yourself
/// before using `mujoco_rs` directly.
pub fn init() {
    INIT.call_once(|| {
        // SAFETY: the configuration is a MuJoCo global. Every flypipe path into MuJoCo goes
        // through this Once first, so no other thread is inside MuJoCo while it is written.
        unsafe { set_log_config(log_config().with_logto_file(false)) };
    });
}

/// A compiled model and one simulation state on it.
pub struct Sim {
    data: MjData<Arc<MjModel>>,
}

impl Sim {
    /// Compile the MJCF file at `path` (relative asset paths resolve against its folder).
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        Ok(Self::from_model(load_file(path)?))
    }

    /// Compile an MJCF document held in a string (it must not reference files on disk by
    /// relative path).
    pub fn from_xml_str(xml: &str) -> Result<Self> {
        Ok(Self::from_model(load_str(xml)?))
    }

    /// A fresh state (the model's defaults: `qpos0`, zero velocity, time 0) for `model`.
    pub fn from_model(model: Arc<MjModel>) -> Self {
        Self { data: MjData::new(model) }
    }

    /// The compiled model.
    pub fn model(&self) -> &MjModel {
        self.data.model()
    }

    /// The simulation state.
    pub fn data(&self) -> &MjData<Arc<MjModel>> {
        &self.data
    }

    /// The simulation state, mutable (controls, `qpos`, ...).
    pub fn data_mut(&mut self) -> &mut MjData<Arc<MjModel>> {
        &mut self.data
    }

    /// Advance by one physics step (`mj_step`).
    pub fn step(&mut self) {
        self.data.step();
    }

    /// Advance by `n` physics steps.
    pub fn step_n(&mut self, n: usize) {
        for _ in 0..n {
            self.data.step();
        }
    }

    /// Simulation time in seconds.
    pub fn time(&self) -> f64 {
        self.data.time()
    }

    /// Total number of warnings MuJoCo raised on this state so far (all kinds: instability,
    /// contact/constraint buffer overflows, bad qacc, ...).
    pub fn warning_count(&self) -> i64 {
        self.data.ffi().warning.iter().map(|w| w.number as i64).sum()
    }
}

/// Compile the MJCF file at `path`.
pub fn load_file(path: &Path) -> Result<Arc<MjModel>> {
    init();
    let model = MjModel::from_xml(path)
        .map_err(|e| anyhow::anyhow!("{e:?}"))
        .with_context(|| format!("MuJoCo could not load {}", path.display()))?;
    Ok(Arc::new(model))
}

/// Compile an MJCF document held in a string.
pub fn load_str(xml: &str) -> Result<Arc<MjModel>> {
    init();
    let model = MjModel::from_xml_string(xml)
        .map_err(|e| anyhow::anyhow!("{e:?}"))
        .context("MuJoCo could not load the MJCF string")?;
    Ok(Arc::new(model))
}
