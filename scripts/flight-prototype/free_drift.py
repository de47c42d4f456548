"""Free body: drift from the flight pose at zero velocity under an open-loop stroke, and cost.

python free_drift.py drift [--template tuned|flybody] [--T 0.6]
python free_drift.py cost  [--T 0.2] [--reps 3]     # wall s per simulated s, clamped vs free
"""
import argparse
import time

import mujoco
import numpy as np

from flight_sim import WBPG, make_model, run

TUNED = dict(amp=(1.2956,) * 2, offset=(-0.2247,) * 2, pamp=(0.3262,) * 2, poff=(-0.5515,) * 2,
             dev_off=(-0.3358,) * 2)


def euler_zyx(q):
    """(yaw, pitch, roll) of quaternion q (w, x, y, z), ZYX intrinsic, deg."""
    w, x, y, z = q
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1, 1))
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    return np.degrees([yaw, pitch, roll])


if __name__ == '__main__':
    ap = argparse.ArgumentParser()
    ap.add_argument('what', choices=['drift', 'cost'])
    ap.add_argument('--template', default='tuned')
    ap.add_argument('--T', type=float, default=0.6)
    ap.add_argument('--reps', type=int, default=3)
    a = ap.parse_args()
    kw = TUNED if a.template == 'tuned' else {}
    if a.what == 'drift':
        m = make_model(body_pitch_deg=47.5, actuator='pd', kp=2e5, kv=40.0)
        r = run(m, WBPG(**kw), T=a.T, method='free', actuator='pd', record=True)
        L = r['log']
        t, com, quat = L['t'], L['com'], L['quat']
        e0 = euler_zyx(quat[0])
        print(f'template {a.template}; start: thorax pitch (ZYX) {e0[1]:.1f} deg, zero velocity')
        print('| t (s) | dz CoM (mm) | dx (mm) | dy (mm) | d pitch (deg, + nose down) | d roll (deg) | d yaw (deg) |')
        print('|---|---|---|---|---|---|---|')
        period = 1 / 218.0
        for tt in (0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6):
            if tt > t[-1] + 1e-9:
                break
            # average over the wing-beat cycle ending at tt (removes the within-beat wobble)
            sel = (t > tt - period) & (t <= tt)
            c = com[sel].mean(0) - com[0]
            e = np.array([euler_zyx(q) for q in quat[sel]]).mean(0) - e0
            print(f'| {tt:.2f} | {c[2]:+.3f} | {c[0]:+.3f} | {c[1]:+.3f} | {e[1]:+.2f} | {e[2]:+.2f} | {e[0]:+.2f} |')
        print('tracking rms', np.round(r['track_rms'], 3), f"wall/sim {r['wall_per_sim_s']:.2f}")
    else:
        for mode in ('clamp', 'free', 'clamp', 'free'):
            m = make_model(body_pitch_deg=47.5, actuator='pd', kp=2e5, kv=40.0)
            ws = []
            for _ in range(a.reps):
                r = run(m, WBPG(**kw), T=a.T, method=mode, actuator='pd')
                ws.append(r['wall_per_sim_s'])
            print(f'{mode}: wall s per simulated s over {a.reps} x {a.T} s runs: '
                  f'{np.round(ws, 2).tolist()} (min {min(ws):.2f}); physics steps/s '
                  f'{1 / (min(ws) * m.opt.timestep):.0f}')
        # bare mj_step cost for reference (no Python WBPG / logging)
        m = make_model(body_pitch_deg=47.5, actuator='pd', kp=2e5, kv=40.0)
        d = mujoco.MjData(m)
        n = 20000
        t0 = time.perf_counter()
        for _ in range(n):
            mujoco.mj_step(m, d)
        dt = time.perf_counter() - t0
        print(f'bare mj_step (free body, ctrl 0): {n / dt:.0f} steps/s -> {dt / (n * m.opt.timestep):.2f} wall s / sim s')
