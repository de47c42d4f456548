# The demo's FlyGM and MLP imitation (its il stage, the walking schedule on the 500-neuron
# stand-in) on a second seed: how much of docs/findings/demo-sizing.md's seed-0 result is the seed.
question: Does a second seed of the demo's FlyGM and MLP imitation reach what seed 0 reached?
profile: demo
finding: docs/findings/demo-sizing.md
overrides:
  il.matrix.seed: [1]
  ppo.matrix.seed: [1]
  eval.matrix.seed: [1]
run: ["il[model=flygm,seed=1]", "il[model=mlp,seed=1]"]
until: il
metrics: [closed_loop_survival, closed_loop_horizon_angle_error_deg, expert_survival, expert_horizon_angle_error_deg, val_kl_best, updates]   # the report's columns
