"""Frame-mapping check: wing hinge / ellipsoid centre / tip / normal in the Thorax frame for several joint angles (python frame_check.py)."""
import sys; sys.path.insert(0,'.')
import numpy as np, mujoco
from build_flight import build
_, m = build(body_pitch_deg=0)
d = mujoco.MjData(m)
th = m.body('Thorax').id
def tip(side, q):
    d.qpos[:] = m.qpos0; 
    for k,(jn,v) in enumerate(zip(['yaw','roll','pitch'], q)):
        d.qpos[m.jnt_qposadr[m.joint(f'wing_{jn}_{side}').id]] = v
    mujoco.mj_kinematics(m, d)
    g = m.geom(f'wing_{side}_fluid').id
    R = d.geom_xmat[g].reshape(3,3); c = d.geom_xpos[g]
    hinge = d.xpos[m.body(('L' if side=='left' else 'R')+'Wing').id]
    rel = lambda p: p - d.xpos[th]
    t = c + R[:,2]*m.geom_size[g][2]
    if np.dot(t-hinge, R[:,2])<0: t = c - R[:,2]*m.geom_size[g][2]
    return rel(hinge), rel(c), rel(t), R[:,0]   # normal
for side in ['left','right']:
    for q,name in [((0,0,0),'zero'), ((1.5,0.7,-1.0),'springref'), ((-0.8,-0.1,0.8),'template x=0 (stroke fwd)'), ((1.4,-0.1,0.8),'template x=pi (stroke back)'), ((0.3,0.15,2.15),'template x=pi/2 mid')]:
        h,c,t,n = tip(side,q); print(side, name, 'hinge',h.round(3),'centre',c.round(3),'tip',t.round(3),'normal',n.round(2))
# original NMF wing tip (folded) relative to thorax
print('NMF original folded wing tip (thorax frame): approx', np.array([-0.544,0.370,0.181])+np.array([-2.2886,0.0234*0+0.0234,-0.056])*[1,1,1])
