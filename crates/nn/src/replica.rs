//! A second copy of a policy for work split over two CPU threads (IL's and PPO's
//! `batch_parts: 2`): the replica's parameters point at the policy's storage, so it computes what
//! the policy would, while its gradients and recurrent state stay its own; after both parts'
//! backward passes the replica's gradients are added into the policy's.

use crate::Policy;
use anyhow::{ensure, Result};

/// Points every variable of `rep` at the storage of `policy`'s variable of the same name and
/// copies the normaliser, so that `rep` computes what `policy` would (its gradients stay its own).
/// Called before every update: nothing that replaces a tensor of the policy can separate them.
pub fn share_parameters(policy: &dyn Policy, rep: &mut dyn Policy) -> Result<()> {
    let src = policy.var_store().variables();
    for (name, mut t) in rep.var_store().variables() {
        let s = src.get(&name).ok_or_else(|| anyhow::anyhow!("the replica has a variable `{name}` the policy lacks"))?;
        tch::no_grad(|| t.set_data(s));
    }
    let norm = policy.obs_norm().tensors("n");
    rep.obs_norm_mut().load(&norm[0].1, &norm[1].1, &norm[2].1)
}

/// Adds the replica's gradients into the policy's (by name; the policy's first, then the
/// replica's, so the sum's order is fixed) and clears the replica's for its next part.
pub fn add_gradients(policy: &dyn Policy, rep: &dyn Policy) -> Result<()> {
    let own = crate::optim::trainable_by_name(policy.var_store());
    for ((name, o), (_, r)) in own.iter().zip(crate::optim::trainable_by_name(rep.var_store())) {
        let mut rg = r.grad();
        if rg.defined() {
            let mut og = o.grad();
            ensure!(og.defined(), "`{name}` has a gradient from the second part only");
            let _ = og.f_add_(&rg)?;
            let _ = rg.zero_();
        }
    }
    Ok(())
}
