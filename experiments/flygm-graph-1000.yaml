# The FlyGM on the MLP's walking schedule (experiments/mlp-walking.yaml) and the command clock,
# on a 1,000-neuron synthetic stand-in (the demo's was 2,000 until this run): does a smaller graph, cheaper per
# update (flygm_step B=8: 48 / 91 / 184 ms at 500 / 1,000 / 2,000 neurons, AVX-512), imitate
# the expert within the demo's hour? rows: in_degree as in the FlyGM's earlier walking runs.
question: Does the FlyGM on a 1000-neuron stand-in graph imitate the expert within 2x on the walking schedule, and what does it cost?
profile: demo
finding: docs/findings/demo-sizing.md
overrides:
  synthetic.neurons: 1000
  il.flygm: {operator: {rows: in_degree}}
  il.train: {max_sequences_per_epoch: 0, epochs: 6, ema: 0.998}
  il.dagger: {rounds: 5, episodes_per_task: 2, epochs_per_round: 2, focus: 12}
  il.closed_loop: {report: {episodes_per_task: 8}}
  il.matrix.seed: [0]
run: ["il[model=flygm,seed=0]"]
until: il
metrics: [closed_loop_survival, closed_loop_horizon_angle_error_deg, expert_survival, expert_horizon_angle_error_deg, val_kl_best, updates]   # the report's columns
