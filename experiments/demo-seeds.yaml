# The demo's FlyGM and MLP (the walking schedule on the 500-neuron stand-in, as the demo profile)
# on seeds 0, 1 and 2 through IL, PPO and the held-out evaluation, and the tables over them: how
# much of the demo's one-seed Table 1 (docs/findings/demo-sizing.md) is the seed. Seed 0's
# instances and seed 1's il are the demo's and demo-seed-1's (the same keys, cached).
question: Do the demo's FlyGM and MLP meet the Table 1 goal on seeds 0, 1 and 2, and what is the spread over seeds?
profile: demo
finding: docs/findings/demo-sizing.md
overrides:
  il.matrix.model: [flygm, mlp]
  il.matrix.seed: [0, 1, 2]
  ppo.matrix.model: [flygm, mlp]
  ppo.matrix.seed: [0, 1, 2]
  eval.matrix.model: [flygm, mlp]
  eval.matrix.seed: [0, 1, 2]
run: [eval, tables]
until: tables
metrics: [ppo_survival, ppo_angle_error_deg, il_survival, il_angle_error_deg, expert_survival, expert_angle_error_deg]   # the report's columns
