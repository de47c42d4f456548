# The demo's two topology controls (degree-preserving rewiring, Erdos-Renyi; the walking schedule
# on the 500-neuron stand-in, as the demo profile) on a second seed, il only: whether seed 0's
# picture (every walking start walks, rest starts fail as the FlyGM's do) is the seed's.
# demo-seed-1 has the FlyGM and the MLP on the same seed.
question: Do the topology controls on seed 1 fail where seed 0's and the FlyGM's fail (rest starts), and by how much?
profile: demo
finding: docs/findings/demo-sizing.md
overrides:
  il.matrix.model: [rewired, erdos_renyi]
  il.matrix.seed: [1]
  ppo.matrix.model: [rewired, erdos_renyi]
  ppo.matrix.seed: [1]
  eval.matrix.model: [rewired, erdos_renyi]
  eval.matrix.seed: [1]
run: ["il[model=rewired,seed=1]", "il[model=erdos_renyi,seed=1]"]
until: il
metrics: [closed_loop_survival, closed_loop_horizon_angle_error_deg, expert_survival, expert_horizon_angle_error_deg, val_kl_best, updates]   # the report's columns
