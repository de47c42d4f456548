"""Modulation table and template tuning on the clamped (fixed) body.

python sweep.py table  [--pitch 47.5] [--base JSON]   # response of lift/thrust/torques to each modulation
python sweep.py tune   [--pitch 47.5]                 # grid over template parameters, lift/W -> 1
All runs: pd servo kp 2e5 kv 40, implicitfast, dt 5e-5, 0.06 s (4 transient + 9 averaged cycles).
"""
import argparse
import itertools
import json

import numpy as np

from flight_sim import WBPG, make_model, run


def row(m, label, T=0.06, **kw):
    r = run(m, WBPG(**kw), T=T, actuator='pd')
    W = np.array(r['fluid']) / r['weight']
    print(f'| {label:34s} | {W[2]:+.3f} | {W[0]:+.3f} | {W[1]:+.3f} | {W[3]:+.3f} | {W[4]:+.3f} | '
          f'{W[5]:+.3f} | {max(r["track_rms"]):.3f} | {r["limit_violation"]:.3f} |', flush=True)
    return W


HDR = ('| modulation | lift/W | thrust/W | side/W | roll/(mg) mm | pitch/(mg) mm | yaw/(mg) mm | '
       'max track rms rad | joint-limit overrun rad |\n|---|---|---|---|---|---|---|---|---|')


def table(m, base):
    print(HDR)
    row(m, 'nominal ' + json.dumps(base), **base)
    def mod(**kw):
        b = dict(base)
        b.update(kw)
        return b
    a0 = base.get('amp', (1, 1))[0]
    for a in (0.8, 1.2):
        row(m, f'amplitude x{a}', **mod(amp=(a0 * a, a0 * a)))
    for o in (-0.2, 0.2):
        row(m, f'stroke offset {o:+} rad', **mod(offset=(base.get('offset', (0, 0))[0] + o,) * 2))
    for dv in (0.0, 2.0):
        row(m, f'deviation x{dv}', **mod(dev=(dv, dv)))
    for do in (-0.2, 0.2):
        row(m, f'deviation offset {do:+} rad', **mod(dev_off=(do, do)))
    for po in (-0.2, 0.2):
        row(m, f'wing pitch offset {po:+} rad', **mod(poff=(base.get('poff', (0, 0))[0] + po,) * 2))
    for f in (0.95, 1.05):
        row(m, f'frequency x{f}', **mod(freq=base.get('freq', 1.0) * f))
    a0 = base.get('amp', (1, 1))[0]
    row(m, 'amplitude L x1.1, R x0.9', **mod(amp=(a0 * 1.1, a0 * 0.9)))
    row(m, 'amplitude L x0.9, R x1.1', **mod(amp=(a0 * 0.9, a0 * 1.1)))
    o0 = base.get('offset', (0, 0))[0]
    row(m, 'offset L +0.1, R -0.1 rad', **mod(offset=(o0 + 0.1, o0 - 0.1)))
    p0 = base.get('poff', (0, 0))[0]
    row(m, 'wing pitch L +0.1, R -0.1 rad', **mod(poff=(p0 + 0.1, p0 - 0.1)))


def template_overrun(amp, offset, pamp, poff, dev_off):
    """How far the template itself leaves flybody's joint ranges (rad)."""
    y = (0.3 + offset + 1.1 * amp - 1.5, -1.5 - (0.3 + offset - 1.1 * amp))
    p = (0.8 + poff + 1.35 * pamp - 2.92, -1.27 - (0.8 + poff - 1.35 * pamp))
    r = (-0.1 + dev_off + 0.25 - 1.5, -1.0 - (-0.1 + dev_off - 0.25))
    return max(0.0, *y, *p, *r)


def tune(m, wpitch, x0=None):
    """Nelder-Mead over (amp, offset, pamp, poff, dev_off); objective
    (lift/W - 1)^2 + (thrust/W)^2 + wpitch * (pitch torque/(m g) in mm)^2 + 10 * overrun^2."""
    names = ['amp', 'offset', 'pamp', 'poff', 'dev_off']
    cache = {}

    def f(v):
        key = tuple(np.round(v, 4))
        if key in cache:
            return cache[key]
        amp, off, pamp, poff, doff = v
        pen = template_overrun(amp, off, pamp, poff, doff)
        r = run(m, WBPG(amp=(amp, amp), offset=(off, off), pamp=(pamp, pamp), poff=(poff, poff),
                        dev_off=(doff, doff)), T=0.06, actuator='pd')
        W = np.array(r['fluid']) / r['weight']
        J = (W[2] - 1) ** 2 + W[0] ** 2 + wpitch * W[4] ** 2 + 10 * pen ** 2
        cache[key] = (J, W)
        return cache[key]

    x0 = np.array([1.0, 0.0, 1.0, 0.0, 0.0] if x0 is None else x0, float)
    simplex = [x0] + [x0 + np.eye(5)[i] * (0.15 if i != 0 else 0.1) for i in range(5)]
    vals = [f(x)[0] for x in simplex]
    for it in range(120):
        order = np.argsort(vals)
        simplex = [simplex[i] for i in order]
        vals = [vals[i] for i in order]
        c = np.mean(simplex[:-1], 0)
        xr = c + (c - simplex[-1])
        fr = f(xr)[0]
        if fr < vals[0]:
            xe = c + 2 * (c - simplex[-1])
            fe = f(xe)[0]
            simplex[-1], vals[-1] = (xe, fe) if fe < fr else (xr, fr)
        elif fr < vals[-2]:
            simplex[-1], vals[-1] = xr, fr
        else:
            xc = c + 0.5 * (simplex[-1] - c)
            fc = f(xc)[0]
            if fc < vals[-1]:
                simplex[-1], vals[-1] = xc, fc
            else:
                simplex = [simplex[0]] + [simplex[0] + 0.5 * (s - simplex[0]) for s in simplex[1:]]
                vals = [vals[0]] + [f(s)[0] for s in simplex[1:]]
        if it % 10 == 0:
            b = simplex[int(np.argmin(vals))]
            print(f'iter {it} J {min(vals):.5f} best', dict(zip(names, np.round(b, 3))),
                  'W', np.round(f(b)[1], 3), flush=True)
    b = simplex[int(np.argmin(vals))]
    J, W = f(b)
    print('BEST', json.dumps(dict(zip(names, np.round(b, 4).tolist()))), 'J', round(J, 5),
          'lift/W thrust/W side/W roll pitch yaw:', np.round(W[[2, 0, 1, 3, 4, 5]], 4).tolist(),
          'overrun', round(template_overrun(*b), 4), 'evals', len(cache))


if __name__ == '__main__':
    ap = argparse.ArgumentParser()
    ap.add_argument('what', choices=['table', 'tune'])
    ap.add_argument('--pitch', type=float, default=47.5)
    ap.add_argument('--base', default='{}')
    ap.add_argument('--x0', default=None, help='start [amp, offset, pamp, poff, dev_off]')
    ap.add_argument('--wpitch', type=float, default=1.0, help='weight of the pitch torque in tune')
    a = ap.parse_args()
    m = make_model(body_pitch_deg=a.pitch, actuator='pd', kp=2e5, kv=40.0)
    base = json.loads(a.base)
    base = {k: (tuple(v) if isinstance(v, list) else v) for k, v in base.items()}
    if a.what == 'table':
        table(m, base)
    else:
        tune(m, a.wpitch, json.loads(a.x0) if a.x0 else None)
