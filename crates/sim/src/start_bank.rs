//! A bank of episode start states, so that resetting a walking environment costs no expert
//! simulation.
//!
//! **What is stored.** The rest state (after `settle_s` standing in the neutral pose with
//! adhesion on, exactly as [`crate::rollout::run_episode`] settles; deterministic, stored once)
//! and, per command, `per_command` walking states taken from ONE expert episode under that
//! command: settle, `warmup_s` of walking under [`Drive::Tracking`] (run_episode's warm-up),
//! then continued, one capture every `spacing` control steps, so the captures lie at different
//! gait phases. Capture 0 is the state right after the warm-up: the state run_episode starts a
//! `walking` episode from. Command i's expert draws its CPG phases from `Rng::new(seed + i)`
//! (run_episode's rule for an episode seeded `seed + i`), so capture 0 of command i is
//! run_episode's walking start at that seed, bit for bit. Near the edge of the expert's
//! envelope (the tightest turn) its episode can end early (drifting `too_far` from the
//! reference) before every capture is taken; then the command's episode is drawn again with
//! seed `seed + i + j * 1_000_003` for attempt j, up to [`CAPTURE_ATTEMPTS`] times.
//!
//! **Held-out banks.** With [`BankEpisodes::PerState`] every capture comes from its own expert
//! episode instead: capture k of command i is taken `warmup_s` + k x `spacing` control steps
//! into an episode whose CPG phases come from `Rng::new(s)`, `s` = [`held_out_seed`]`(seed, i x
//! per_command + k, attempt)`, a 64-bit hash. The training side of the study (the rollouts
//! dataset: `seed x 1_000_003 + i`; the IL and PPO banks: `seed + i + j x 1_000_003`, small
//! numbers) never draws such a seed, so an evaluation bank built this way starts every episode
//! from a state no training episode passed through (the `eval_expert` stage also checks its
//! seeds against the dataset's), and no two captures share an expert episode.
//!
//! **Physics state.** Not a `Data` clone: MuJoCo sizes this model's arena at ~0.9 GB (virtual)
//! per `MjData`, so a bank of clones would reserve that much per entry. A [`PhysicsSnapshot`]
//! holds the `mjSTATE_INTEGRATION` state (qpos, qvel, act, warm start, ctrl, applied forces,
//! time, ...: 764 numbers for NeuroMechFly) taken just BEFORE the last physics step that led to
//! the captured moment; restoring writes it into an existing `Data` (`mj_setState`) and replays
//! that one physics step (`mj_step`, ~0.1 ms). After `mj_step` MuJoCo's derived quantities
//! (positions, contacts, `cfrc_ext`, actuator forces, which the observation and the expert read)
//! belong to the state before the integration; replaying the last step therefore reproduces the
//! captured `Data` bit for bit, derived quantities included, where `mj_setState` + `mj_forward`
//! would give slightly different (current-state) ones. A state that was not reached by a physics
//! step (a zero settle: the spawn state, made by `mj_forward`) is restored with `mj_forward`.
//!
//! **Expert state.** Each walking capture keeps a clone of the expert (CPG phases and
//! magnitudes, rule corrections) at that moment, so a teacher continues in phase with the body.
//! A rest pick gets a fresh expert whose CPG phases come from `Rng::new(seed)`, as
//! run_episode's: rest starts stay as the dataset has them.
//!
//! **Picking a walking start.** The bank command nearest to the requested one, distance
//! |dv| in cm/s + |dpsi| in rad/s (1 cm/s weighs as 1 rad/s, as in the drive map's inverse;
//! the first on ties), and one of its captures: the task's `capture` index where it names one
//! (the evaluation gives episode k of a condition capture k, so no two of its episodes start
//! alike), else index `Rng::new(seed).next_u64() % per_command`.
//!
//! Commands are rolled out in parallel ([`crate::par::par_map`]); each command's episode depends
//! only on its own inputs, so the bank does not depend on the thread count.

use crate::body::{Body, Data};
use crate::calibrate::{DriveInverse, TrackingGains};
use crate::expert::{ExpertConfig, HybridTurningController};
use crate::rng::Rng;
use crate::rollout::{Drive, EpisodeConfig, StartKind};
use crate::steps::PreprogrammedSteps;
use crate::walk::{Command, WalkConfig, WalkEnv};
use anyhow::{bail, ensure, Result};
use mujoco_rs::prelude::*;
use std::sync::Arc;

/// Expert episodes tried per command before the bank gives up (see the module docs).
pub const CAPTURE_ATTEMPTS: u64 = 8;
/// Seed offset between two attempts of one command.
const RETRY_SEED_STRIDE: u64 = 1_000_003;

/// Where a bank's walking captures come from (see the module docs).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BankEpisodes {
    /// Every capture of a command from one expert episode seeded `seed + i` (the training banks).
    #[default]
    One,
    /// Each capture from its own expert episode, seeded [`held_out_seed`] (the evaluation bank).
    PerState,
}

/// What a start bank holds and where its walking states come from (`bank:` in `pipeline.yaml`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BankConfig {
    /// States per command.
    pub per_command: usize,
    /// Control steps between two captures of one command.
    pub spacing: usize,
    /// Seed of the bank's expert episodes.
    pub seed: u64,
    /// One expert episode per command, or one per state (held out).
    #[serde(default)]
    pub episodes: BankEpisodes,
}

/// The expert-episode seed of capture `index` (= command x per_command + k) of a
/// [`BankEpisodes::PerState`] bank, try `attempt`: a SplitMix64 hash of the three.
pub fn held_out_seed(seed: u64, index: usize, attempt: u64) -> u64 {
    Rng::stream(Rng::stream(seed ^ 0x6865_6c64_5f6f_7574, index as u64).next_u64(), attempt).next_u64()
}

/// The MuJoCo state components a snapshot holds: `mjSTATE_INTEGRATION` (everything
/// `mj_step` reads).
pub const SNAPSHOT_SPEC: u32 = MjtState::mjSTATE_INTEGRATION as u32;

/// A MuJoCo state that can be restored into any `Data` of the same model (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct PhysicsSnapshot {
    /// The [`SNAPSHOT_SPEC`] state: one physics step before the captured moment when
    /// `replay_last_step`, else the captured moment itself.
    pub state: Vec<f64>,
    /// Whether restoring replays one physics step (`mj_step`) after writing `state`; otherwise
    /// it recomputes the derived quantities with `mj_forward`.
    pub replay_last_step: bool,
    /// Simulation time at the captured moment (s).
    pub time: f64,
}

impl PhysicsSnapshot {
    /// The state of `data` as it is (derived quantities from `mj_forward`, e.g. a fresh spawn).
    pub fn current(data: &Data) -> Self {
        PhysicsSnapshot { state: data.state(SNAPSHOT_SPEC).into_vec(), replay_last_step: false, time: data.time() }
    }

    /// Writes the captured state into `data` (a `Data` of the same model; its previous content
    /// does not matter) with no expert and at most one physics step.
    pub fn restore(&self, data: &mut Data) -> Result<()> {
        data.set_state(&self.state, SNAPSHOT_SPEC).map_err(|e| anyhow::anyhow!("restoring a start state: {e:?}"))?;
        if self.replay_last_step {
            data.step();
        } else {
            data.forward();
        }
        if data.time() != self.time {
            bail!("restored state at t = {} s, captured at {} s (different model?)", data.time(), self.time);
        }
        Ok(())
    }
}

/// One episode start: body state, last applied adhesion and the expert's state.
#[derive(Debug, Clone)]
pub struct StartState {
    /// For a walking start, the command the expert walked under when it was captured; for a
    /// rest start, the requested command.
    pub cmd: Command,
    /// Rest or walking.
    pub kind: StartKind,
    /// The MuJoCo state.
    pub physics: PhysicsSnapshot,
    /// Last applied adhesion level per leg (the observation's adhesion block; equal to the
    /// adhesion actuators' `ctrl` in `physics`).
    pub adhesion: Vec<f64>,
    /// The expert at that moment (CPG phases and magnitudes, rule corrections).
    pub expert: HybridTurningController,
    /// The seed of the expert episode the state comes from (a rest start: the pick's seed).
    pub source_seed: u64,
}

/// Rest state and walking captures per command (see the module docs).
pub struct StartBank {
    model: Arc<MjModel>,
    expert_cfg: ExpertConfig,
    steps: PreprogrammedSteps,
    control_dt: f64,
    rest: PhysicsSnapshot,
    rest_adhesion: Vec<f64>,
    commands: Vec<Command>,
    per_command: usize,
    episodes: BankEpisodes,
    /// `entries[c][k]`: capture k of command c.
    entries: Vec<Vec<StartState>>,
}

/// Spawn, then hold the neutral pose with adhesion on for `settle_s` (run_episode's settle).
/// Returns the settled data and its snapshot.
fn settle(body: &dyn Body, steps: &PreprogrammedSteps, settle_s: f64) -> (Data, PhysicsSnapshot) {
    let mut data = crate::rollout::spawn_holding_neutral(body, steps);
    let n = (settle_s / body.model().opt().timestep).round() as usize;
    if n == 0 {
        // The spawn state itself, made by mj_forward; a restore recomputes it with the
        // settle's controls (run_episode keeps spawn's actuator forces until its first step).
        let snap = PhysicsSnapshot::current(&data);
        return (data, snap);
    }
    for _ in 0..n - 1 {
        data.step();
    }
    let state = data.state(SNAPSHOT_SPEC).into_vec();
    data.step();
    let time = data.time();
    (data, PhysicsSnapshot { state, replay_last_step: true, time })
}

fn adhesion_of(body: &dyn Body, data: &Data) -> Vec<f64> {
    body.layout().adhesion_actuator.iter().map(|&a| data.ctrl()[a]).collect()
}

impl StartBank {
    /// Builds the bank: the rest state, then per command (in parallel over `threads`) its
    /// `cfg.per_command` walking captures, `cfg.spacing` control steps apart after the warm-up:
    /// from one expert episode seeded `cfg.seed + i` ([`BankEpisodes::One`]) or each from its own
    /// ([`BankEpisodes::PerState`], module docs). An error names the command whose episode
    /// terminated before its capture in every try.
    #[allow(clippy::too_many_arguments)]
    pub fn build(
        body: &dyn Body,
        steps: &PreprogrammedSteps,
        expert: &ExpertConfig,
        ep: &EpisodeConfig,
        walk: &WalkConfig,
        inverse: &DriveInverse,
        gains: &TrackingGains,
        commands: &[Command],
        cfg: &BankConfig,
        threads: usize,
    ) -> Result<StartBank> {
        let BankConfig { per_command, spacing, seed, episodes } = *cfg;
        if commands.is_empty() {
            bail!("a start bank needs at least one command");
        }
        if per_command == 0 {
            bail!("a start bank needs at least one capture per command");
        }
        if spacing == 0 && per_command > 1 && episodes == BankEpisodes::One {
            bail!("captures of one command's episode must be at least 1 control step apart (spacing 0)");
        }
        let (rest_data, rest) = settle(body, steps, ep.settle_s);
        let rest_adhesion = adhesion_of(body, &rest_data);
        drop(rest_data);
        let drive = Drive::Tracking(inverse, gains);
        // One expert episode under command `ci` with phases from `Rng::new(ep_seed)`, captured
        // `offsets[j]` control steps after the warm-up (ascending).
        let walk_and_capture = |ci: usize, ep_seed: u64, offsets: &[usize]| -> Result<Vec<StartState>> {
            let cmd = commands[ci];
            let mut rng = Rng::new(ep_seed);
            let mut data = body.spawn();
            rest.restore(&mut data)?;
            let mut ex = HybridTurningController::new(expert.clone(), steps.clone(), &mut rng);
            let mut warm = WalkEnv::new(body, WalkConfig { episode_steps: usize::MAX, ..walk.clone() }, data, cmd);
            let dt = warm.control_dt();
            let n_warm = (ep.warmup_s / dt).round() as usize;
            let capture_at = |k: usize| n_warm + offsets[k];
            let mut out = Vec::with_capacity(offsets.len());
            let mut pre = Vec::new();
            let mut k = 0;
            if capture_at(0) == 0 {
                // No warm-up: the first capture is the rest state itself.
                out.push(StartState { cmd, kind: StartKind::Walking, physics: rest.clone(), adhesion: rest_adhesion.clone(), expert: ex.clone(), source_seed: ep_seed });
                k = 1;
            }
            let mut done = 0usize;
            while k < offsets.len() {
                let a = drive.step_expert(&mut ex, &warm);
                let act = warm.normalise(&a.joints, &a.adhesion);
                let capture = done + 1 == capture_at(k);
                if capture {
                    warm.step_capturing(&act, SNAPSHOT_SPEC, &mut pre);
                } else {
                    warm.step(&act);
                }
                done += 1;
                if let Some(r) = warm.done {
                    let phase = if done <= n_warm { "warm-up" } else { "capture walk" };
                    bail!(
                        "start bank: the expert's {phase} under command v {} mm/s psi {} rad/s ended with {} after {done} control steps",
                        cmd.v,
                        cmd.psi,
                        r.as_str()
                    );
                }
                if capture {
                    out.push(StartState {
                        cmd,
                        kind: StartKind::Walking,
                        physics: PhysicsSnapshot { state: pre.clone(), replay_last_step: true, time: warm.data.time() },
                        adhesion: warm.adhesion().to_vec(),
                        expert: ex.clone(),
                        source_seed: ep_seed,
                    });
                    k += 1;
                }
            }
            Ok(out)
        };
        // Up to CAPTURE_ATTEMPTS episodes, `seed_of(attempt)`, until one reaches every offset.
        let with_retries = |ci: usize, seed_of: &dyn Fn(u64) -> u64, offsets: &[usize]| -> Result<Vec<StartState>> {
            let mut last = None;
            for attempt in 0..CAPTURE_ATTEMPTS {
                match walk_and_capture(ci, seed_of(attempt), offsets) {
                    Ok(out) => return Ok(out),
                    Err(e) => last = Some(e),
                }
            }
            Err(last.expect("at least one attempt").context(format!("start bank: {CAPTURE_ATTEMPTS} expert episodes tried")))
        };
        let results = crate::par::par_map(commands.len(), threads, |ci| -> Result<Vec<StartState>> {
            match episodes {
                BankEpisodes::One => {
                    let offsets: Vec<usize> = (0..per_command).map(|k| k * spacing).collect();
                    with_retries(ci, &|j| seed.wrapping_add(ci as u64).wrapping_add(j.wrapping_mul(RETRY_SEED_STRIDE)), &offsets)
                }
                BankEpisodes::PerState => {
                    let mut out = Vec::with_capacity(per_command);
                    for k in 0..per_command {
                        out.extend(with_retries(ci, &|j| held_out_seed(seed, ci * per_command + k, j), &[k * spacing])?);
                    }
                    Ok(out)
                }
            }
        });
        let mut entries = Vec::with_capacity(commands.len());
        for r in results {
            entries.push(r?);
        }
        let ts = body.model().opt().timestep;
        let n_sub = ((walk.control_dt / ts).round() as usize).max(1);
        Ok(StartBank {
            model: body.model().clone(),
            expert_cfg: expert.clone(),
            steps: steps.clone(),
            control_dt: n_sub as f64 * ts,
            rest,
            rest_adhesion,
            commands: commands.to_vec(),
            per_command,
            episodes,
            entries,
        })
    }

    /// A start state for `cmd`: the rest state with a fresh expert seeded `seed`, or a walking
    /// capture of the nearest bank command: capture `capture` where given (an error beyond the
    /// bank's captures per command), else one chosen by `seed` (module docs).
    pub fn pick(&self, cmd: Command, kind: StartKind, seed: u64, capture: Option<usize>) -> Result<StartState> {
        if let (StartKind::Walking, Some(k)) = (kind, capture) {
            ensure!(k < self.per_command, "walking start {k} asked of a bank with {} per command", self.per_command);
        }
        Ok(match kind {
            StartKind::Rest => {
                let mut rng = Rng::new(seed);
                StartState {
                    cmd,
                    kind,
                    physics: self.rest.clone(),
                    adhesion: self.rest_adhesion.clone(),
                    expert: HybridTurningController::new(self.expert_cfg.clone(), self.steps.clone(), &mut rng),
                    source_seed: seed,
                }
            }
            StartKind::Walking => {
                let c = self.nearest(cmd);
                let k = capture.unwrap_or_else(|| (Rng::new(seed).next_u64() % self.per_command as u64) as usize);
                self.entries[c][k].clone()
            }
        })
    }

    /// Where the walking captures came from.
    pub fn episodes(&self) -> BankEpisodes {
        self.episodes
    }

    /// The expert-episode seed of every walking capture, command-major.
    pub fn source_seeds(&self) -> Vec<u64> {
        self.entries.iter().flatten().map(|e| e.source_seed).collect()
    }

    /// Index of the bank command nearest to `cmd`: least |dv| (cm/s) + |dpsi| (rad/s), the
    /// first on ties.
    pub fn nearest(&self, cmd: Command) -> usize {
        let d = |c: &Command| 0.1 * (c.v - cmd.v).abs() + (c.psi - cmd.psi).abs();
        let mut best = (f64::INFINITY, 0);
        for (i, c) in self.commands.iter().enumerate() {
            if d(c) < best.0 {
                best = (d(c), i);
            }
        }
        best.1
    }

    /// Capture `k` of bank command `command`.
    pub fn entry(&self, command: usize, k: usize) -> &StartState {
        &self.entries[command][k]
    }

    /// The rest state's physics snapshot.
    pub fn rest(&self) -> &PhysicsSnapshot {
        &self.rest
    }

    /// Number of walking start states (commands x captures per command).
    pub fn len(&self) -> usize {
        self.commands.len() * self.per_command
    }

    /// Whether the bank holds no walking start (never, for a built bank).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The bank's commands, in build order.
    pub fn commands(&self) -> &[Command] {
        &self.commands
    }

    /// Captures per command.
    pub fn per_command(&self) -> usize {
        self.per_command
    }

    /// The control step the captures were taken at (s).
    pub fn control_dt(&self) -> f64 {
        self.control_dt
    }

    /// The expert configuration the bank's experts run.
    pub fn expert_config(&self) -> &ExpertConfig {
        &self.expert_cfg
    }

    /// Errors unless the bank's states can start episodes on `body` (the very model it was
    /// built on) with these expert settings, steps and control step.
    pub fn check_compatible(&self, body: &dyn Body, expert: &ExpertConfig, steps: &PreprogrammedSteps, walk: &WalkConfig) -> Result<()> {
        if !Arc::ptr_eq(&self.model, body.model()) {
            bail!("the start bank was built on a different model than this body's");
        }
        if *expert != self.expert_cfg {
            bail!("the start bank's expert configuration differs: {:?} vs {:?}", self.expert_cfg, expert);
        }
        if *steps != self.steps {
            bail!("the start bank was built with different preprogrammed steps");
        }
        let ts = body.model().opt().timestep;
        let dt = ((walk.control_dt / ts).round() as usize).max(1) as f64 * ts;
        if dt != self.control_dt {
            bail!("control step {dt} s, but the start bank was captured at {} s", self.control_dt);
        }
        Ok(())
    }
}
