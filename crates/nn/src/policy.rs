//! The one interface every model exposes, so that training and evaluation never branch on the
//! model: raw observations in (normalised inside by the model's RunningNorm), a diagonal
//! Gaussian over actions out, any recurrent state (FlyGM's `H`, the SNN's membranes) kept
//! inside and carried from one [`Policy::step`] to the next.
//!
//! Batched environments: `obs` is `[B, obs_dim]`, one row per environment; the state holds one
//! slot per environment. [`Policy::reset`] clears every slot (the start of an episode or of a
//! training sequence), [`Policy::reset_where`] only those whose episode ended. A step with a
//! different `B` than the state's starts from a cleared state.
//!
//! For replaying stored sequences (PPO), the state can be taken out and put back:
//! [`Policy::state`] after a step is the whole state of the current batch,
//! [`Policy::initial_state`] is the cleared state of `b` environments made explicit
//! (`set_state(initial_state(b))` then behaves exactly as `reset()`), and
//! [`Policy::state_batch_dims`] says along which dimension each state tensor holds the
//! environments, which is all [`crate::state::select`] and [`crate::state::cat`] need.
//!
//! [`PolicyConfig`] says what to build ([`crate::model_config`]); [`crate::models::build`] builds it. The same config, written as JSON
//! next to the weights, is how a checkpoint is reloaded ([`crate::checkpoint`]).

pub use crate::graph::Topology;
pub use crate::model_config::{Descriptors, ModelConfig, PolicyConfig};
use crate::running_norm::RunningNorm;
use tch::{nn::VarStore, Tensor};

/// What every policy step returns: [`crate::gaussian::Gaussian`].
pub use crate::gaussian::Gaussian;

/// Observation in, Gaussian out, recurrent state inside.
pub trait Policy: Send {
    /// One control step for a batch of environments: `obs` `[B, obs_dim]` (raw).
    fn step(&mut self, obs: &Tensor) -> Gaussian;
    /// Clears the state of every environment.
    fn reset(&mut self);
    /// Clears the state of the environments where `done` is true (length `B`).
    fn reset_where(&mut self, done: &[bool]);
    /// Cuts the autograd history of the state (truncated backpropagation through time).
    fn detach_state(&mut self);
    /// The recurrent state (empty for a feed-forward model, and after a reset before the first
    /// step), e.g. to store with a rollout; after a step, the whole state of that step's batch.
    fn state(&self) -> Vec<Tensor>;
    /// Restores a state from [`Policy::state`] (or [`Policy::initial_state`], or one built
    /// with [`crate::state`]).
    fn set_state(&mut self, s: Vec<Tensor>);
    /// The cleared state of `b` environments, explicit: FlyGM zeros `[N, b, C]`, the SNN one
    /// `[b, w]` tensor per layer filled with `v_reset`, the MLP none. `set_state` of it gives
    /// exactly the outputs of [`Policy::reset`].
    fn initial_state(&self, b: usize) -> Vec<Tensor>;
    /// For each tensor of [`Policy::state`], the dimension that indexes environments (FlyGM
    /// `[1]`, the SNN `[0; layers]`, the MLP `[]`).
    fn state_batch_dims(&self) -> Vec<i64>;
    /// The parts every model has: config, normaliser, parameters.
    fn core(&self) -> &PolicyCore;
    /// Mutable access to [`Policy::core`].
    fn core_mut(&mut self) -> &mut PolicyCore;
    /// The observation normaliser (updated by training, frozen otherwise).
    fn obs_norm(&self) -> &RunningNorm {
        &self.core().norm
    }
    /// Mutable access to the normaliser.
    fn obs_norm_mut(&mut self) -> &mut RunningNorm {
        &mut self.core_mut().norm
    }
    /// The trainable (and stored) parameters.
    fn var_store(&self) -> &VarStore {
        &self.core().vs
    }
    /// What was built.
    fn config(&self) -> &PolicyConfig {
        &self.core().cfg
    }
    /// Moves the model to `device`: its parameters (in place, so an optimizer built before or
    /// after sees them), its normaliser and every fixed tensor it holds (the graph, index
    /// lists); the recurrent state is cleared. Inputs may stay on the CPU ([`PolicyCore::observe`]
    /// moves them); outputs are on `device`.
    fn to_device(&mut self, device: tch::Device);
    /// Where the model computes.
    fn device(&self) -> tch::Device {
        self.core().device()
    }
    /// The graph fingerprint the model runs on (`None` for graph-free models).
    fn graph_fingerprint(&self) -> Option<String> {
        None
    }
}

/// What every model holds besides its layers: the config it was built from, its observation
/// normaliser and the store of its parameters (created empty here; the model adds its layers).
pub struct PolicyCore {
    /// What was built.
    pub cfg: PolicyConfig,
    /// The observation normaliser.
    pub norm: RunningNorm,
    /// The parameters, by path.
    pub vs: VarStore,
    /// 0 over the observation values the model does not see ([`PolicyConfig::blind`]), 1
    /// elsewhere; `None` when it sees them all.
    blind_mask: Option<Tensor>,
}

impl PolicyCore {
    /// A core with an empty CPU parameter store ([`PolicyCore::to_device`] moves it).
    pub fn new(cfg: PolicyConfig, norm: RunningNorm) -> Self {
        warm_up_kernels();
        let blind_mask = (!cfg.blind.is_empty()).then(|| {
            let mut m = vec![1f32; cfg.obs_dim];
            for &[a, b] in &cfg.blind {
                m[a.min(cfg.obs_dim)..b.min(cfg.obs_dim)].fill(0.0);
            }
            Tensor::from_slice(&m)
        });
        PolicyCore { cfg, norm, vs: VarStore::new(tch::Device::Cpu), blind_mask }
    }

    /// Moves the parameters, the normaliser and the blind mask to `device` (the part of
    /// [`Policy::to_device`] every model shares).
    pub fn to_device(&mut self, device: tch::Device) {
        self.vs.set_device(device);
        self.norm.to_device(device);
        self.blind_mask = self.blind_mask.as_ref().map(|m| m.to_device(device));
    }

    /// Where the model computes.
    pub fn device(&self) -> tch::Device {
        self.vs.device()
    }

    /// What the model's layers see of a raw observation batch `[B, obs_dim]` (on any device):
    /// on the model's device, normalised by the RunningNorm, in `kind`, with the blind ranges
    /// set to 0.
    pub fn observe(&self, obs: &Tensor, kind: tch::Kind) -> Tensor {
        let x = self.norm.normalize(&obs.to_kind(kind));
        match &self.blind_mask {
            Some(m) => x * m.to_kind(kind),
            None => x,
        }
    }
}

/// Runs the libtorch operations the models use once per process, single-threaded, before the
/// first model exists. libtorch's CPU kernels (MKL's GEMM and vector-math dispatch) set
/// themselves up on first use, and concurrent first uses are not safe: measured, two threads
/// building and stepping FlyGM models at the same time got outputs differing by ~1e-5 in
/// about 3 runs in 100 of the model tests (before this warm-up; none in 120 after).
pub(crate) fn warm_up_kernels() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        for kind in [tch::Kind::Float, tch::Kind::Double] {
            let a = Tensor::ones([16, 16], (kind, tch::Device::Cpu)) * 0.3;
            let b = a.mm(&a).tanh().softplus().log().exp().sigmoid().atan().relu().elu();
            let _ = b.layer_norm([16], None::<Tensor>, None::<Tensor>, 1e-5, false).clamp(-1.0, 1.0).sum(kind).double_value(&[]);
        }
    });
}

/// libtorch's random generator is process-global: seeding it and drawing from it must not
/// interleave between threads (tests run in parallel threads; a stage could build models in
/// threads). Hold this guard from `tch::manual_seed` until the last draw.
pub fn global_rng_lock() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

