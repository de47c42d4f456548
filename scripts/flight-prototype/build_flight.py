"""Flight variant of the NeuroMechFly body (flygym 1.2.1 MJCF), built with mujoco.MjSpec only.

Every edit here is an MjSpec operation (set option fields, set body quat, add joint / geom /
actuator / equality, delete joint), so it can be replayed from the Rust MjSpec code.

Units: NeuroMechFly is mm-g-s. flybody (fruitfly.xml, cm-g-s) numbers are converted:
  length x10, density x1e-3, viscosity x1e-1, mass x1, inertia (g cm^2) x100,
  torque / joint stiffness (g cm^2/s^2 [/rad]) x100, joint damping (g cm^2/s /rad) x100.

Usage as a script:  python build_flight.py [--xml out.xml]   (prints mass / inertia report)
"""
import argparse
import math
import os

import mujoco
import numpy as np

import json
# flygym's data folder, as scripts/setup.sh recorded it (.flypipe/paths.json at the project root).
_ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '..')
FLYGYM = json.load(open(os.path.join(_ROOT, '.flypipe', 'paths.json')))['flygym_data_dir']
NMF_XML = FLYGYM + '/mjcf/neuromechfly_seqik_kinorder_ypr.xml'
POSE_YAML = FLYGYM + '/pose/pose_tripod.yaml'

# ---- flybody fruitfly.xml (TuragaLab/flybody, flybody/fruitfly/assets/fruitfly.xml), cm units
FB = dict(
    # wing body frames relative to flybody's thorax frame (x forward, y left, z dorsal)
    quat={'L': (0, -0.403, 0, -0.915), 'R': (0, 0.915, 0, -0.403)},
    # fluid ellipsoid / inertial box, in the wing body frame
    geom_pos={'L': (0.0263, -0.148, -0.0289), 'R': (-0.0263, 0.148, 0.0289)},
    geom_quat={'L': (-0.685, -0.634, 0.265, -0.243), 'R': (0.243, 0.265, 0.634, -0.685)},
    geom_size=(0.0005, 0.0551, 0.114),
    wing_mass=8e-06,
    # wing joint classes: axis, range, springref; class 'wing': stiffness 0.01,
    # damping 0.0005 (flight task 0.00777); class 'body': armature 1e-6
    joints=[('yaw', (0, 0, 1), (-1.5, 1.5), 1.5),
            ('roll', (1, 0, 0), (-1.0, 1.5), 0.7),
            ('pitch', (0, 1, 0), (-1.27, 2.92), -1.0)],
    stiffness=0.01, damping_flight=0.00777, armature=1e-6,
    gain_flight=18.0,   # flight task: gain 18 on all three wing actuators, ctrlrange [-1, 1]
    density=0.00128, viscosity=0.000185,
    fluidcoef=(1.0, 0.5, 1.5, 1.7, 1.0),
)
L10 = 10.0        # cm -> mm
TORQUE = 100.0    # g cm^2/s^2 -> g mm^2/s^2 (also stiffness, damping, inertia/armature)


def _quat_mul(a, b):
    r = np.zeros(4)
    mujoco.mju_mulQuat(r, np.asarray(a, float), np.asarray(b, float))
    return r


def _axis_angle(axis, ang):
    q = np.zeros(4)
    mujoco.mju_axisAngle2Quat(q, np.asarray(axis, float), float(ang))
    return q


def _norm(q):
    q = np.asarray(q, float)
    return q / np.linalg.norm(q)


def wing_mesh_pose(mesh_verts_body, ell_pos, ell_quat):
    """Rigid pose for the NeuroMechFly wing mesh so that its principal axes lie on flybody's
    fluid ellipsoid (long axis -> ellipsoid z, chord -> y, normal -> x), its root at the hinge.
    mesh_verts_body: (n,3) vertices in the old wing-body frame (mesh geom pose applied)."""
    V = mesh_verts_body
    c = V.mean(0)
    _, _, vt = np.linalg.svd(V - c, full_matrices=False)
    e_long, e_chord = vt[0], vt[1]
    if np.dot(e_long, c) < 0:          # long axis points from hinge (origin) to tip
        e_long = -e_long
    e_norm = np.cross(e_long, e_chord)
    A = np.stack([e_norm, e_chord, e_long], 1)   # old-frame axes as columns (x, y, z)
    Re = np.zeros(9)
    mujoco.mju_quat2Mat(Re, _norm(ell_quat))
    Re = Re.reshape(3, 3)
    ell_pos = np.asarray(ell_pos, float)
    if np.dot(Re[:, 2], ell_pos) < 0:  # ellipsoid z must point outward as well
        Re = Re @ np.diag([-1, 1, -1])
    R = Re @ A.T                          # old body frame -> new wing frame
    # translation: the vertex nearest the old hinge (origin) goes to the new hinge (origin)
    t = -R @ V[np.argmin(np.linalg.norm(V, axis=1))]
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, R.flatten())
    return R, t, q


def build(body_pitch_deg=47.5, free=True, weld=False, wing_mass=None, integrator='implicitfast',
          actuator='flybody', kp=None, timestep=5e-5, fluid=True, wing_scale=1.0,
          fluidcoef=None, legs='tripod', out_xml=None, kv=None):
    """Return (spec, model). actuator: 'flybody' (force actuators, gain 18 (x100 in mm), ctrl in
    [-1,1] = target - qpos set every control step, as flybody's FlightImitationWBPG), 'position'
    (MuJoCo position actuators kp, forcerange +-kp), or 'none' (wings prescribed kinematically)."""
    spec = mujoco.MjSpec.from_file(NMF_XML)
    spec.compiler.fusestatic = True
    opt = spec.option
    opt.timestep = timestep
    opt.integrator = {'euler': mujoco.mjtIntegrator.mjINT_EULER,
                      'implicitfast': mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
                      'implicit': mujoco.mjtIntegrator.mjINT_IMPLICIT,
                      'rk4': mujoco.mjtIntegrator.mjINT_RK4}[integrator]
    opt.density = FB['density'] * 1e-3 if fluid else 0.0        # g/cm^3 -> g/mm^3
    opt.viscosity = FB['viscosity'] * 1e-1 if fluid else 0.0    # g/(cm s) -> g/(mm s)
    opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT      # no contacts at all (no floor)
    opt.iterations = 50           # the raw file's 1000 / 1e-12 / noslip 100 are for walking
    opt.tolerance = 1e-8
    opt.noslip_iterations = 0

    # ---- legs, abdomen, head, antennae: fixed pose, joints removed (baked into body quats)
    pose = {}
    if legs == 'tripod':
        with open(POSE_YAML) as f:   # 'joints:' then '  name : degrees' lines (no PyYAML here)
            for line in f:
                if ':' in line and line.startswith('  '):
                    k, v = line.split(':')
                    pose[k.strip()] = math.radians(float(v))
    for b in spec.bodies:
        js = list(b.joints)
        if not js:
            continue
        q = np.asarray(b.quat, float)
        for j in js:
            assert np.allclose(j.pos, 0), j.name
            q = _quat_mul(q, _axis_angle(j.axis, pose.get(j.name, 0.0)))
        b.quat = _norm(q)
        for j in js:
            spec.delete(j)

    # ---- root: free joint on Thorax (held fixed by clamping, or by a weld, for force readout)
    thorax = spec.body('Thorax')
    thorax.pos = [0, 0, 10.0]
    thorax.quat = _axis_angle([0, 1, 0], -math.radians(body_pitch_deg))   # nose up
    if free:
        thorax.add_freejoint(name='root')
    if weld:
        spec.add_equality(type=mujoco.mjtEq.mjEQ_WELD, name1='Thorax', objtype=mujoco.mjtObj.mjOBJ_BODY,
                          solref=[1e-4, 1.0], data=np.r_[np.zeros(10), 1.0, 0.0])  # relpose 0: taken from qpos0

    # mesh vertices of the old wing geoms, in the old wing-body frames (from a plain compile)
    m0 = mujoco.MjSpec.from_file(NMF_XML)
    m0.compiler.fusestatic = False
    m0 = m0.compile()
    old = {}
    for s in 'LR':
        g = m0.geom(s + 'Wing')
        mid = g.dataid[0]
        V = m0.mesh_vert[m0.mesh_vertadr[mid]:m0.mesh_vertadr[mid] + m0.mesh_vertnum[mid]]
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, g.quat)
        old[s] = V @ R.reshape(3, 3).T + g.pos

    wm = FB['wing_mass'] if wing_mass is None else wing_mass
    fc = FB['fluidcoef'] if fluidcoef is None else fluidcoef
    size = np.array(FB['geom_size']) * L10 * wing_scale
    for s in 'LR':
        side = 'left' if s == 'L' else 'right'
        wb = spec.body(s + 'Wing')          # pos (the hinge, NMF geometry) is kept
        wb.quat = _norm(FB['quat'][s])      # flybody's wing frame, relative to the thorax frame
        epos = np.array(FB['geom_pos'][s]) * L10 * wing_scale
        equat = _norm(FB['geom_quat'][s])
        for jn, axis, rng, sref in FB['joints']:
            wb.add_joint(name=f'wing_{jn}_{side}', type=mujoco.mjtJoint.mjJNT_HINGE, axis=axis,
                         range=rng, limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                         springref=sref, stiffness=FB['stiffness'] * TORQUE,
                         damping=FB['damping_flight'] * TORQUE, armature=FB['armature'] * TORQUE,
                         solref_limit=[1e-4, 1.0])
        # visual mesh re-posed onto the fluid ellipsoid; massless
        mg = spec.geom(s + 'Wing')
        _, t, qm = wing_mesh_pose(old[s], epos, equat)
        qg = _quat_mul(qm, mg.quat)
        # geom frame = R_new * (R_oldgeom * v + p_oldgeom) + t
        Rm = np.zeros(9)
        mujoco.mju_quat2Mat(Rm, qm)
        mg.pos = Rm.reshape(3, 3) @ np.asarray(mg.pos) + t
        mg.quat = _norm(qg)
        mg.mass = 0.0
        mg.group = 1
        # flybody-style inertial box and fluid ellipsoid (same size and pose)
        wb.add_geom(name=f'wing_{side}_inertial', type=mujoco.mjtGeom.mjGEOM_BOX, size=size,
                    pos=epos, quat=equat, mass=wm, contype=0, conaffinity=0, group=4,
                    rgba=[0, 0, 0, 0])
        fg = wb.add_geom(name=f'wing_{side}_fluid', type=mujoco.mjtGeom.mjGEOM_ELLIPSOID,
                         size=size, pos=epos, quat=equat, mass=0.0, contype=0, conaffinity=0,
                         group=3, rgba=[0.5, 0.7, 1, 0.3])
        fg.fluid_ellipsoid = 1.0
        fg.fluid_coefs = list(fc)
        if actuator == 'flybody':
            g = FB['gain_flight'] * TORQUE if kp is None else kp
            for jn, *_ in FB['joints']:
                spec.add_actuator(name=f'wing_{jn}_{side}', target=f'wing_{jn}_{side}',
                                  trntype=mujoco.mjtTrn.mjTRN_JOINT,
                                  gainprm=[g] + [0] * 9, ctrlrange=[-1, 1],
                                  ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE)
        elif actuator == 'position':
            g = FB['gain_flight'] * TORQUE if kp is None else kp
            for jn, _, rng, _ in FB['joints']:
                a = spec.add_actuator(name=f'wing_{jn}_{side}', target=f'wing_{jn}_{side}',
                                      trntype=mujoco.mjtTrn.mjTRN_JOINT)
                a.set_to_position(kp=g)
                a.ctrlrange = rng
                a.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
                a.forcerange = [-g, g]
                a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        elif actuator == 'pd':
            # PD position servo: force = kp (ctrl - q) - kv qdot; ctrl = target + (kv/kp) target'
            # (velocity feed-forward) is set every physics step by the pattern generator.
            g = 5e4 if kp is None else kp
            for jn, *_ in FB['joints']:
                a = spec.add_actuator(name=f'wing_{jn}_{side}', target=f'wing_{jn}_{side}',
                                      trntype=mujoco.mjtTrn.mjTRN_JOINT)
                a.set_to_position(kp=g, kv=20.0 if kv is None else kv)
                a.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    model = spec.compile()
    if out_xml:
        with open(out_xml, 'w') as f:
            f.write(spec.to_xml())
    return spec, model


def report(model):
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    tot = model.body_subtreemass[0]
    print(f'bodies {model.nbody}: {[model.body(i).name for i in range(model.nbody)]}')
    print(f'nq {model.nq} nv {model.nv} nu {model.nu} ngeom {model.ngeom}')
    print(f'total mass {tot:.4e} g (textbook D. melanogaster ~1e-3 g); weight m*g = {tot*9810:.3f} g mm/s^2')
    for s in ('LWing', 'RWing'):
        b = model.body(s)
        print(f'{s}: mass {b.mass[0]:.3e} g, principal inertia about wing CoM {b.inertia} g mm^2, '
              f'CoM in wing frame {b.ipos} mm, |CoM - hinge| {np.linalg.norm(b.ipos):.3f} mm')
        fg = model.geom('wing_%s_fluid' % ('left' if s[0] == 'L' else 'right'))
        a, c = fg.size[1], fg.size[2]
        tip = np.linalg.norm(fg.pos) + c
        print(f'  fluid ellipsoid half-sizes {fg.size} mm, planform area pi*b*c = {math.pi*a*c:.3f} mm^2,'
              f' hinge->tip ~ {tip:.3f} mm (textbook wing length ~2.5 mm, area ~2 mm^2)')
        m = b.mass[0]
        I_hinge = b.inertia + m * (np.linalg.norm(b.ipos) ** 2 - b.ipos ** 2)
        print(f'  inertia about hinge (approx, principal+parallel axis) ~ {I_hinge} g mm^2')
    com = d.subtree_com[model.body('Thorax').id]
    print('whole-fly CoM (world)', com, ' thorax origin', d.xpos[model.body('Thorax').id])
    return d


if __name__ == '__main__':
    ap = argparse.ArgumentParser()
    ap.add_argument('--xml', default=None)
    ap.add_argument('--wing-mass', type=float, default=None)
    a = ap.parse_args()
    _, m = build(out_xml=a.xml, wing_mass=a.wing_mass)
    report(m)
