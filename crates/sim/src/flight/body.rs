//! The flight variant of the NeuroMechFly body, built from flygym's model file by spec edits:
//!
//! 1. every joint of the file removed, its angle in flygym's tripod pose (`pose_tripod.yaml`,
//!    read as flygym reads it: degrees), or the angles `leg_tuck` names instead (a flight
//!    tuck, [`flight_tuck`]; none by default), baked into its body's orientation: the legs, head
//!    and abdomen are one rigid body in the air, with no contacts;
//! 2. a free joint on `Thorax`, pitched nose-up by `body_pitch_deg` (flybody's flight pose);
//! 3. per wing (`LWing`, `RWing`, at NeuroMechFly's hinge) flybody's wing frame, its three hinge
//!    joints (yaw z, roll x, pitch y; ranges and spring references flybody's), an inertial box
//!    and a zero-mass fluid ellipsoid of flybody's size and pose (x 10 to mm), the ellipsoid
//!    with `fluidshape="ellipsoid"` and flybody's five coefficients; the NeuroMechFly wing mesh
//!    kept as a hidden, massless visual;
//! 4. a position servo per wing joint (`kp`, `kv`): the generator sets its target with velocity
//!    feed-forward every physics step ([`super::wingbeat`]);
//! 5. air: `density` and `viscosity` in mm-g-s, physics at `timestep` with the implicitfast
//!    integrator (the stiff servo is unstable under Euler), contacts off.
//!
//! The frame mapping: NeuroMechFly's and flybody's thorax frames share their convention (x to the
//! head, y to the left wing, z dorsal), so flybody's wing quaternions (relative to its thorax)
//! are used unchanged. Checked in the prototype (docs/findings/flight.md): at flybody's folded
//! rest angles the wing lies where NeuroMechFly's wing mesh rests.

use super::quat;
use crate::body::Data;
use anyhow::{anyhow, bail, Context, Result};
use mujoco_rs::prelude::*;
use mujoco_rs::wrappers::mj_editing::{MjtLimited, PositionConfig};
use std::path::Path;
use std::sync::Arc;

/// flybody's wing joints in the wing frame: name, axis, range (rad), spring reference (rad).
pub const WING_JOINTS: [(&str, [f64; 3], [f64; 2], f64); 3] =
    [("yaw", [0.0, 0.0, 1.0], [-1.5, 1.5], 1.5), ("roll", [1.0, 0.0, 0.0], [-1.0, 1.5], 0.7), ("pitch", [0.0, 1.0, 0.0], [-1.27, 2.92], -1.0)];

/// The two wings: NeuroMechFly's body name, flybody's side name, flybody's wing-frame
/// quaternion relative to the thorax, and the pose (mm, quaternion) of the inertial box and
/// fluid ellipsoid in the wing frame (flybody's x 10).
const WINGS: [(&str, &str, [f64; 4], [f64; 3], [f64; 4]); 2] = [
    ("LWing", "left", [0.0, -0.403, 0.0, -0.915], [0.263, -1.48, -0.289], [-0.685, -0.634, 0.265, -0.243]),
    ("RWing", "right", [0.0, 0.915, 0.0, -0.403], [-0.263, 1.48, 0.289], [0.243, 0.265, 0.634, -0.685]),
];

/// Gravity of NeuroMechFly's model (mm / s^2).
pub const GRAVITY: f64 = 9810.0;

/// The flight body's parameters (defaults: flybody's values in mm-g-s, and the servo the
/// prototype measured; `pipeline.yaml` will carry them once flight is a stage).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlightConfig {
    /// Body pitch of the flight pose, nose up (deg; flybody 47.5).
    pub body_pitch_deg: f64,
    /// Physics time step (s; flybody 5e-5).
    pub timestep: f64,
    /// Air density (g / mm^3; flybody 0.00128 g / cm^3).
    pub density: f64,
    /// Air viscosity (g / (mm s); flybody 0.000185 g / (cm s)).
    pub viscosity: f64,
    /// The fluid ellipsoid's coefficients: blunt drag, slender drag, angular drag, Kutta lift,
    /// Magnus lift (flybody's).
    pub fluid_coefs: [f64; 5],
    /// Mass of each wing (g; flybody 8e-6, NeuroMechFly's mesh 2.5e-6).
    pub wing_mass: f64,
    /// Half-sizes of each wing's box and ellipsoid (mm; flybody's x 10).
    pub wing_half_size: [f64; 3],
    /// Wing joint stiffness (g mm^2 / s^2 / rad; flybody 0.01 x 100).
    pub joint_stiffness: f64,
    /// Wing joint damping (g mm^2 / s / rad; flybody's flight task 0.00777 x 100).
    pub joint_damping: f64,
    /// Wing joint armature (g mm^2; flybody 1e-6 x 100).
    pub joint_armature: f64,
    /// Servo stiffness (g mm^2 / s^2 / rad): flybody's force actuators (gain 18 x 100) cannot
    /// follow its own 218 Hz template on this body (0.5 rad errors, measured), this one can.
    pub servo_kp: f64,
    /// Servo damping (g mm^2 / s / rad).
    pub servo_kv: f64,
    /// A flight tuck: joint angles that replace the tripod pose's for these joints, baked in as
    /// the rest of the pose is; empty keeps the tripod pose.
    pub leg_tuck: Vec<JointAngle>,
}

/// One joint's angle in a pose.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointAngle {
    /// flygym's joint name, e.g. `joint_LFTibia`.
    pub joint: String,
    /// The angle (deg).
    pub deg: f64,
}

impl Default for FlightConfig {
    fn default() -> Self {
        FlightConfig {
            body_pitch_deg: 47.5,
            timestep: 5e-5,
            density: 1.28e-6,
            viscosity: 1.85e-5,
            fluid_coefs: [1.0, 0.5, 1.5, 1.7, 1.0],
            wing_mass: 8e-6,
            wing_half_size: [0.005, 0.551, 1.14],
            joint_stiffness: 1.0,
            joint_damping: 0.777,
            joint_armature: 1e-4,
            servo_kp: 2e5,
            servo_kv: 40.0,
            leg_tuck: Vec::new(),
        }
    }
}

/// Our flight tuck (chosen by eye: no recorded tuck kinematics are in reach): every tibia folded
/// against its femur (140 deg at the femur-tibia joint), the middle and hind coxae swung back 45
/// deg so those legs trail under the abdomen, the front legs folded under the head. The legs are
/// fused into the thorax's rigid body: the tuck moves its centre of mass by ~0.02 mm and lowers
/// its roll inertia 30%. Not the default: the expert flies the tucked body (with roll gains
/// 0.85 x), but the MLP no longer imitates it at the demo's budget (docs/findings/flight.md;
/// the named experiment `flight-tuck`).
pub fn flight_tuck() -> Vec<JointAngle> {
    let mut t = Vec::new();
    for side in ["L", "R"] {
        for leg in ["F", "M", "H"] {
            t.push(JointAngle { joint: format!("joint_{side}{leg}Tibia"), deg: 140.0 });
        }
        for leg in ["M", "H"] {
            t.push(JointAngle { joint: format!("joint_{side}{leg}Coxa"), deg: 45.0 });
        }
    }
    t
}

/// The compiled flight body and where its parts sit in the model.
#[derive(Debug, Clone)]
pub struct FlightBody {
    /// The model.
    pub model: Arc<MjModel>,
    /// Its parameters.
    pub config: FlightConfig,
    /// qpos index of each wing joint: yaw, roll, pitch of the left wing, then of the right.
    pub wing_qpos: [usize; 6],
    /// dof index of each wing joint, same order.
    pub wing_dof: [usize; 6],
    /// The servo of each wing joint, same order.
    pub wing_actuator: [usize; 6],
    /// The `Thorax` body (it carries the free joint).
    pub thorax: usize,
    /// qpos index of the free joint (position, then quaternion).
    pub root_qpos: usize,
    /// dof index of the free joint (world linear, then body-frame angular).
    pub root_dof: usize,
}

/// flygym's tripod pose, as flygym reads it (`KinematicPose.from_yaml`: the numbers are
/// degrees): joint name -> rad.
fn tripod_pose(flygym_data_dir: &Path) -> Result<Vec<(String, f64)>> {
    let path = flygym_data_dir.join("pose/pose_tripod.yaml");
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() || line.trim() == "joints:" {
            continue;
        }
        let (k, v) = line.split_once(':').with_context(|| format!("{}:{}: expected `name: degrees`", path.display(), i + 1))?;
        let deg: f64 = v.trim().parse().with_context(|| format!("{}:{}: `{}` is not a number", path.display(), i + 1, v.trim()))?;
        out.push((k.trim().to_string(), deg.to_radians()));
    }
    Ok(out)
}

impl FlightBody {
    /// Builds the flight body from flygym's data folder.
    pub fn build(flygym_data_dir: &Path, cfg: &FlightConfig) -> Result<FlightBody> {
        crate::init();
        let xml = crate::neuromechfly_xml(flygym_data_dir);
        if !xml.is_file() {
            bail!("NeuroMechFly model {} not found (run scripts/setup.sh)", xml.display());
        }
        let mut pose = tripod_pose(flygym_data_dir)?;
        for a in &cfg.leg_tuck {
            let p = pose.iter_mut().find(|(n, _)| *n == a.joint).ok_or_else(|| anyhow!("leg_tuck: flygym's pose has no joint {}", a.joint))?;
            p.1 = a.deg.to_radians();
        }
        let mut spec = MjSpec::from_xml(&xml).map_err(|e| anyhow!("{e:?}")).with_context(|| format!("parsing {}", xml.display()))?;
        // 1. Joints out, their pose angles into the bodies' orientations (every joint of the file
        // sits at its body's origin; checked).
        let mut bodies: Vec<(String, [f64; 4], Vec<(String, [f64; 3])>)> = Vec::new();
        for b in spec.body_iter() {
            let joints: Vec<(String, [f64; 3])> = b.joint_iter(false).map(|j| (j.name().to_string(), *j.axis())).collect();
            for j in b.joint_iter(false) {
                if j.pos().iter().any(|x| x.abs() > 1e-12) {
                    bail!("{}: joint {} is not at its body's origin", xml.display(), j.name());
                }
            }
            if !joints.is_empty() {
                bodies.push((b.name().to_string(), *b.quat(), joints));
            }
        }
        for (name, q0, joints) in &bodies {
            let mut q = *q0;
            for (jn, axis) in joints {
                let angle = pose.iter().find(|(n, _)| n == jn).map_or(0.0, |p| p.1);
                q = quat::mul(q, quat::axis_angle(*axis, angle));
            }
            *spec.body_mut(name).ok_or_else(|| anyhow!("no body {name}"))?.quat_mut() = quat::normalise(q);
            for (jn, _) in joints {
                // SAFETY: each joint is deleted once, and no handle into the spec is held.
                unsafe { spec.joint_mut(jn).ok_or_else(|| anyhow!("no joint {jn}"))?.delete() }.map_err(|e| anyhow!("deleting joint {jn}: {e:?}"))?;
            }
        }
        // 2. The free body in its flight pose.
        {
            let thorax = spec.body_mut("Thorax").ok_or_else(|| anyhow!("{}: no body Thorax", xml.display()))?;
            *thorax.pos_mut() = [0.0, 0.0, 10.0];
            *thorax.quat_mut() = quat::axis_angle([0.0, 1.0, 0.0], -cfg.body_pitch_deg.to_radians());
            thorax.add_free_joint().set_name("root").map_err(|e| anyhow!("{e:?}"))?;
        }
        // 3. The wings.
        for (body, side, wq, gpos, gquat) in WINGS {
            let wb = spec.body_mut(body).ok_or_else(|| anyhow!("{}: no body {body}", xml.display()))?;
            *wb.quat_mut() = quat::normalise(wq);
            for (jn, axis, range, springref) in WING_JOINTS {
                let j = wb.add_joint();
                j.set_name(&format!("wing_{jn}_{side}")).map_err(|e| anyhow!("{e:?}"))?;
                j.set_type(MjtJoint::mjJNT_HINGE);
                *j.axis_mut() = axis;
                *j.range_mut() = range;
                j.set_limited(MjtLimited::mjLIMITED_TRUE);
                j.set_springref(springref);
                let s = j.stiffness_mut();
                *s = [0.0; 3];
                s[0] = cfg.joint_stiffness;
                let d = j.damping_mut();
                *d = [0.0; 3];
                d[0] = cfg.joint_damping;
                j.set_armature(cfg.joint_armature);
                *j.solref_limit_mut() = [1e-4, 1.0];
            }
            for (kind, suffix) in [(MjtGeomBase::mjGEOM_BOX, "inertial"), (MjtGeomBase::mjGEOM_ELLIPSOID, "fluid")] {
                let g = wb.add_geom();
                g.set_name(&format!("wing_{side}_{suffix}")).map_err(|e| anyhow!("{e:?}"))?;
                g.set_type(kind);
                *g.size_mut() = cfg.wing_half_size;
                *g.pos_mut() = gpos;
                *g.quat_mut() = quat::normalise(gquat);
                g.set_contype(0);
                g.set_conaffinity(0);
                if suffix == "inertial" {
                    g.set_mass(cfg.wing_mass);
                    g.set_group(4);
                    *g.rgba_mut() = [0.0; 4];
                } else {
                    g.set_mass(0.0);
                    g.set_group(1);
                    *g.rgba_mut() = [0.75, 0.8, 0.9, 0.45];
                    g.set_fluid_ellipsoid(1.0);
                    *g.fluid_coefs_mut() = cfg.fluid_coefs;
                }
            }
            let mesh = spec.geom_mut(body).ok_or_else(|| anyhow!("{}: no wing geom {body}", xml.display()))?;
            mesh.set_mass(0.0);
            mesh.set_group(5);
        }
        // 4. The servos.
        for (_, side, ..) in WINGS {
            for (jn, ..) in WING_JOINTS {
                let name = format!("wing_{jn}_{side}");
                let a = spec.add_actuator();
                a.set_name(&name).map_err(|e| anyhow!("{e:?}"))?;
                a.set_trntype(MjtTrn::mjTRN_JOINT);
                a.set_target(&name);
                a.set_to_position(PositionConfig::default().with_kp(cfg.servo_kp).with_kv(cfg.servo_kv)).map_err(|e| anyhow!("{e:?}"))?;
                a.set_ctrllimited(MjtLimited::mjLIMITED_FALSE);
            }
        }
        let mut model = spec.compile().map_err(|e| anyhow!("{e:?}")).context("compiling the flight body")?;
        // 5. Air and physics (the file's solver settings are for walking on contacts; there are none).
        let opt = model.opt_mut();
        opt.timestep = cfg.timestep;
        opt.integrator = MjtIntegrator::mjINT_IMPLICITFAST as i32;
        opt.density = cfg.density;
        opt.viscosity = cfg.viscosity;
        opt.disableflags |= MjtDisableBit::mjDSBL_CONTACT as i32;
        opt.iterations = 50;
        opt.tolerance = 1e-8;
        opt.noslip_iterations = 0;
        Self::from_model(Arc::new(model), cfg.clone())
    }

    fn from_model(model: Arc<MjModel>, config: FlightConfig) -> Result<FlightBody> {
        let m = &*model;
        let id = |t: MjtObjBase, n: &str| m.name_to_id(t, n).ok_or_else(|| anyhow!("the flight body has no {n}"));
        let mut wing_qpos = [0; 6];
        let mut wing_dof = [0; 6];
        let mut wing_actuator = [0; 6];
        for (wi, (_, side, ..)) in WINGS.iter().enumerate() {
            for (ji, (jn, ..)) in WING_JOINTS.iter().enumerate() {
                let name = format!("wing_{jn}_{side}");
                let j = id(MjtObjBase::mjOBJ_JOINT, &name)?;
                wing_qpos[3 * wi + ji] = m.jnt_qposadr()[j] as usize;
                wing_dof[3 * wi + ji] = m.jnt_dofadr()[j] as usize;
                wing_actuator[3 * wi + ji] = id(MjtObjBase::mjOBJ_ACTUATOR, &name)?;
            }
        }
        let root = id(MjtObjBase::mjOBJ_JOINT, "root")?;
        let (root_qpos, root_dof) = (m.jnt_qposadr()[root] as usize, m.jnt_dofadr()[root] as usize);
        let thorax = id(MjtObjBase::mjOBJ_BODY, "Thorax")?;
        Ok(FlightBody { wing_qpos, wing_dof, wing_actuator, thorax, root_qpos, root_dof, config, model })
    }

    /// The whole fly's mass (g).
    pub fn mass(&self) -> f64 {
        self.model.body_subtreemass()[self.thorax]
    }

    /// The fly's weight `m g` (g mm / s^2).
    pub fn weight(&self) -> f64 {
        self.mass() * GRAVITY
    }

    /// A fresh state at the flight pose (wings at their joints' zero).
    pub fn data(&self) -> Data {
        let mut d = MjData::new(self.model.clone());
        d.forward();
        d
    }

    /// Per wing (left, right): its mass (g), principal inertia about its centre of mass
    /// (g mm^2) and the centre of mass's distance from the hinge (mm).
    pub fn wings(&self) -> [(f64, [f64; 3], f64); 2] {
        let m = &*self.model;
        ["LWing", "RWing"].map(|n| {
            let b = m.name_to_id(MjtObjBase::mjOBJ_BODY, n).expect("wing bodies exist: checked at build");
            let ipos = m.body_ipos()[b];
            (m.body_mass()[b], m.body_inertia()[b], (ipos[0] * ipos[0] + ipos[1] * ipos[1] + ipos[2] * ipos[2]).sqrt())
        })
    }
}
