//! The PPO loop's view ([`VecEnvironment`]) of flight: `N` flight episodes
//! ([`flypipe_sim::flight::episode::FlightEpisode`]) stepped together, each reset when it ends
//! to the next command of a round robin over the tasks (env `i`'s `k`-th episode flies task
//! `(k N + i) mod T`, from seed `seed * 1_000_003 + k N + i`), the flight reward per step.
//! An episode that left the 2 cm is terminated (no bootstrap), one that flew the whole horizon
//! truncated. Carrying a running episode to another process stores its command, seed and
//! actions; restoring replays them (MuJoCo is deterministic), checked against the carried
//! observation.

use crate::env::{EnvCarry, EpisodeEnd, Transition, VecEnvironment};
use anyhow::{bail, ensure, Context, Result};
use flypipe_sim::flight::action::ACT_DIM;
use flypipe_sim::flight::body::FlightBody;
use flypipe_sim::flight::episode::{Drive, FlightEpisode};
use flypipe_sim::flight::spec::FlightSpec;
use flypipe_sim::flight::task::{FlightCommand, OBS_DIM};
use serde::{Deserialize, Serialize};

struct Slot<'a> {
    ep: FlightEpisode<'a>,
    task: usize,
    seed: u64,
    episodes: u64,
    actions: Vec<f32>,
}

/// What [`FlightVecEnv::carry`] keeps of one env.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct SlotCarry {
    task: usize,
    seed: u64,
    episodes: u64,
    steps: usize,
}

/// `N` flight episodes with automatic reset.
pub struct FlightVecEnv<'a> {
    body: &'a FlightBody,
    spec: &'a FlightSpec,
    tasks: Vec<FlightCommand>,
    seed: u64,
    n: usize,
    slots: Vec<Slot<'a>>,
    obs: Vec<f32>,
}

impl<'a> FlightVecEnv<'a> {
    /// `n` envs over `tasks`, each at its first episode.
    pub fn new(body: &'a FlightBody, spec: &'a FlightSpec, tasks: Vec<FlightCommand>, n: usize, seed: u64) -> Result<FlightVecEnv<'a>> {
        ensure!(!tasks.is_empty() && n > 0, "a flight VecEnv needs tasks and at least one env");
        let mut env = FlightVecEnv { body, spec, tasks, seed, n, slots: Vec::with_capacity(n), obs: vec![0.0; n * OBS_DIM] };
        for i in 0..n {
            let slot = env.start(i, 0)?;
            env.obs[i * OBS_DIM..(i + 1) * OBS_DIM].copy_from_slice(&slot.ep.observe());
            env.slots.push(slot);
        }
        Ok(env)
    }

    /// Env `i`'s `k`-th episode, started.
    fn start(&self, i: usize, k: u64) -> Result<Slot<'a>> {
        let draw = k * self.n as u64 + i as u64;
        let task = (draw % self.tasks.len() as u64) as usize;
        let seed = self.seed.wrapping_mul(1_000_003).wrapping_add(draw);
        let ep = FlightEpisode::new(self.body, &self.spec.gains, &self.spec.task, self.tasks[task], seed)?;
        Ok(Slot { ep, task, seed, episodes: k + 1, actions: Vec::new() })
    }
}

impl VecEnvironment for FlightVecEnv<'_> {
    fn num_envs(&self) -> usize {
        self.slots.len()
    }
    fn obs_dim(&self) -> usize {
        OBS_DIM
    }
    fn act_dim(&self) -> usize {
        ACT_DIM
    }
    fn observe(&self) -> Vec<f32> {
        self.obs.clone()
    }
    fn step(&mut self, actions: &[f32]) -> Result<Transition> {
        let n = self.slots.len();
        ensure!(actions.len() == n * ACT_DIM, "{} action values for {n} flight envs of {ACT_DIM}", actions.len());
        let mut tr = Transition { obs: vec![], reward: vec![0.0; n], terminated: vec![false; n], truncated: vec![false; n], final_obs: vec![None; n], ended: vec![None; n], teacher: Some(vec![0.0; n * ACT_DIM]) };
        for i in 0..n {
            let a = &actions[i * ACT_DIM..(i + 1) * ACT_DIM];
            let slot = &mut self.slots[i];
            let o = slot.ep.step(Drive::Action(a))?;
            slot.actions.extend(a.iter().map(|x| x.clamp(-1.0, 1.0)));
            tr.reward[i] = o.reward as f32;
            tr.teacher.as_mut().expect("set")[i * ACT_DIM..(i + 1) * ACT_DIM].copy_from_slice(&o.label);
            let now = slot.ep.observe();
            if o.done {
                let m = slot.ep.metrics();
                tr.terminated[i] = !m.success;
                tr.truncated[i] = m.success;
                tr.final_obs[i] = Some(now);
                tr.ended[i] = Some(EpisodeEnd { length: slot.ep.trace.len(), success: m.success, reason: if m.success { "time_limit".into() } else { "too_far".into() }, angle_error_deg: m.heading_error_deg });
                let k = slot.episodes;
                let next = self.start(i, k)?;
                self.obs[i * OBS_DIM..(i + 1) * OBS_DIM].copy_from_slice(&next.ep.observe());
                self.slots[i] = next;
            } else {
                self.obs[i * OBS_DIM..(i + 1) * OBS_DIM].copy_from_slice(&now);
            }
        }
        tr.obs = self.obs.clone();
        Ok(tr)
    }
    /// `meta`: each env's task, seed, episode count and steps; `data`: the observation rows,
    /// then every env's actions so far.
    fn carry(&self) -> Result<EnvCarry> {
        let slots: Vec<SlotCarry> = self.slots.iter().map(|s| SlotCarry { task: s.task, seed: s.seed, episodes: s.episodes, steps: s.actions.len() / ACT_DIM }).collect();
        let mut data = self.obs.clone();
        for s in &self.slots {
            data.extend_from_slice(&s.actions);
        }
        Ok(EnvCarry { meta: serde_json::json!({"slots": slots}), data })
    }
    fn restore(&mut self, carry: &EnvCarry) -> Result<()> {
        let slots: Vec<SlotCarry> = serde_json::from_value(carry.meta["slots"].clone()).context("the carried flight envs")?;
        let n = self.slots.len();
        ensure!(slots.len() == n, "restore: a carry of {} flight envs for {n}", slots.len());
        let total: usize = slots.iter().map(|s| s.steps).sum();
        ensure!(carry.data.len() == n * OBS_DIM + total * ACT_DIM, "restore: {} carried numbers for {n} observations and {total} steps", carry.data.len());
        let mut offset = n * OBS_DIM;
        for (i, c) in slots.iter().enumerate() {
            ensure!(c.task < self.tasks.len() && c.episodes >= 1, "restore: env {i}'s task {} or episode count {} does not fit", c.task, c.episodes);
            let mut slot = self.start(i, c.episodes - 1)?;
            if (slot.task, slot.seed) != (c.task, c.seed) {
                bail!("restore: env {i}'s episode {} is task {} seed {} here, task {} seed {} when carried (not the same environment)", c.episodes, slot.task, slot.seed, c.task, c.seed);
            }
            for k in 0..c.steps {
                let a = &carry.data[offset + k * ACT_DIM..offset + (k + 1) * ACT_DIM];
                if slot.ep.step(Drive::Action(a))?.done {
                    bail!("restore: env {i}'s replayed episode ended at step {} of {}", k + 1, c.steps);
                }
                slot.actions.extend_from_slice(a);
            }
            offset += c.steps * ACT_DIM;
            let now = slot.ep.observe();
            let want = &carry.data[i * OBS_DIM..(i + 1) * OBS_DIM];
            if let Some(j) = (0..OBS_DIM).find(|&j| now[j].to_bits() != want[j].to_bits()) {
                bail!("restore: env {i}'s observation {j} is {} after the replay, {} when carried (not the same environment)", now[j], want[j]);
            }
            self.obs[i * OBS_DIM..(i + 1) * OBS_DIM].copy_from_slice(&now);
            self.slots[i] = slot;
        }
        Ok(())
    }
}
