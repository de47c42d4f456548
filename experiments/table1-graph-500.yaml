# Table 1's other models on the schedule of experiments/flygm-graph-500.yaml (the MLP's walking
# schedule, the command clock, a 500-neuron synthetic stand-in): the same budget for every model,
# the demo's candidate sizing. The graph models keep rows: in_degree as the FlyGM there (one
# operator rule for every FlyGM graph); the MLP does not read the graph.
question: On the 500-neuron stand-in and the walking schedule, what do the MLP and the topology controls reach, and what does each cost?
profile: demo
finding: docs/findings/demo-sizing.md
overrides:
  synthetic.neurons: 500
  il.flygm: {operator: {rows: in_degree}}
  il.train: {max_sequences_per_epoch: 0, epochs: 6, ema: 0.998}
  il.dagger: {rounds: 5, episodes_per_task: 2, epochs_per_round: 2, focus: 12}
  il.closed_loop: {report: {episodes_per_task: 8}}
  il.matrix.seed: [0]
run: ["il[model=mlp,seed=0]", "il[model=rewired,seed=0]", "il[model=erdos_renyi,seed=0]"]
until: il
metrics: [closed_loop_survival, closed_loop_horizon_angle_error_deg, expert_survival, expert_horizon_angle_error_deg, val_kl_best, updates]   # the report's columns
