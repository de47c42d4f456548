# The MLP on the walking schedule, on the command clock (the default observation): IL with
# weight averaging and 5 DAgger rounds with focused roll-outs, each instance's closed-loop report
# on 16 episodes per task. 18-19 min per seed two at a time (37 min for the three) on the 2-core
# development VM with AVX-512 (2026-12-25).
question: Does the MLP imitate the expert within 2x on every grid command when it steers by itself (the command clock)?
profile: demo
finding: docs/findings/clock-leak.md
overrides:
  il.train: {max_sequences_per_epoch: 0, epochs: 6, ema: 0.998}
  il.dagger: {rounds: 5, episodes_per_task: 2, epochs_per_round: 2, focus: 12}
  il.closed_loop: {report: {episodes_per_task: 16}}
  il.matrix.seed: [0, 1, 2]
run: ["il[model=mlp,seed=0]", "il[model=mlp,seed=1]", "il[model=mlp,seed=2]"]
until: il
metrics: [closed_loop_survival, closed_loop_horizon_angle_error_deg, expert_survival, expert_horizon_angle_error_deg, val_kl_best, updates]   # the report's columns
