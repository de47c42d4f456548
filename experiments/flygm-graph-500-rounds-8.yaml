# The FlyGM on a 500-neuron stand-in (experiments/flygm-graph-500.yaml) with 8 DAgger rounds
# instead of 5: the 5-round run tracks every walking start like the expert and falls from rest;
# do more rounds of focused roll-outs mend gait initiation?
question: Do 8 DAgger rounds (instead of 5) let the FlyGM on a 500-neuron stand-in meet the imitation goal from rest starts?
profile: demo
finding: docs/findings/demo-sizing.md
overrides:
  synthetic.neurons: 500
  il.flygm: {operator: {rows: in_degree}}
  il.train: {max_sequences_per_epoch: 0, epochs: 6, ema: 0.998}
  il.dagger: {rounds: 8, episodes_per_task: 2, epochs_per_round: 2, focus: 12}
  il.closed_loop: {report: {episodes_per_task: 8}}
  il.matrix.seed: [0]
run: ["il[model=flygm,seed=0]"]
until: il
metrics: [closed_loop_survival, closed_loop_horizon_angle_error_deg, expert_survival, expert_horizon_angle_error_deg, val_kl_best, updates]   # the report's columns
