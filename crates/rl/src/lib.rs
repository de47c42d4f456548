//! Closed-loop control: where a trained policy drives the body, and the paper's second
//! training stage (Sec. 3.2: PPO after imitation, "a simple MLP as the value network").
//!
//! - [`env`]: what the PPO loop needs from a world (`N` environments, automatic reset);
//! - [`walking`]: that interface over the walking body ([`flypipe_sim::vec_env::VecEnv`]);
//! - [`closed_loop`]: one function runs a policy (or the expert) over tasks and episodes and
//!   returns per-episode metrics and optionally per-step records: the single place where a
//!   policy meets the body for evaluation;
//! - [`evaluation`]: the study's evaluation conditions (the paper's commands scaled onto this
//!   body), the episode list every policy and the expert share, per-episode rows and summaries;
//! - [`report`]: an imitated policy next to the expert on the same episodes, per command and
//!   per task, and the imitation goal measured on them;
//! - [`dagger`]: the states a policy visits, labelled by the expert, added to the IL data;
//! - [`imitation`]: the IL loop with its DAgger rounds, resumable per round (the `il` stage's);
//! - [`gae`]: advantages with terminations and truncations apart;
//! - [`reward_norm`]: reward scaling by the running std of the discounted return;
//! - [`loss`]: the clipped surrogate, value, entropy and KL terms;
//! - [`logs`]: the per-update and per-episode logs (Parquet);
//! - [`ppo`]: the resumable PPO loop with recurrent re-runs from chunk-start states.

#![deny(missing_docs)]

pub mod closed_loop;
pub mod dagger;
pub mod env;
pub mod evaluation;
pub mod flight;
pub mod flight_env;
pub mod gae;
pub mod imitation;
pub mod job_setup;
pub mod model_setup;
pub mod logs;
pub mod loss;
pub mod neuron_states;
pub mod ppo;
pub mod report;
pub mod reward_norm;
pub mod walking;

pub use env::{Transition, VecEnvironment};
pub use ppo::{train, Models, PpoParams, Report, TrainOptions};
