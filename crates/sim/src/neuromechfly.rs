//! NeuroMechFly (flygym 1.2.1) set up as flygym sets it up by default, through MuJoCo's
//! model-editing API (MjSpec).
//!
//! What [`NeuroMechFly::build`] does to `neuromechfly_seqik_kinorder_ypr.xml`, each step
//! mirroring `flygym/fly.py` and `flygym/arena/base.py` (defaults of `Fly(...)`,
//! `FlatTerrain()`, `Simulation(timestep=1e-4)`):
//! - the fly's `FlyBody` is attached under a new root body carrying a free joint, spawned at
//!   (0, 0, 0.5) mm (dm_control's `attach` + `freejoint`: this is the 57th body);
//! - a ground plane `ground` (100 x 100 mm, friction (1, 0.005, 0.0001), conaffinity 0);
//! - the arena around it (checkered floor, pillars: visual only, [`crate::vision::Arena`]);
//! - flygym's two eye cameras `LEye_cam` / `REye_cam`, and the head, eye, antenna, front coxa
//!   and thorax geoms in geom group 4, which the eye images leave out ([`crate::vision`]);
//! - 42 position actuators `actuator_position_joint_<leg><dof>`: kp 45, ctrlrange +-1e6,
//!   forcerange +-65 (limited);
//! - joint stiffness / damping: actuated 0.05 / 0.06; neck (`joint_Head*`) 10 / 1; passive
//!   Tarsus2-5 7.5 / 0.01; every other joint 1 / 1; every geom's friction (1, 0.005, 0.0001);
//! - contact pairs: every leg segment (Coxa, Femur, Tibia, Tarsus1-5 of each leg: 48 geoms)
//!   against the ground (friction = mean of fly and ground = (1, 1, 0.005, 1e-4, 1e-4)), and
//!   leg self-collision pairs between segments that are not the same or parent/child, added for
//!   both orders (geom1, geom2) and (geom2, geom1) as flygym's loop does: 48 + 2172 = 2220;
//!   solref (2e-4, 1e3), solimp (0.999, 0.9999, 0.001, 0.5, 2), margin 0;
//! - sensors: jointpos, jointvel, actuatorfrc per actuated joint; thorax framepos, framelinvel,
//!   framequat, frameangvel; FlyBody frame x/y/z axes; framepos of each Tarsus5; a site and a
//!   force sensor on each contact body (Tibia, Tarsus1-5 of each leg: flygym's contact sensor
//!   placements for the hybrid controller; the force sensors make MuJoCo compute `cfrc_ext`);
//! - 6 adhesion actuators on the Tarsus5 bodies, gain 40, ctrlrange [0, 1e6] (when adhesion is on).
//!
//! The physics options come from [`Physics`] (defaults: the file's own settings).

use crate::body::{Body, BodyLayout, Physics, LEGS};
use crate::vision::{Arena, EYES, HIDDEN_GROUP, HIDDEN_SEGMENTS};
use anyhow::{anyhow, bail, Context, Result};
use mujoco_rs::prelude::*;
use mujoco_rs::wrappers::mj_editing::{MjtLimited, PositionConfig};
use std::path::Path;
use std::sync::Arc;

pub use crate::body::LEG_DOFS;

/// The leg segments that collide (`preprogrammed.get_collision_geometries("legs")`), in chain
/// order; consecutive entries are parent and child.
pub const LEG_SEGMENTS: [&str; 8] = ["Coxa", "Femur", "Tibia", "Tarsus1", "Tarsus2", "Tarsus3", "Tarsus4", "Tarsus5"];

/// Contact sensor placements used by the hybrid turning controller.
pub const CONTACT_SEGMENTS: [&str; 6] = ["Tibia", "Tarsus1", "Tarsus2", "Tarsus3", "Tarsus4", "Tarsus5"];

/// Segments whose contact force is tested by the stumbling rule.
pub const STUMBLE_SEGMENTS: [&str; 3] = ["Tibia", "Tarsus1", "Tarsus2"];

/// The "stretch" initial pose of `flygym/data/pose/pose_stretch.yaml`, degrees, per leg in
/// [`LEG_DOFS`] order (legs LF, LM, LH, RF, RM, RH).
pub const STRETCH_POSE_DEG: [[f64; 7]; 6] = [
    [19.0, 0.0, 0.0, -130.0, 0.0, 0.0, 0.0],
    [0.0, 90.0, 0.0, -100.0, 0.0, 0.0, 0.0],
    [0.0, 150.0, 0.0, -100.0, 0.0, 0.0, 0.0],
    [19.0, 0.0, 0.0, -130.0, 0.0, 0.0, 0.0],
    [0.0, -90.0, 0.0, -100.0, 0.0, 0.0, 0.0],
    [0.0, -150.0, 0.0, -100.0, 0.0, 0.0, 0.0],
];

/// flygym's `Fly(...)` defaults that enter the model.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlyConfig {
    /// Position gain of the joint actuators (flygym `actuator_gain` 45).
    pub actuator_kp: f64,
    /// Symmetric force limit of the joint actuators (flygym `actuator_forcerange` 65).
    pub actuator_forcerange: f64,
    /// Actuated joints' stiffness (0.05).
    pub joint_stiffness: f64,
    /// Actuated joints' damping (0.06).
    pub joint_damping: f64,
    /// Other joints' stiffness (1).
    pub non_actuated_joint_stiffness: f64,
    /// Other joints' damping (1).
    pub non_actuated_joint_damping: f64,
    /// Neck joints' stiffness (10).
    pub neck_stiffness: f64,
    /// Passive Tarsus2-5 joints' stiffness (7.5).
    pub tarsus_stiffness: f64,
    /// Passive Tarsus2-5 joints' damping (0.01).
    pub tarsus_damping: f64,
    /// Sliding, torsional, rolling friction (1, 0.005, 0.0001), fly and ground alike.
    pub friction: [f64; 3],
    /// MuJoCo `solref` of the fly's contacts (flygym `contact_solref`).
    pub contact_solref: [f64; 2],
    /// MuJoCo `solimp` of the fly's contacts (flygym `contact_solimp`).
    pub contact_solimp: [f64; 5],
    /// Adhesion actuators on the Tarsus5 bodies (the hybrid controller uses them).
    pub enable_adhesion: bool,
    /// Adhesion gain (flygym `adhesion_force` 40).
    pub adhesion_force: f64,
    /// Leg self-collision pairs (flygym `self_collisions="legs"`).
    pub self_collisions: bool,
    /// Spawn position of the root (mm).
    pub spawn_pos: [f64; 3],
    /// Vertical field of view of each eye camera (degrees; flygym's 157 per eye,
    /// [`crate::vision`]).
    #[serde(default = "default_eye_fovy_deg")]
    pub eye_fovy_deg: f64,
    /// What the eyes (and the snapshots) see around the fly: visual only ([`crate::vision::Arena`]).
    #[serde(default)]
    pub arena: Arena,
}

fn default_eye_fovy_deg() -> f64 {
    157.0
}

impl Default for FlyConfig {
    fn default() -> Self {
        FlyConfig {
            actuator_kp: 45.0,
            actuator_forcerange: 65.0,
            joint_stiffness: 0.05,
            joint_damping: 0.06,
            non_actuated_joint_stiffness: 1.0,
            non_actuated_joint_damping: 1.0,
            neck_stiffness: 10.0,
            tarsus_stiffness: 7.5,
            tarsus_damping: 1e-2,
            friction: [1.0, 0.005, 0.0001],
            contact_solref: [2e-4, 1e3],
            contact_solimp: [0.999, 0.9999, 0.001, 0.5, 2.0],
            enable_adhesion: true,
            adhesion_force: 40.0,
            self_collisions: true,
            spawn_pos: [0.0, 0.0, 0.5],
            eye_fovy_deg: default_eye_fovy_deg(),
            arena: Arena::default(),
        }
    }
}

/// The NeuroMechFly body.
pub struct NeuroMechFly {
    model: Arc<MjModel>,
    layout: BodyLayout,
}

/// The world the fly is attached to: a ground plane (its contacts are explicit pairs with the
/// leg geoms, added below; its look only shows in rendered images), the arena's pillars (visual
/// only, [`crate::vision::Arena`]) and an overhead light (rendering only).
fn parent_xml(arena: &Arena) -> String {
    let (assets, geoms) = arena.mjcf();
    let floor = if arena.checker_mm > 0.0 { r#"material="arena_floor""# } else { r#"rgba="0.82 0.82 0.78 1""# };
    format!(
        r#"<mujoco model="neuromechfly">
  <compiler autolimits="true" boundmass="1e-06" boundinertia="1e-12" angle="radian" eulerseq="XYZ" fusestatic="true"/>
  <option gravity="0 0 -9810"/>
  <asset>{assets}</asset>
  <worldbody>
    <geom name="ground" type="plane" size="100 100 25" conaffinity="0" contype="0" {floor}/>
    {geoms}
    <light name="overhead" directional="true" pos="0 0 100" dir="0 0 -1" diffuse="0.7 0.7 0.7" ambient="0.25 0.25 0.25" castshadow="false"/>
    <body name="fly_root">
      <freejoint name="fly_root_free"/>
    </body>
  </worldbody>
</mujoco>"#
    )
}

fn joint_name(leg: &str, dof: &str) -> String {
    format!("joint_{leg}{dof}")
}

impl NeuroMechFly {
    /// Builds and compiles the body from the flygym `data/` folder.
    pub fn build(flygym_data_dir: &Path, cfg: &FlyConfig, physics: &Physics) -> Result<Self> {
        crate::init();
        let xml = crate::neuromechfly_xml(flygym_data_dir);
        if !xml.is_file() {
            bail!("NeuroMechFly model {} not found (run scripts/setup.sh)", xml.display());
        }
        let mut fly = MjSpec::from_xml(&xml).map_err(|e| anyhow!("{e:?}")).with_context(|| format!("parsing {}", xml.display()))?;
        cfg.arena.check()?;
        let mut spec = MjSpec::from_xml_string(&parent_xml(&cfg.arena)).map_err(|e| anyhow!("{e:?}"))?;
        let dir = xml.parent().unwrap().to_str().ok_or_else(|| anyhow!("non-UTF-8 path {}", xml.display()))?;
        spec.set_modelfiledir(dir);
        // Take the file's options and sizes, so the attach has nothing to reconcile.
        *spec.option_mut() = fly.option().clone();
        *spec.visual_mut() = fly.visual().clone();
        spec.set_memory(fly.memory());
        // The file's <size njmax nconmax> (4096 each), as dm_control's attach keeps them.
        // SAFETY: plain integer fields of a live spec; nothing else holds the spec.
        unsafe {
            let (nj, nc) = (fly.ffi().njmax, fly.ffi().nconmax);
            spec.ffi_mut().njmax = nj;
            spec.ffi_mut().nconmax = nc;
        }
        {
            let root = spec.body_mut("fly_root").ok_or_else(|| anyhow!("no fly_root"))?;
            *root.pos_mut() = cfg.spawn_pos;
            let fb = fly.body_mut("FlyBody").ok_or_else(|| anyhow!("{}: no body FlyBody", xml.display()))?;
            root.add_frame().attach_by_deep_copy(fb, "", "").map_err(|e| anyhow!("attaching FlyBody: {e:?}"))?;
        }
        Self::edit(&mut spec, cfg)?;
        let mut model = spec.compile().map_err(|e| anyhow!("{e:?}")).context("compiling NeuroMechFly")?;
        physics.apply(model.opt_mut())?;
        Self::from_model(Arc::new(model), cfg)
    }

    fn edit(spec: &mut MjSpec, cfg: &FlyConfig) -> Result<()> {
        let actuated: Vec<String> = LEGS.iter().flat_map(|l| LEG_DOFS.iter().map(move |d| joint_name(l, d))).collect();
        // Geom friction.
        for g in spec.geom_iter_mut() {
            if g.name() != "ground" {
                *g.friction_mut() = cfg.friction;
            }
        }
        if let Some(g) = spec.geom_mut("ground") {
            *g.friction_mut() = cfg.friction;
        }
        // Joint stiffness and damping.
        for j in spec.joint_iter_mut() {
            let name = j.name().to_string();
            if name == "fly_root_free" {
                continue;
            }
            let is_tarsus_passive = (2..=5).any(|i| name.ends_with(&format!("Tarsus{i}")) && name.starts_with("joint_"));
            let (k, c) = if actuated.contains(&name) {
                (cfg.joint_stiffness, cfg.joint_damping)
            } else if name == "joint_Head" || name == "joint_Head_roll" || name == "joint_Head_yaw" {
                (cfg.neck_stiffness, cfg.non_actuated_joint_damping)
            } else if is_tarsus_passive {
                (cfg.tarsus_stiffness, cfg.tarsus_damping)
            } else {
                (cfg.non_actuated_joint_stiffness, cfg.non_actuated_joint_damping)
            };
            let s = j.stiffness_mut();
            *s = [0.0; 3];
            s[0] = k;
            let d = j.damping_mut();
            *d = [0.0; 3];
            d[0] = c;
        }
        // Joint actuators.
        for jn in &actuated {
            if spec.joint(jn).is_none() {
                bail!("NeuroMechFly has no joint {jn}");
            }
            let a = spec.add_actuator();
            a.set_name(&format!("actuator_position_{jn}")).map_err(|e| anyhow!("{e:?}"))?;
            a.set_trntype(MjtTrn::mjTRN_JOINT);
            a.set_target(jn);
            a.set_to_position(PositionConfig::default().with_kp(cfg.actuator_kp)).map_err(|e| anyhow!("{e:?}"))?;
            a.set_ctrllimited(MjtLimited::mjLIMITED_TRUE);
            *a.ctrlrange_mut() = [-1e6, 1e6];
            a.set_forcelimited(MjtLimited::mjLIMITED_TRUE);
            *a.forcerange_mut() = [-cfg.actuator_forcerange, cfg.actuator_forcerange];
        }
        // Contact pairs.
        let mean_fr = cfg.friction; // fly and ground use the same friction: the mean is itself
        let pair_fr = [mean_fr[0], mean_fr[0], mean_fr[1], mean_fr[2], mean_fr[2]];
        let leg_geoms: Vec<(usize, usize, String)> = LEGS
            .iter()
            .enumerate()
            .flat_map(|(li, l)| LEG_SEGMENTS.iter().enumerate().map(move |(si, s)| (li, si, format!("{l}{s}"))))
            .collect();
        let add_pair = |spec: &mut MjSpec, name: String, g1: &str, g2: &str, fr: Option<[f64; 5]>| -> Result<()> {
            let p = spec.add_pair();
            p.set_name(&name).map_err(|e| anyhow!("{e:?}"))?;
            p.set_geomname1(g1);
            p.set_geomname2(g2);
            *p.solref_mut() = cfg.contact_solref;
            *p.solimp_mut() = cfg.contact_solimp;
            p.set_margin(0.0);
            p.set_condim(3);
            if let Some(fr) = fr {
                *p.friction_mut() = fr;
            }
            Ok(())
        };
        for (_, _, g) in &leg_geoms {
            if spec.geom(g).is_none() {
                bail!("NeuroMechFly has no geom {g}");
            }
            add_pair(spec, format!("ground_{g}"), g, "ground", Some(pair_fr))?;
        }
        if cfg.self_collisions {
            for (l1, s1, g1) in &leg_geoms {
                for (l2, s2, g2) in &leg_geoms {
                    let adjacent = l1 == l2 && (s1 + 1 == *s2 || s2 + 1 == *s1);
                    if g1 != g2 && !adjacent {
                        // flygym's pair keeps MuJoCo's default pair friction (1, 1, 0.005, 1e-4, 1e-4).
                        add_pair(spec, format!("{g1}_{g2}"), g1, g2, None)?;
                    }
                }
            }
        }
        // The eye cameras, and the geoms the eyes do not see (crate::vision).
        for eye in &EYES {
            let body = spec.body_mut(eye.parent).ok_or_else(|| anyhow!("NeuroMechFly has no body {}", eye.parent))?;
            let cam = body.add_camera();
            cam.set_name(eye.name).map_err(|e| anyhow!("{e:?}"))?;
            *cam.pos_mut() = eye.pos;
            cam.alt_mut().set_euler(&eye.euler);
            cam.set_mode(MjtCamLight::mjCAMLIGHT_FIXED);
            cam.set_fovy(cfg.eye_fovy_deg);
        }
        for g in HIDDEN_SEGMENTS {
            spec.geom_mut(g).ok_or_else(|| anyhow!("NeuroMechFly has no geom {g}"))?.set_group(HIDDEN_GROUP as i32);
        }
        // Sensors.
        for jn in &actuated {
            let s = spec.add_sensor();
            s.set_name(&format!("jointpos_{jn}")).map_err(|e| anyhow!("{e:?}"))?;
            s.set_type(MjtSensor::mjSENS_JOINTPOS);
            s.set_objtype(MjtObjBase::mjOBJ_JOINT);
            s.set_objname(jn);
            let s = spec.add_sensor();
            s.set_name(&format!("jointvel_{jn}")).map_err(|e| anyhow!("{e:?}"))?;
            s.set_type(MjtSensor::mjSENS_JOINTVEL);
            s.set_objtype(MjtObjBase::mjOBJ_JOINT);
            s.set_objname(jn);
            let s = spec.add_sensor();
            s.set_name(&format!("actuatorfrc_position_{jn}")).map_err(|e| anyhow!("{e:?}"))?;
            s.set_type(MjtSensor::mjSENS_ACTUATORFRC);
            s.set_objtype(MjtObjBase::mjOBJ_ACTUATOR);
            s.set_objname(&format!("actuator_position_{jn}"));
        }
        // Thorax and FlyBody have no joints and are fused into the root body at compile time
        // (fusestatic, as in flygym, giving 57 bodies); their frames are kept as sites.
        for b in ["Thorax", "FlyBody"] {
            let body = spec.body_mut(b).ok_or_else(|| anyhow!("NeuroMechFly has no body {b}"))?;
            let site = body.add_site();
            site.set_name(&format!("{b}_frame")).map_err(|e| anyhow!("{e:?}"))?;
            *site.size_mut() = [0.005; 3];
        }
        for (name, ty, site) in [
            ("thorax_pos", MjtSensor::mjSENS_FRAMEPOS, "Thorax_frame"),
            ("thorax_linvel", MjtSensor::mjSENS_FRAMELINVEL, "Thorax_frame"),
            ("thorax_quat", MjtSensor::mjSENS_FRAMEQUAT, "Thorax_frame"),
            ("thorax_angvel", MjtSensor::mjSENS_FRAMEANGVEL, "Thorax_frame"),
            ("thorax_orientx", MjtSensor::mjSENS_FRAMEXAXIS, "FlyBody_frame"),
            ("thorax_orienty", MjtSensor::mjSENS_FRAMEYAXIS, "FlyBody_frame"),
            ("thorax_orientz", MjtSensor::mjSENS_FRAMEZAXIS, "FlyBody_frame"),
        ] {
            let s = spec.add_sensor();
            s.set_name(name).map_err(|e| anyhow!("{e:?}"))?;
            s.set_type(ty);
            s.set_objtype(MjtObjBase::mjOBJ_SITE);
            s.set_objname(site);
        }
        for l in LEGS {
            let s = spec.add_sensor();
            s.set_name(&format!("{l}Tarsus5_pos")).map_err(|e| anyhow!("{e:?}"))?;
            s.set_type(MjtSensor::mjSENS_FRAMEPOS);
            s.set_objtype(MjtObjBase::mjOBJ_BODY);
            s.set_objname(&format!("{l}Tarsus5"));
        }
        for l in LEGS {
            for seg in CONTACT_SEGMENTS {
                let b = format!("{l}{seg}");
                let body = spec.body_mut(&b).ok_or_else(|| anyhow!("NeuroMechFly has no body {b}"))?;
                let site = body.add_site();
                site.set_name(&format!("{b}_site")).map_err(|e| anyhow!("{e:?}"))?;
                *site.size_mut() = [0.005; 3];
                let s = spec.add_sensor();
                s.set_name(&format!("force_{b}")).map_err(|e| anyhow!("{e:?}"))?;
                s.set_type(MjtSensor::mjSENS_FORCE);
                s.set_objtype(MjtObjBase::mjOBJ_SITE);
                s.set_objname(&format!("{b}_site"));
            }
        }
        if cfg.enable_adhesion {
            for l in LEGS {
                let b = format!("{l}Tarsus5");
                let a = spec.add_actuator();
                a.set_name(&format!("{b}_adhesion")).map_err(|e| anyhow!("{e:?}"))?;
                a.set_trntype(MjtTrn::mjTRN_BODY);
                a.set_target(&b);
                a.set_to_adhesion(cfg.adhesion_force).map_err(|e| anyhow!("{e:?}"))?;
                a.set_ctrllimited(MjtLimited::mjLIMITED_TRUE);
                *a.ctrlrange_mut() = [0.0, 1e6];
                a.set_forcelimited(MjtLimited::mjLIMITED_FALSE);
            }
        }
        Ok(())
    }

    fn from_model(model: Arc<MjModel>, cfg: &FlyConfig) -> Result<Self> {
        let m = &*model;
        let id = |t: MjtObjBase, n: &str| m.name_to_id(t, n).ok_or_else(|| anyhow!("compiled NeuroMechFly has no {} {n}", t as i32));
        let mut layout = BodyLayout {
            joint_names: vec![],
            joint_qpos: vec![],
            joint_dof: vec![],
            joint_actuator: vec![],
            adhesion_actuator: vec![],
            thorax_site: id(MjtObjBase::mjOBJ_SITE, "Thorax_frame")?,
            root: id(MjtObjBase::mjOBJ_BODY, "fly_root")?,
            free_qpos: 0,
            free_dof: 0,
            feet: [0; 6],
            leg_contact_bodies: Default::default(),
            stumble_bodies: Default::default(),
            joint_action_range: vec![],
            init_pose: vec![],
            spawn_pos: cfg.spawn_pos,
        };
        let fj = id(MjtObjBase::mjOBJ_JOINT, "fly_root_free")?;
        layout.free_qpos = m.jnt_qposadr()[fj] as usize;
        layout.free_dof = m.jnt_dofadr()[fj] as usize;
        for (li, l) in LEGS.iter().enumerate() {
            for (di, d) in LEG_DOFS.iter().enumerate() {
                let jn = joint_name(l, d);
                let j = id(MjtObjBase::mjOBJ_JOINT, &jn)?;
                layout.joint_qpos.push(m.jnt_qposadr()[j] as usize);
                layout.joint_dof.push(m.jnt_dofadr()[j] as usize);
                layout.joint_actuator.push(id(MjtObjBase::mjOBJ_ACTUATOR, &format!("actuator_position_{jn}"))?);
                layout.init_pose.push(STRETCH_POSE_DEG[li][di].to_radians());
                layout.joint_action_range.push([-std::f64::consts::PI, std::f64::consts::PI]);
                layout.joint_names.push(jn);
            }
            if cfg.enable_adhesion {
                layout.adhesion_actuator.push(id(MjtObjBase::mjOBJ_ACTUATOR, &format!("{l}Tarsus5_adhesion"))?);
            }
            layout.feet[li] = id(MjtObjBase::mjOBJ_BODY, &format!("{l}Tarsus5"))?;
            for seg in CONTACT_SEGMENTS {
                layout.leg_contact_bodies[li].push(id(MjtObjBase::mjOBJ_BODY, &format!("{l}{seg}"))?);
            }
            for seg in STUMBLE_SEGMENTS {
                layout.stumble_bodies[li].push(id(MjtObjBase::mjOBJ_BODY, &format!("{l}{seg}"))?);
            }
        }
        Ok(NeuroMechFly { model, layout })
    }
}

impl NeuroMechFly {
    /// The body with the per-joint action ranges `ranges` (rad, [`crate::action`]) instead of
    /// flygym's `[-pi, pi]`.
    pub fn with_action_ranges(mut self, ranges: Vec<[f64; 2]>) -> Result<Self> {
        crate::action::check_ranges(&ranges, self.layout.n_joints())?;
        self.layout.joint_action_range = ranges;
        Ok(self)
    }
}

impl Body for NeuroMechFly {
    fn name(&self) -> &str {
        "neuromechfly"
    }
    fn model(&self) -> &Arc<MjModel> {
        &self.model
    }
    fn layout(&self) -> &BodyLayout {
        &self.layout
    }
}
