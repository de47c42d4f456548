"""flygym 1.2.1's own step rate on this machine, for the physics bench (`benches/physics.rs`).

Run with a Python that has `flygym==1.2.1` installed with its dependencies (a throwaway venv:
`python3.11 -m venv /tmp/fg && /tmp/fg/bin/pip install flygym==1.2.1 networkx`: flygym
imports networkx without declaring it); the bench calls it when
`FLYPIPE_FLYGYM_PYTHON` names that Python. Prints one JSON line:
- `standing`: `SingleFlySimulation.step()` with flygym's default `Fly()` (adhesion off) holding
  the initial pose (the workload of the notes' ~765/s);
- `walking`: flygym's `HybridTurningController.step()` with adhesion on and tarsal contact
  sensors, as its own example sets it up, at drive (1, 1) on a flat floor, timed from 0.1 s to
  0.6 s of walking: the span over which the bench times flypipe's walking task and expert.
Both at flygym's default physics (the file settings); rendering off.
"""
import json
import sys
import time

import numpy as np
from flygym import Fly, SingleFlySimulation
from flygym.examples.locomotion import HybridTurningController


def rate(sim, action, n_warm, n):
    sim.reset(seed=0)
    for _ in range(n_warm):
        sim.step(action)
    t = time.perf_counter()
    for _ in range(n):
        sim.step(action)
    return n / (time.perf_counter() - t)


def main():
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 5000
    fly = Fly()
    sim = SingleFlySimulation(fly=fly, cameras=[])
    hold = {"joints": np.array([fly.init_pose[j] for j in fly.actuated_joints])}
    standing = rate(sim, hold, 200, min(n, 1500))
    sim.close()
    legs = ["LF", "LM", "LH", "RF", "RM", "RH"]
    segs = ["Tibia", "Tarsus1", "Tarsus2", "Tarsus3", "Tarsus4", "Tarsus5"]
    fly = Fly(enable_adhesion=True, contact_sensor_placements=[f"{l}{s}" for l in legs for s in segs])
    sim = HybridTurningController(fly=fly, cameras=[], timestep=1e-4, seed=0)
    walking = rate(sim, np.array([1.0, 1.0]), 1000, n)
    sim.close()
    print(json.dumps({"standing": standing, "walking": walking, "n": n}))


if __name__ == "__main__":
    main()
