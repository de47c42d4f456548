//! The body interface: what the tasks and the expert need to know about a simulated fly.
//!
//! A body is a compiled MuJoCo model plus a [`BodyLayout`]: the indices of the actuated joints,
//! their actuators, the adhesion actuators, the thorax, the feet and the contact bodies, all in
//! one fixed leg order (LF, LM, LH, RF, RM, RH). The walking task and the expert only go through
//! this interface, so a second body (flybody) can be added by implementing [`Body`] for it.

use mujoco_rs::prelude::*;
use std::sync::Arc;

/// The six legs in the order every array in flypipe uses.
pub const LEGS: [&str; 6] = ["LF", "LM", "LH", "RF", "RM", "RH"];

/// The leg DoFs in flygym's order (`preprogrammed.all_leg_dofs`).
pub const LEG_DOFS: [&str; 7] = ["Coxa", "Coxa_roll", "Coxa_yaw", "Femur", "Femur_roll", "Tibia", "Tarsus1"];

/// A simulation state on a body's model.
pub type Data = MjData<Arc<MjModel>>;

/// Indices into the compiled model, in flypipe's fixed order.
#[derive(Debug, Clone)]
pub struct BodyLayout {
    /// Names of the actuated joints, legs in [`LEGS`] order, DoFs in the body's order.
    pub joint_names: Vec<String>,
    /// `qpos` address of each actuated joint.
    pub joint_qpos: Vec<usize>,
    /// `qvel` address of each actuated joint.
    pub joint_dof: Vec<usize>,
    /// Actuator (ctrl index) of each actuated joint.
    pub joint_actuator: Vec<usize>,
    /// Adhesion actuator (ctrl index) per leg, [`LEGS`] order (empty when adhesion is off).
    pub adhesion_actuator: Vec<usize>,
    /// Site at the thorax frame (position and orientation are read from it).
    pub thorax_site: usize,
    /// Body id of the root body that carries the free joint.
    pub root: usize,
    /// `qpos` address of the free joint (x, y, z, qw, qx, qy, qz).
    pub free_qpos: usize,
    /// `qvel` address of the free joint.
    pub free_dof: usize,
    /// Body id of the last tarsal segment (foot) per leg.
    pub feet: [usize; 6],
    /// Contact bodies per leg (tibia and tarsal segments); their `cfrc_ext` sums to the leg's
    /// contact force.
    pub leg_contact_bodies: [Vec<usize>; 6],
    /// Bodies per leg whose forward-opposing contact force triggers the stumbling rule
    /// (tibia, tarsus 1, tarsus 2).
    pub stumble_bodies: [Vec<usize>; 6],
    /// Per actuated joint, the joint-target range `[lo, hi]` (rad) that its normalised action
    /// `[-1, 1]` maps onto ([`crate::action`]).
    pub joint_action_range: Vec<[f64; 2]>,
    /// Initial actuated-joint angles (rad) at spawn.
    pub init_pose: Vec<f64>,
    /// Spawn position of the root (mm).
    pub spawn_pos: [f64; 3],
}

impl BodyLayout {
    /// Number of actuated joints.
    pub fn n_joints(&self) -> usize {
        self.joint_qpos.len()
    }
    /// Number of adhesion actuators.
    pub fn n_adhesion(&self) -> usize {
        self.adhesion_actuator.len()
    }
    /// Action size: joints then adhesion.
    pub fn n_action(&self) -> usize {
        self.n_joints() + self.n_adhesion()
    }
}

/// A simulated body.
pub trait Body: Send + Sync {
    /// Short name recorded in metrics, e.g. `neuromechfly`.
    fn name(&self) -> &str;
    /// The compiled model (shared between states and threads).
    fn model(&self) -> &Arc<MjModel>;
    /// Indices in flypipe's fixed order.
    fn layout(&self) -> &BodyLayout;

    /// A fresh state at spawn: root at the spawn position, actuated joints in the initial
    /// pose, controls holding that pose, adhesion off.
    fn spawn(&self) -> Data {
        let mut d = MjData::new(self.model().clone());
        let l = self.layout();
        {
            let q = d.qpos_mut();
            q[l.free_qpos..l.free_qpos + 3].copy_from_slice(&l.spawn_pos);
            q[l.free_qpos + 3..l.free_qpos + 7].copy_from_slice(&[1.0, 0.0, 0.0, 0.0]);
            for (i, &a) in l.joint_qpos.iter().enumerate() {
                q[a] = l.init_pose[i];
            }
        }
        {
            let c = d.ctrl_mut();
            for (i, &a) in l.joint_actuator.iter().enumerate() {
                c[a] = l.init_pose[i];
            }
            for &a in &l.adhesion_actuator {
                c[a] = 0.0;
            }
        }
        d.forward();
        d
    }
}

/// Contact force per leg ([`LEGS`] order) in the world frame, model units (g mm/s^2): the
/// `cfrc_ext` of the leg's contact bodies summed, minus the pull of the leg's adhesion actuator.
///
/// MuJoCo reports an adhering foot's contact force with the adhesion inside it (the constraint
/// pushes back against the actuator's pull: a fly standing with adhesion on shows its weight
/// plus 6 x 40 on its feet). As flygym's `Fly.get_observation` does, the actuator's force is
/// removed along the mean normal of the contacts that involve the adhesion body (normals
/// oriented towards that body); legs with no such contact are left as they are. flygym
/// subtracts the full gain whenever adhesion is on; here it is the actuator's force
/// (gain x level), which is the same for flygym's on/off adhesion.
pub fn leg_contact_forces(model: &MjModel, d: &Data, l: &BodyLayout) -> [[f64; 3]; 6] {
    let cf = d.cfrc_ext();
    let mut out = [[0.0; 3]; 6];
    for (leg, f) in out.iter_mut().enumerate() {
        for &b in &l.leg_contact_bodies[leg] {
            for k in 0..3 {
                f[k] += cf[b][3 + k];
            }
        }
    }
    if l.adhesion_actuator.is_empty() {
        return out;
    }
    let ncon = d.ffi().ncon.max(0) as usize;
    // SAFETY: `contact` holds `ncon` initialised contacts after mj_step / mj_forward.
    let contacts = if ncon == 0 { &[][..] } else { unsafe { std::slice::from_raw_parts(d.ffi().contact, ncon) } };
    let geom_body = model.geom_bodyid();
    let trn = model.actuator_trnid();
    let force = d.actuator_force();
    for (leg, &a) in l.adhesion_actuator.iter().enumerate() {
        let body = trn[a][0];
        let (mut n, mut count) = ([0.0; 3], 0usize);
        for c in contacts.iter().filter(|c| c.exclude == 0) {
            // The contact normal points from geom[0] to geom[1].
            let sign = if geom_body[c.geom[1] as usize] == body {
                1.0
            } else if geom_body[c.geom[0] as usize] == body {
                -1.0
            } else {
                continue;
            };
            for k in 0..3 {
                n[k] += sign * c.frame[k];
            }
            count += 1;
        }
        if count > 0 {
            for k in 0..3 {
                out[leg][k] -= force[a] * n[k] / count as f64;
            }
        }
    }
    out
}

/// Physics settings that are parameters (the model file's own are the defaults of
/// [`Physics::from_file`]; cheaper settings must be validated against the expert's gait).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Physics {
    /// Physics time step (s).
    pub timestep: f64,
    /// `euler`, `implicitfast`, `implicit` or `rk4`.
    pub integrator: String,
    /// `newton`, `cg` or `pgs`.
    pub solver: String,
    /// Maximum constraint-solver iterations.
    pub iterations: i32,
    /// Solver tolerance.
    pub tolerance: f64,
    /// No-slip solver iterations (0 turns it off).
    pub noslip_iterations: i32,
    /// Multi-point convex collision detection.
    pub multiccd: bool,
}

impl Physics {
    /// The settings written in flygym 1.2.1's NeuroMechFly file (what flygym runs).
    pub fn from_file() -> Self {
        Physics {
            timestep: 1e-4,
            integrator: "euler".into(),
            solver: "newton".into(),
            iterations: 1000,
            tolerance: 1e-12,
            noslip_iterations: 100,
            multiccd: true,
        }
    }

    /// The file's settings without the no-slip pass (`noslip_iterations` 0): about 3x faster
    /// on this model. `tests/expert.rs::fast_physics_keeps_the_gait` bounds what it changes in
    /// the expert's gait (forward speed within 10%, yaw rate within 0.5 rad/s, tripod phases).
    pub fn fast() -> Self {
        Physics { noslip_iterations: 0, ..Physics::from_file() }
    }

    /// Writes these settings into a model's options.
    pub fn apply(&self, opt: &mut MjOption) -> anyhow::Result<()> {
        opt.timestep = self.timestep;
        opt.integrator = match self.integrator.as_str() {
            "euler" => MjtIntegrator::mjINT_EULER,
            "implicitfast" => MjtIntegrator::mjINT_IMPLICITFAST,
            "implicit" => MjtIntegrator::mjINT_IMPLICIT,
            "rk4" => MjtIntegrator::mjINT_RK4,
            o => anyhow::bail!("unknown integrator {o:?} (euler, implicitfast, implicit, rk4)"),
        } as i32;
        opt.solver = match self.solver.as_str() {
            "newton" => MjtSolver::mjSOL_NEWTON,
            "cg" => MjtSolver::mjSOL_CG,
            "pgs" => MjtSolver::mjSOL_PGS,
            o => anyhow::bail!("unknown solver {o:?} (newton, cg, pgs)"),
        } as i32;
        opt.iterations = self.iterations;
        opt.tolerance = self.tolerance;
        opt.noslip_iterations = self.noslip_iterations;
        // MuJoCo 3.17: multi-point CCD is on unless disabled.
        let bit = MjtDisableBit::mjDSBL_MULTICCD as i32;
        if self.multiccd {
            opt.disableflags &= !bit;
        } else {
            opt.disableflags |= bit;
        }
        Ok(())
    }
}
