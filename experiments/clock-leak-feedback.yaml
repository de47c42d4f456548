# The same schedule on the old clock, whose magnitudes carry the teacher's tracking feedback:
# the leak measured (scripts/experiments/clock-leak feedback adds the test with the clock's
# feedback part removed).
question: How much of the MLP's closed-loop competence did the teacher's feedback in the old clock supply?
profile: demo
finding: docs/findings/clock-leak.md
overrides:
  rollouts.walk: {clock_obs: feedback}
  il.train: {max_sequences_per_epoch: 0, epochs: 6, ema: 0.998}
  il.dagger: {rounds: 5, episodes_per_task: 2, epochs_per_round: 2, focus: 12}
  il.closed_loop: {report: {episodes_per_task: 16}}
run: ["il[model=mlp,seed=0]"]
until: il
metrics: [closed_loop_survival, closed_loop_horizon_angle_error_deg, expert_survival, expert_horizon_angle_error_deg, val_kl_best, updates]   # the report's columns
