"""Diagnostic: free body with air switched off (density = viscosity = 0), tuned stroke.
Any rotation is then purely from the wing inertial reaction (python diag_inertial.py)."""
import numpy as np
from flight_sim import WBPG, make_model, run
from free_drift import TUNED, euler_zyx
for fluid in (False, True):
    for wm in (8e-6, 2.5e-6):
        m = make_model(body_pitch_deg=47.5, actuator='pd', kp=2e5, kv=40.0, fluid=fluid, wing_mass=wm)
        r = run(m, WBPG(**TUNED), T=0.02, method='free', actuator='pd', record=True)
        L = r['log']; t = L['t']; e0 = euler_zyx(L['quat'][0]); P = 1 / 218
        out = []
        for tt in (P, 2 * P, 4 * P):
            sel = (t > tt - P) & (t <= tt)
            out.append(np.array([euler_zyx(q) for q in L['quat'][sel]]).mean(0)[1] - e0[1])
        dz = L['com'][-1][2] - L['com'][0][2]
        print(f'fluid {fluid} wing mass {wm:g}: cycle-mean pitch change after 1,2,4 beats (deg) '
              f'{np.round(out, 2).tolist()}, CoM dz after 0.02 s {dz:+.3f} mm')
