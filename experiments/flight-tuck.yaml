# The legs tucked for flight (flybody retracts its legs; the default keeps flygym's tripod pose):
# our tuck (crates/sim flight::body::flight_tuck: tibiae folded, middle and hind coxae swung
# back) lowers the rigid body's roll inertia 30%; the expert then needs roll gains 0.85 x. Run on
# the demo's flight IL budget, MLP seeds 0-2, against the default's (docs/findings/flight.md).
question: Does the MLP still imitate the flight expert when the legs are tucked?
profile: demo
finding: docs/findings/flight.md
overrides:
  flight_rollouts.body:
    leg_tuck:
      - {joint: joint_LFTibia, deg: 140.0}
      - {joint: joint_LMTibia, deg: 140.0}
      - {joint: joint_LHTibia, deg: 140.0}
      - {joint: joint_RFTibia, deg: 140.0}
      - {joint: joint_RMTibia, deg: 140.0}
      - {joint: joint_RHTibia, deg: 140.0}
      - {joint: joint_LMCoxa, deg: 45.0}
      - {joint: joint_LHCoxa, deg: 45.0}
      - {joint: joint_RMCoxa, deg: 45.0}
      - {joint: joint_RHCoxa, deg: 45.0}
  flight_rollouts.gains: {roll: [0.17, 0.0017]}
  flight_il.matrix.model: [mlp]
  flight_il.matrix.seed: [0, 1, 2]
  flight_ppo.matrix.model: [mlp]
  flight_ppo.matrix.seed: [0, 1, 2]
run: ["flight_il[model=mlp,seed=0]", "flight_il[model=mlp,seed=1]", "flight_il[model=mlp,seed=2]"]
until: flight_il
metrics: [closed_loop_success, closed_loop_horizon_heading_error_deg, closed_loop_horizon_distance_mm, expert_success, expert_horizon_heading_error_deg, updates]   # the report's columns
