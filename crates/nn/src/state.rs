//! Recurrent state across batches of environments, for re-running stored sequences (PPO keeps
//! each rollout chunk's starting state and replays minibatches of environments from it).
//!
//! A model's state ([`Policy::state`]) is a list of tensors, each with one environment
//! dimension ([`Policy::state_batch_dims`]: FlyGM's `H` is `[N, B, C]`, dimension 1; the SNN's
//! membranes are `[B, w]`, dimension 0; the MLP has none). [`select`] picks environments out of
//! a state, [`cat`] joins states of disjoint environment sets back together; both work on any
//! model through those dimensions alone. An empty state means "cleared" (as after
//! [`Policy::reset`]); [`Policy::initial_state`] makes the cleared state of `b` environments
//! explicit, so that it can be selected and joined like any other.
//!
//! [`Policy::state`]: crate::policy::Policy::state
//! [`Policy::state_batch_dims`]: crate::policy::Policy::state_batch_dims
//! [`Policy::reset`]: crate::policy::Policy::reset
//! [`Policy::initial_state`]: crate::policy::Policy::initial_state

use tch::Tensor;

/// The state of environments `envs` (indices into the batch, in the given order; repeats
/// allowed): each tensor index-selected along its environment dimension `dims[i]`, as a
/// detached copy (no autograd history, no storage shared with `state`). An empty `state` (the
/// cleared state) gives an empty result.
///
/// # Panics
/// If `state` is not empty and does not have one tensor per entry of `dims`.
pub fn select(state: &[Tensor], dims: &[i64], envs: &[i64]) -> Vec<Tensor> {
    if state.is_empty() {
        return Vec::new();
    }
    assert_eq!(state.len(), dims.len(), "state::select: {} state tensors, {} environment dimensions", state.len(), dims.len());
    state
        .iter()
        .zip(dims)
        .map(|(t, &d)| {
            let idx = Tensor::from_slice(envs).to_device(t.device());
            t.detach().index_select(d, &idx)
        })
        .collect()
}

/// The states `parts` (each as from [`select`], of disjoint environment sets) joined along
/// each tensor's environment dimension, in the order of `parts`: environment `j` of the result
/// is the `j`-th environment of the parts read one after another. With `dims` empty (a
/// feed-forward model) the result is empty.
///
/// # Panics
/// If `parts` is empty while `dims` is not, or a part does not have one tensor per entry of
/// `dims` (an empty, cleared part must first be made explicit with `initial_state`).
pub fn cat(parts: &[Vec<Tensor>], dims: &[i64]) -> Vec<Tensor> {
    if dims.is_empty() {
        return Vec::new();
    }
    assert!(!parts.is_empty(), "state::cat: no parts");
    for (k, p) in parts.iter().enumerate() {
        assert_eq!(p.len(), dims.len(), "state::cat: part {k} has {} tensors, {} environment dimensions", p.len(), dims.len());
    }
    dims.iter().enumerate().map(|(i, &d)| Tensor::cat(&parts.iter().map(|p| &p[i]).collect::<Vec<_>>(), d)).collect()
}

/// A graph model's recurrent node state `H` (`[N, B, C]`: nodes x environments x channels),
/// held between control steps: FlyGM's and the standard GNN policies'. Absent = cleared (zeros
/// at the next step).
#[derive(Debug, Default)]
pub struct NodeState {
    h: Option<Tensor>,
}

impl NodeState {
    /// The state for a step of `b` environments: the carried one, or zeros `[n, b, c]` on
    /// `device` when it was cleared or held another batch size.
    pub fn current(&self, n: i64, b: i64, c: i64, kind: tch::Kind, device: tch::Device) -> Tensor {
        match &self.h {
            Some(h) if h.size()[1] == b => h.shallow_clone(),
            _ => Tensor::zeros([n, b, c], (kind, device)),
        }
    }

    /// Keeps `h` for the next step.
    pub fn keep(&mut self, h: Tensor) {
        self.h = Some(h);
    }

    /// Clears every environment ([`crate::policy::Policy::reset`]).
    pub fn clear(&mut self) {
        self.h = None;
    }

    /// Clears the environments where `done` is true: filled with exact zeros (not multiplied
    /// by 0, which would keep a non-finite value).
    pub fn clear_where(&mut self, done: &[bool]) {
        if let Some(h) = &self.h {
            assert_eq!(done.len() as i64, h.size()[1], "reset_where: one flag per environment");
            let done = Tensor::from_slice(done).view([1, -1, 1]).to_device(h.device());
            self.h = Some(h.masked_fill(&done, 0.0));
        }
    }

    /// Cuts the autograd history (truncated backpropagation through time).
    pub fn detach(&mut self) {
        self.h = self.h.as_ref().map(|h| h.detach());
    }

    /// The state as [`crate::policy::Policy::state`] gives it (empty when cleared).
    pub fn get(&self) -> Vec<Tensor> {
        self.h.iter().map(|h| h.shallow_clone()).collect()
    }

    /// Restores a state from [`NodeState::get`] (empty = cleared).
    pub fn put(&mut self, s: Vec<Tensor>) {
        self.h = s.into_iter().next();
    }
}

/// The [`crate::policy::Policy`] methods every graph model shares, written once: state handling
/// through its [`NodeState`] field `h` (`reset`, `reset_where`, `detach_state`, `state`,
/// `set_state`; `initial_state` zeros `[N, b, C]` in its encoder's kind, `state_batch_dims`
/// `[1]`), `core` / `core_mut` over its field `core`, and `graph_fingerprint` of its field
/// `graph`. The argument names the field that holds `C`: `node_state_policy!(channels: g.channels)`
/// inside `impl Policy for ...` (FlyGM and the standard GNN policies).
macro_rules! node_state_policy {
    (channels: $($c:ident).+) => {
        fn reset(&mut self) {
            self.h.clear();
        }

        fn reset_where(&mut self, done: &[bool]) {
            self.h.clear_where(done);
        }

        fn detach_state(&mut self) {
            self.h.detach();
        }

        fn state(&self) -> Vec<tch::Tensor> {
            self.h.get()
        }

        fn set_state(&mut self, s: Vec<tch::Tensor>) {
            self.h.put(s);
        }

        fn initial_state(&self, b: usize) -> Vec<tch::Tensor> {
            let (n, c) = (self.graph.n() as i64, self.$($c).+ as i64);
            vec![tch::Tensor::zeros([n, b as i64, c], (self.enc.ws.kind(), self.core.device()))]
        }

        fn state_batch_dims(&self) -> Vec<i64> {
            vec![1]
        }

        fn core(&self) -> &$crate::policy::PolicyCore {
            &self.core
        }

        fn core_mut(&mut self) -> &mut $crate::policy::PolicyCore {
            &mut self.core
        }

        fn graph_fingerprint(&self) -> Option<String> {
            Some(self.graph.fingerprint.clone())
        }
    };
}
pub(crate) use node_state_policy;
