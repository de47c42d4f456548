//! The walking world a learned policy is put into, rebuilt exactly as the expert data were
//! made: [`EnvSpec`] is what the `rollouts` stage writes next to its dataset (`env.json`), and
//! [`World`] builds from it and the calibration the body (with the calibrated action
//! interface), the expert teacher, the tasks and a [`StartBank`], and hands out [`VecEnv`]s.
//! The `il` stage (closed-loop validation, DAgger) and the `ppo` stage both go through it, so
//! the two cannot drift apart.

use crate::calibrate::{Calibration, DriveInverse, TrackingGains};
use crate::expert::ExpertConfig;
use crate::rollout::{EpisodeConfig, StartKind};
use crate::start_bank::StartBank;
use crate::steps::PreprogrammedSteps;
use crate::vec_env::{AutoReset, Task, VecEnv};
use crate::walk::{obs_layout, Command, WalkConfig};
use crate::{Body, FlyConfig, NeuroMechFly, Physics};
use anyhow::{Context, Result};
use std::path::Path;
use std::sync::Arc;

/// The task set-up the expert data were rolled out under (`env.json` in a dataset folder).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvSpec {
    /// Physics options of the body.
    pub physics: Physics,
    /// The walking task (observation, reward, terminations).
    pub walk: WalkConfig,
    /// Settle and warm-up before an episode.
    pub episode: EpisodeConfig,
    /// The expert's tracking loop.
    pub tracking: TrackingGains,
    /// The Gaussian teacher's std (normalised action units).
    pub action_std: f64,
    /// How episodes start.
    pub starts: Vec<StartKind>,
    /// Turning commands are also used mirrored (psi -> -psi).
    pub mirror_turns: bool,
}

impl EnvSpec {
    /// The file name in a dataset folder.
    pub const FILE: &'static str = "env.json";

    /// Reads `env.json` from a dataset folder.
    pub fn read(dir: &Path) -> Result<EnvSpec> {
        let p = dir.join(Self::FILE);
        let t = std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
        serde_json::from_str(&t).with_context(|| format!("parsing {}", p.display()))
    }

    /// The body's settings for this task: flygym's defaults with the task's arena.
    pub fn fly_config(&self) -> FlyConfig {
        FlyConfig { arena: self.walk.vision.arena.clone(), ..FlyConfig::default() }
    }

    /// Writes `env.json` into `dir`.
    pub fn write(&self, dir: &Path) -> Result<()> {
        let p = dir.join(Self::FILE);
        std::fs::write(&p, serde_json::to_string_pretty(self)? + "\n").with_context(|| format!("writing {}", p.display()))
    }
}

/// The training commands of a calibration: its grid (cm/s -> mm/s), then, with `mirror`, each
/// turning command mirrored.
pub fn grid_commands(cal: &Calibration, mirror: bool) -> Vec<Command> {
    let mut cmds: Vec<Command> = cal.grid.iter().map(|c| Command { v: c[0] * 10.0, psi: c[1] }).collect();
    if mirror {
        for c in &cal.grid {
            if c[1] != 0.0 {
                cmds.push(Command { v: c[0] * 10.0, psi: -c[1] });
            }
        }
    }
    cmds
}

pub use crate::start_bank::BankConfig;

/// The body, the teacher and the start bank (module docs).
pub struct World {
    /// The body, with the calibration's action interface.
    pub fly: NeuroMechFly,
    /// The expert's preprogrammed steps.
    pub steps: PreprogrammedSteps,
    /// The calibration (drive map, grid, action interface).
    pub cal: Calibration,
    /// The drive map's inverse (the teacher's command -> drive).
    pub inverse: DriveInverse,
    /// The teacher's configuration.
    pub expert: ExpertConfig,
    /// The task set-up.
    pub spec: EnvSpec,
    /// The grid commands (mirrored turns included when the spec says so).
    pub commands: Vec<Command>,
    /// The tasks: commands x starts.
    pub tasks: Vec<Task>,
    /// Start states of every command.
    pub bank: Arc<StartBank>,
}

impl World {
    /// Builds the world on `threads` threads (the bank's expert episodes run in parallel).
    pub fn build(flygym_data_dir: &Path, cal: Calibration, spec: EnvSpec, bank: &BankConfig, threads: usize) -> Result<World> {
        let fly = cal.body(flygym_data_dir, &spec.fly_config(), &spec.physics)?;
        spec.walk.vision.check().context("env.json walk.vision")?;
        crate::vision::check_renderer(fly.model(), &spec.walk.vision)?;
        let steps = PreprogrammedSteps::load(flygym_data_dir)?;
        let inverse = cal.map().inverse();
        let expert = ExpertConfig { cpg_freq: cal.cpg_freq, action_std: spec.action_std, phase: spec.walk.clock_obs.teacher_phase(), ..ExpertConfig::default() };
        let commands = grid_commands(&cal, spec.mirror_turns);
        let tasks = commands.iter().flat_map(|&cmd| spec.starts.iter().map(move |&start| Task::new(cmd, start))).collect();
        let bank = StartBank::build(&fly, &steps, &expert, &spec.episode, &spec.walk, &inverse, &spec.tracking, &commands, bank, threads)?;
        Ok(World { fly, steps, cal, inverse, expert, spec, commands, tasks, bank: Arc::new(bank) })
    }

    /// Observation size of the spec's walking task on this body.
    pub fn obs_dim(&self) -> usize {
        let l = self.fly.layout();
        obs_layout(&self.spec.walk, l.n_joints(), l.n_adhesion()).iter().map(|b| b.1).sum()
    }

    /// Action size.
    pub fn act_dim(&self) -> usize {
        self.fly.layout().n_action()
    }

    /// `n` environments on `threads` threads, with the expert as teacher.
    pub fn env(&self, n: usize, threads: usize, auto_reset: AutoReset) -> Result<VecEnv<'_>> {
        VecEnv::new(&self.fly, self.steps.clone(), self.expert.clone(), self.inverse.clone(), self.spec.tracking.clone(), self.bank.clone(), self.spec.walk.clone(), n, threads, true, auto_reset)
    }

    /// A fixed evaluation list: every task of `tasks` `episodes_per_task` times, episode seeds
    /// from `seed` (task-major within each repetition; [`World::episode_seed`] of the index).
    pub fn eval_list(tasks: &[Task], episodes_per_task: usize, seed: u64) -> Vec<(Task, u64)> {
        let mut out = Vec::with_capacity(tasks.len() * episodes_per_task);
        for k in 0..episodes_per_task {
            for (i, t) in tasks.iter().enumerate() {
                out.push((t.clone(), World::episode_seed(seed, k * tasks.len() + i)));
            }
        }
        out
    }

    /// The episode seed at `index` of a list drawn from `seed` ([`World::eval_list`]).
    pub fn episode_seed(seed: u64, index: usize) -> u64 {
        seed.wrapping_mul(1_000_003).wrapping_add(index as u64)
    }
}
