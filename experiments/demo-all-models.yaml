# Every model of the study at the demo's budget (the walking schedule on the 500-neuron stand-in):
# the demo runs Table 1's four; this adds the unweighted FlyGM (App. G), the SNN (App. F) and the
# standard GNNs (App. H). Not measured as a whole here: each FlyGM-like instance ~20 min on one
# core of the 2-core development VM, the GNNs not timed at this size.
question: How do the models beyond Table 1 (unweighted FlyGM, SNN, the standard GNNs) compare at the demo's budget?
profile: demo
finding: docs/findings/demo-sizing.md
overrides:
  il.matrix.model: [flygm, flygm_unweighted, rewired, erdos_renyi, mlp, snn, gcn, edgecnn, gat, sage, pna]
  ppo.matrix.model: [flygm, flygm_unweighted, rewired, erdos_renyi, mlp, snn, gcn, edgecnn, gat, sage, pna]
  eval.matrix.model: [flygm, flygm_unweighted, rewired, erdos_renyi, mlp, snn, gcn, edgecnn, gat, sage, pna]
metrics: [closed_loop_survival, closed_loop_horizon_angle_error_deg, expert_survival, expert_horizon_angle_error_deg, val_kl_best, updates]   # the report's columns
