"""Checks: CoM vs hinge in the thorax frame; physics timestep 5e-5 vs 2.5e-5 (python timestep_check.py)."""
import numpy as np, mujoco
from flight_sim import WBPG, make_model, run
from free_drift import TUNED
m = make_model(body_pitch_deg=0, actuator='pd', kp=2e5, kv=40.0)
d = mujoco.MjData(m); mujoco.mj_forward(m, d)
th = m.body('Thorax').id
print('CoM in thorax frame (pitch 0, joints 0):', (d.subtree_com[th] - d.xpos[th]).round(3), ' hinge', d.xpos[m.body('LWing').id] - d.xpos[th])
for dt in (5e-5, 2.5e-5):
    m = make_model(body_pitch_deg=47.5, actuator='pd', kp=2e5, kv=40.0, timestep=dt)
    for name, kw in (('flybody', {}), ('tuned', TUNED)):
        r = run(m, WBPG(**kw), T=0.06, actuator='pd')
        W = np.array(r['fluid']) / r['weight']
        print(f'dt {dt}: {name}: lift/W {W[2]:.4f} thrust/W {W[0]:+.4f} pitch {W[4]:+.4f} yaw {W[5]:+.4f}')
