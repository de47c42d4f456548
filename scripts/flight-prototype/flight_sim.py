"""Wing-beat pattern generator + force measurement on the NeuroMechFly flight variant.

Conventions (world frame, z up; the fly faces +x, pitched nose-up by body_pitch):
  lift = world z force, thrust = world x force, side = world y force (g mm/s^2);
  torques about the whole-fly CoM in the thorax frame: roll (x fwd), pitch (y left, + = nose down),
  yaw (z dorsal, + = nose left), in g mm^2/s^2; also given / (m g) in mm.

Force methods: 'clamp' = free joint reset to its pose after every physics step; aerodynamic wrench
= qfrc_fluid on the 6 root dofs (all fluid forces of all bodies mapped to the root).
'weld' = free joint held by a stiff weld; the wrench needed to hold the body = -qfrc_constraint
root part; check: mean(weld) + mean(fluid) + gravity + applied = 0 over whole cycles.
"""
import argparse
import json
import math
import time

import mujoco
import numpy as np

from build_flight import build

CTRL_DT = 2e-4
F0 = 218.0


class WBPG:
    """flybody's documented fallback template (flybody/tasks/wbpg.py):
    yaw = 1.1 sin(x - pi/2) + 0.3, roll = 0.25 sin(1.5 x) - 0.1, pitch = 1.35 sin(x) + 0.8,
    x in [0, 2 pi), phase-continuous frequency changes. Modulations, per wing (L, R):
      amp   : scales the yaw (stroke) oscillation 1.1 -> 1.1*amp
      offset: adds to yaw (stroke-plane fore/aft shift of the mean stroke angle), rad
      dev   : scales the roll (deviation) oscillation 0.25 -> 0.25*dev; dev_off adds to roll
      pamp  : scales the pitch (wing rotation) oscillation 1.35 -> 1.35*pamp; poff adds to pitch
      freq  : beat frequency scale (shared by both wings), 218 Hz nominal.
    """
    def __init__(self, freq=1.0, amp=(1.0, 1.0), offset=(0.0, 0.0), dev=(1.0, 1.0),
                 dev_off=(0.0, 0.0), pamp=(1.0, 1.0), poff=(0.0, 0.0), phase=0.0,
                 yaw_mean=0.3, yaw_amp=1.1, roll_amp=0.25, roll_mean=-0.1, pitch_amp=1.35,
                 pitch_mean=0.8):
        self.f = F0 * freq
        self.amp, self.offset, self.dev, self.dev_off = amp, offset, dev, dev_off
        self.pamp, self.poff, self.phase = pamp, poff, phase
        self.base = (yaw_mean, yaw_amp, roll_amp, roll_mean, pitch_amp, pitch_mean)

    def angles(self, x):
        """x: phase (rad, any real). Returns (6,) [yawL, rollL, pitchL, yawR, rollR, pitchR] and d/dx."""
        ym, ya, ra, rm, pa, pm = self.base
        xm = np.mod(x, 2 * np.pi)
        out, der = [], []
        for k in range(2):
            out += [ya * self.amp[k] * np.sin(xm - np.pi / 2) + ym + self.offset[k],
                    ra * self.dev[k] * np.sin(1.5 * xm) + rm + self.dev_off[k],
                    pa * self.pamp[k] * np.sin(xm) + pm + self.poff[k]]
            der += [ya * self.amp[k] * np.cos(xm - np.pi / 2),
                    1.5 * ra * self.dev[k] * np.cos(1.5 * xm),
                    pa * self.pamp[k] * np.cos(xm)]
        return np.array(out), np.array(der)


WING_JOINTS = [f'wing_{j}_{s}' for s in ('left', 'right') for j in ('yaw', 'roll', 'pitch')]


def make_model(**kw):
    _, m = build(**kw)
    return m


def run(m, wbpg, T=0.1, method='clamp', actuator='flybody', transient_cycles=4,
        extra_force=None, record=False, prescribe=False):
    d = mujoco.MjData(m)
    mujoco.mj_resetData(m, d)
    qadr = np.array([m.jnt_qposadr[m.joint(n).id] for n in WING_JOINTS])
    vadr = np.array([m.jnt_dofadr[m.joint(n).id] for n in WING_JOINTS])
    aid = np.array([m.actuator(n).id for n in WING_JOINTS]) if m.nu else None
    th = m.body('Thorax').id
    x = wbpg.phase
    dxdt = 2 * np.pi * wbpg.f
    q0, dq0 = wbpg.angles(x)
    d.qpos[qadr] = q0
    d.qvel[vadr] = dq0 * dxdt
    root_q = d.qpos[:7].copy()
    mass = m.body_subtreemass[th]
    if extra_force is not None:
        d.xfrc_applied[th, :3] = extra_force
    mujoco.mj_forward(m, d)
    nsub = int(round(CTRL_DT / m.opt.timestep))
    nctrl = int(round(T / CTRL_DT))
    q_log_all = []
    fl, wl, ts, err, tgt_log, q_log, com_log, quat_log = [], [], [], [], [], [], [], []
    t0 = time.perf_counter()
    for k in range(nctrl):
        tgt, dtgt = wbpg.angles(x)
        if actuator == 'flybody':
            d.ctrl[aid] = np.clip(tgt - d.qpos[qadr], -1, 1)  # flybody: action += ctrl - qpos
        elif actuator == 'position':
            d.ctrl[aid] = tgt
        for s in range(nsub):
            if actuator == 'pd':
                xs = x + dxdt * s * m.opt.timestep
                a, da = wbpg.angles(xs)
                d.ctrl[aid] = a + (m.actuator_biasprm[aid, 2] / m.actuator_biasprm[aid, 1]) * da * dxdt  # kv/kp * target velocity
            if prescribe:
                xs = x + dxdt * s * m.opt.timestep
                a, da = wbpg.angles(xs)
                d.qpos[qadr] = a
                d.qvel[vadr] = da * dxdt
            mujoco.mj_step(m, d)
            if method == 'clamp':  # 'weld' and 'free': body not reset
                d.qpos[:7] = root_q
                d.qvel[:6] = 0
            fl.append(d.qfrc_fluid[:6].copy())
            wl.append(d.qfrc_constraint[:6].copy())
            ts.append(d.time)
            if record:
                com_log.append(d.subtree_com[th].copy())
                quat_log.append(d.xquat[th].copy())
        x += dxdt * CTRL_DT
        tgt_after, _ = wbpg.angles(x)
        err.append(d.qpos[qadr] - tgt_after)
        q_log_all.append(d.qpos[qadr].copy())
        if record:
            tgt_log.append(tgt_after)
            q_log.append(d.qpos[qadr].copy())
    wall = time.perf_counter() - t0
    ts = np.array(ts)
    fl, wl = np.array(fl), np.array(wl)
    # average over whole cycles after the transient
    period = 1.0 / max(wbpg.f, 1.0)   # wings still: average over nominal-length windows
    period = 1.0 / F0 if wbpg.f < 1.0 else period
    n_cyc = int((T - transient_cycles * period) / period)
    t_end = ts[-1]
    sel = ts > t_end - n_cyc * period
    mujoco.mj_forward(m, d)
    R = d.xmat[th].reshape(3, 3)
    com = d.subtree_com[th]
    xo = d.xpos[th]

    def wrench(q):
        F = q[:3]
        tau_o = R @ q[3:6]
        tau_c = tau_o + np.cross(xo - com, F)
        return np.r_[F, R.T @ tau_c]

    res = dict(mass=mass, weight=mass * 9810, cycles=n_cyc, wall=wall, sim_T=T,
               wall_per_sim_s=wall / T)
    W = np.array([wrench(q) for q in fl[sel]]).mean(0)
    res.update(fluid=W.tolist())
    if method == 'weld':
        res.update(weld=np.array([wrench(q) for q in wl[sel]]).mean(0).tolist())
    err = np.array(err)
    esel = err[len(err) // 3:]
    lo, hi = m.jnt_range[[m.joint(n).id for n in WING_JOINTS]].T
    ql = np.array(q_log_all)
    res.update(limit_violation=float(max((ql - hi).max(), (lo - ql).max(), 0.0)))
    res.update(track_rms=np.sqrt((esel ** 2).mean(0)).tolist(),
               track_max=np.abs(esel).max(0).tolist())
    if record:
        res['log'] = dict(t=ts, com=np.array(com_log), quat=np.array(quat_log),
                          tgt=np.array(tgt_log), q=np.array(q_log), fluid=fl)
    return res


def summary(res, label=''):
    W = np.array(res['fluid'])
    w = res['weight']
    s = (f'{label:28s} lift/W {W[2]/w:+.3f}  thrust/W {W[0]/w:+.3f}  side/W {W[1]/w:+.3f}  '
         f'roll {W[3]/w:+.3f}  pitch {W[4]/w:+.3f}  yaw {W[5]/w:+.3f} (torque/(m g), mm)')
    return s


if __name__ == '__main__':
    ap = argparse.ArgumentParser()
    ap.add_argument('--T', type=float, default=0.1)
    ap.add_argument('--method', default='clamp')
    ap.add_argument('--actuator', default='pd')
    ap.add_argument('--integrator', default='implicitfast')
    ap.add_argument('--pitch', type=float, default=47.5)
    ap.add_argument('--freq', type=float, default=1.0)
    ap.add_argument('--amp', type=float, nargs=2, default=[1.0, 1.0])
    ap.add_argument('--offset', type=float, nargs=2, default=[0.0, 0.0])
    ap.add_argument('--dev', type=float, nargs=2, default=[1.0, 1.0])
    ap.add_argument('--poff', type=float, nargs=2, default=[0.0, 0.0])
    ap.add_argument('--pamp', type=float, nargs=2, default=[1.0, 1.0])
    ap.add_argument('--still', action='store_true', help='wings held still (no beat)')
    ap.add_argument('--prescribe', action='store_true')
    ap.add_argument('--kp', type=float, default=2e5)
    ap.add_argument('--kv', type=float, default=40.0)
    ap.add_argument('--extra', type=float, default=None, help='extra downward force, in m*g units')
    a = ap.parse_args()
    m = make_model(body_pitch_deg=a.pitch, weld=(a.method == 'weld'), integrator=a.integrator,
                   actuator=a.actuator, kp=a.kp, kv=a.kv)
    g = WBPG(freq=a.freq, amp=tuple(a.amp), offset=tuple(a.offset), dev=tuple(a.dev),
             poff=tuple(a.poff), pamp=tuple(a.pamp))
    if a.still:
        g.f = 1e-9
    ef = None
    if a.extra:
        ef = np.array([0, 0, -a.extra * m.body_subtreemass[m.body('Thorax').id] * 9810])
    r = run(m, g, T=a.T, method=a.method, actuator=a.actuator, extra_force=ef, prescribe=a.prescribe)
    print(summary(r, 'fluid'))
    if 'weld' in r:
        print('weld (constraint on root, about CoM):', np.round(np.array(r['weld']) / r['weight'], 4))
        print('fluid + weld + gravity + applied (should be ~0, /W):',
              np.round((np.array(r['fluid'][:3]) + np.array(r['weld'][:3]) +
                        np.array([0, 0, -r['weight']]) + (ef if ef is not None else 0)) / r['weight'], 4))
    print('tracking rms (rad) yawL rollL pitchL yawR rollR pitchR:', np.round(r['track_rms'], 3),
          ' max:', np.round(r['track_max'], 3))
    print(f"mass {r['mass']:.4e} g weight {r['weight']:.3f} g mm/s^2 cycles {r['cycles']} "
          f"wall {r['wall']:.2f}s for {r['sim_T']} s sim -> {r['wall_per_sim_s']:.1f} wall s / sim s")
    print('JSON', json.dumps({k: v for k, v in r.items() if k != 'log'}))
