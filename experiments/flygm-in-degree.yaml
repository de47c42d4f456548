# The degree hypothesis (docs/findings/degree-hypothesis.md): Erdos-Renyi fits better than
# FlyGM and the rewired graph, which keep the connectome's degrees. Each row of W divided by the
# neuron's in-degree (then scaled to the spectral radius as usual), on the demo's IL budget of the
# time (2026-12-18: the 2,000-neuron stand-in, ~600 updates; the demo has run in_degree and a
# larger budget since 2026-12-25, so that budget is pinned here).
question: Does dividing each row of W by the neuron's in-degree let FlyGM fit as well as the Erdos-Renyi control?
profile: demo
finding: docs/findings/degree-hypothesis.md
overrides:
  synthetic.neurons: 2000
  il.train: {epochs: 3, batch_size: 8, lr: 1.0e-3, max_sequences_per_epoch: 1200, max_val_sequences: 64, ema: 0.0}
  il.dagger: {rounds: 1, episodes_per_task: 1, epochs_per_round: 1}
  il.closed_loop: {report: {episodes_per_task: 1}}
  il.flygm: {operator: {rows: in_degree}}
  il.matrix.seed: [0, 1]
run: ["il[model=flygm,seed=0]", "il[model=flygm,seed=1]", "il[model=erdos_renyi,seed=0]", "il[model=erdos_renyi,seed=1]"]
until: il
metrics: [val_kl_best, val_mse_best, fit_r2.joints, updates]   # the report's columns
