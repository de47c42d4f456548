# The SNN (paper App. F: LIF neurons, surrogate gradients) on the demo's walking schedule and the
# command clock: IL with weight averaging and 5 DAgger rounds with focused roll-outs, the il
# stage's closed-loop report on the demo's 96 episodes (8 per task), next to the expert. The same
# schedule and episodes as the demo's Table 1 models (docs/findings/demo-sizing.md), seeds 0 and 1.
question: Does the SNN imitate the expert in closed loop on the walking schedule, with the honest observation, as the MLP and the graph models do?
profile: demo
finding: docs/findings/demo-sizing.md
overrides:
  il.matrix.model: [snn]
  il.matrix.seed: [0, 1]
  ppo.matrix.model: [snn]
  ppo.matrix.seed: [0, 1]
  eval.matrix.model: [snn]
  eval.matrix.seed: [0, 1]
run: ["il[model=snn,seed=0]", "il[model=snn,seed=1]"]
until: il
metrics: [closed_loop_survival, closed_loop_horizon_angle_error_deg, expert_survival, expert_horizon_angle_error_deg, val_kl_best, updates]   # the report's columns
