//! What the PPO loop needs from a world: `N` environments stepped together, each resetting
//! itself when its episode ends, and able to hand its running episodes to another process
//! ([`VecEnvironment::carry`], [`VecEnvironment::restore`]), so that a resumed run continues them
//! instead of cutting them at a checkpoint. The walking body ([`flypipe_sim::vec_env::VecEnv`])
//! is one; the memory task of the tests is another.

use anyhow::Result;

/// How one episode ended, as the loop logs it.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeEnd {
    /// Control steps taken.
    pub length: usize,
    /// Whether it reached the time limit.
    pub success: bool,
    /// Why it ended (`time_limit`, `flip`, `too_far`, ...).
    pub reason: String,
    /// The task's mean heading error in degrees over the steps it survived (NaN where a task
    /// has no heading).
    pub angle_error_deg: f64,
}

/// One step of every environment (the walking body's [`flypipe_sim::vec_env::Transition`],
/// with the loop's [`EpisodeEnd`]); `teacher` is the expert's mean action where the
/// environment has one.
pub type Transition = flypipe_sim::vec_env::Transition<EpisodeEnd>;

/// The running episodes of a [`VecEnvironment`], as a resume snapshot stores them: a JSON
/// description and a flat vector of numbers (actions, observations), their meaning the
/// environment's own.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvCarry {
    /// What the environment needs besides `data` (tasks, seeds, counters).
    pub meta: serde_json::Value,
    /// Its numbers.
    pub data: Vec<f32>,
}

/// `N` environments stepped together with automatic reset.
pub trait VecEnvironment {
    /// `N`.
    fn num_envs(&self) -> usize;
    /// Observation length.
    fn obs_dim(&self) -> usize;
    /// Action length.
    fn act_dim(&self) -> usize;
    /// The current observations, `[N * obs_dim]`.
    fn observe(&self) -> Vec<f32>;
    /// Applies `actions` (`[N * act_dim]`; the environment clips them to its bounds).
    fn step(&mut self, actions: &[f32]) -> Result<Transition>;
    /// Every environment's running episode.
    fn carry(&self) -> Result<EnvCarry>;
    /// Continues the episodes of `carry` (from [`VecEnvironment::carry`] of an environment
    /// built the same way): afterwards `observe` and every later step are as they would have
    /// been without the interruption, or it is an error.
    fn restore(&mut self, carry: &EnvCarry) -> Result<()>;
}
