# The degree hypothesis (docs/findings/degree-hypothesis.md): Erdos-Renyi fits better than
# FlyGM and the rewired graph, which keep the connectome's degrees. Each row of W divided by the
# neuron's in-degree (then scaled to the spectral radius as usual), on the demo's IL budget.
question: Does dividing each row of W by the neuron's in-degree let FlyGM fit as well as the Erdos-Renyi control?
profile: demo
finding: docs/findings/degree-hypothesis.md
overrides:
  il.flygm: {operator: {rows: in_degree}}
  il.matrix.seed: [0, 1]
run: ["il[model=flygm,seed=0]", "il[model=flygm,seed=1]", "il[model=erdos_renyi,seed=0]", "il[model=erdos_renyi,seed=1]"]
until: il
metrics: [val_kl_best, val_mse_best, fit_r2.joints, updates]   # the report's columns
