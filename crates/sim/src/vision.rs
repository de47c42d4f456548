//! Binocular vision (paper Sec. 4, App. B): two eye cameras on the NeuroMechFly head, the arena
//! they look at, and the eye images as observation values.
//!
//! - **Cameras** ([`EYES`]): flygym 1.2.1's `LEye_cam` / `REye_cam` (`config.yaml`
//!   `vision.sensor_positions`): on the `LEye` / `REye` bodies at (-0.03, +-0.38, 0) mm, Euler
//!   XYZ (1.57, 0, -0.47) and (-1.57, 3.14, 0.47) rad, so each looks sideways and a little
//!   forward. Field of view: flygym's 157 degrees per eye ([`FlyConfig::eye_fovy_deg`], our
//!   default; MuJoCo's `fovy` is the vertical angle of a square pinhole image, where flygym
//!   corrects a 450 x 512 fisheye image and samples 721 ommatidia; we keep the pinhole image).
//!   [`NeuroMechFly::build`] always adds them: cameras do not enter the dynamics.
//! - **What the eyes do not see**: flygym hides the head, eyes, antennae, front coxae and thorax
//!   while it renders the eyes ([`HIDDEN_SEGMENTS`]); here those geoms are put in geom group
//!   [`HIDDEN_GROUP`], which MuJoCo does not draw unless asked (the snapshots ask).
//! - **The arena** ([`Arena`]): a checkered floor and coloured pillars around the start, so that
//!   walking and turning change what the eyes see (`walk.vision.arena`, a parameter). Visual
//!   only: no geom of it collides (the
//!   ground's contacts are the explicit pairs of [`crate::neuromechfly`]).
//! - **The observation** ([`Eyes`]): each eye rendered offscreen (EGL; Mesa's software renderer
//!   on a CPU-only machine) at `render_px` x `render_px` RGB (the paper's 32 x 32), turned into
//!   gray (ITU-R BT.601 luma, in [0, 1]) and averaged over blocks down to `out_px` x `out_px`
//!   (the paper's 16 x 16): `2 * out_px^2` values, left eye first, rows top to bottom
//!   ([`to_gray`]).
//!
//! [`FlyConfig::eye_fovy_deg`]: crate::FlyConfig::eye_fovy_deg
//! [`NeuroMechFly::build`]: crate::NeuroMechFly::build

use anyhow::{anyhow, ensure, Result};
use mujoco_rs::prelude::*;
use mujoco_rs::renderer::MjRenderer;
use mujoco_rs::wrappers::mj_model::traits::ModelType;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// One eye camera.
pub struct EyeCamera {
    /// The camera's name.
    pub name: &'static str,
    /// The body it is attached to.
    pub parent: &'static str,
    /// Position in the parent (mm).
    pub pos: [f64; 3],
    /// Euler XYZ angles (rad).
    pub euler: [f64; 3],
}

/// The two eye cameras, left first (flygym 1.2.1 `config.yaml`).
pub const EYES: [EyeCamera; 2] = [
    EyeCamera { name: "LEye_cam", parent: "LEye", pos: [-0.03, 0.38, 0.0], euler: [1.57, 0.0, -0.47] },
    EyeCamera { name: "REye_cam", parent: "REye", pos: [-0.03, -0.38, 0.0], euler: [-1.57, 3.14, 0.47] },
];

/// The body's geoms flygym hides while rendering the eyes (`config.yaml`
/// `vision.hidden_segments`).
pub const HIDDEN_SEGMENTS: [&str; 14] = [
    "LFCoxa", "LEye", "LArista", "LFuniculus", "LPedicel", "RFCoxa", "REye", "RArista", "RFuniculus", "RPedicel", "Head", "Rostrum",
    "Haustellum", "Thorax",
];

/// The geom group of [`HIDDEN_SEGMENTS`]: MuJoCo's default visualisation options draw groups
/// 0-2 only, so the eyes never see these geoms; a snapshot turns the group on.
pub const HIDDEN_GROUP: usize = 4;

/// Every geom group the fly's own geoms are in: the body file's groups 1 and 2, and
/// [`HIDDEN_GROUP`]; the arena and the ground are group 0.
pub const FLY_GROUPS: [usize; 3] = [1, 2, HIDDEN_GROUP];

/// A pillar of the arena: a vertical cylinder standing on the floor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pillar {
    /// Centre on the floor, x (mm; the fly starts at the origin facing +x, +y on its left).
    pub x: f64,
    /// Centre on the floor, y (mm).
    pub y: f64,
    /// Radius (mm).
    pub radius: f64,
    /// Height (mm).
    pub height: f64,
    /// Colour, RGB in [0, 1].
    pub rgb: [f64; 3],
}

/// What the eyes look at (visual only; module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Arena {
    /// Side of one floor square (mm); 0 gives the plain grey floor.
    pub checker_mm: f64,
    /// The pillars.
    pub pillars: Vec<Pillar>,
}

impl Default for Arena {
    /// Our choice (`pipeline.yaml` `rollouts.params.walk.vision.arena` says the same): 2 mm
    /// squares (about a body length) and four pillars about 25 mm from the start, one per
    /// quadrant, each its own colour and height, so every heading shows a different scene and a
    /// turn shifts it across both eyes.
    fn default() -> Self {
        let pillar = |x: f64, y: f64, height: f64, rgb: [f64; 3]| Pillar { x, y, radius: 3.0, height, rgb };
        Arena {
            checker_mm: 2.0,
            pillars: vec![
                pillar(17.5, 17.5, 12.0, [0.84, 0.15, 0.16]),
                pillar(-17.5, 17.5, 8.0, [0.12, 0.47, 0.71]),
                pillar(-17.5, -17.5, 16.0, [0.17, 0.63, 0.17]),
                pillar(17.5, -17.5, 10.0, [0.95, 0.77, 0.06]),
            ],
        }
    }
}

impl Arena {
    /// A plain floor and no pillars (what the body had before the arena existed).
    pub fn plain() -> Arena {
        Arena { checker_mm: 0.0, pillars: vec![] }
    }

    /// Checks the sizes.
    pub fn check(&self) -> Result<()> {
        ensure!(self.checker_mm >= 0.0 && self.checker_mm.is_finite(), "arena.checker_mm must be >= 0, got {}", self.checker_mm);
        for (i, p) in self.pillars.iter().enumerate() {
            ensure!(p.radius > 0.0 && p.height > 0.0, "arena.pillars[{i}]: radius and height must be positive");
            ensure!(p.rgb.iter().all(|c| (0.0..=1.0).contains(c)), "arena.pillars[{i}].rgb must lie in [0, 1]");
            ensure!(p.x.is_finite() && p.y.is_finite(), "arena.pillars[{i}]: position must be finite");
        }
        Ok(())
    }

    /// The MJCF of the arena: the assets (`<asset>` content) and the world's visual geoms
    /// (`<worldbody>` content, the ground excepted).
    pub fn mjcf(&self) -> (String, String) {
        let mut assets = String::new();
        let mut geoms = String::new();
        if self.checker_mm > 0.0 {
            // The ground plane is 200 mm across; a 2D texture repeats `texrepeat` times over it
            // with texuniform off, and one checker texture holds 2 x 2 squares.
            let reps = 200.0 / (2.0 * self.checker_mm);
            assets.push_str(r#"<texture name="arena_checker" type="2d" builtin="checker" width="64" height="64" rgb1="0.86 0.86 0.82" rgb2="0.55 0.55 0.52"/>"#);
            assets.push_str(&format!(r#"<material name="arena_floor" texture="arena_checker" texrepeat="{reps} {reps}"/>"#));
        }
        for (i, p) in self.pillars.iter().enumerate() {
            geoms.push_str(&format!(
                r#"<geom name="arena_pillar_{i}" type="cylinder" pos="{} {} {}" size="{} {}" rgba="{} {} {} 1" contype="0" conaffinity="0" group="0"/>"#,
                p.x,
                p.y,
                p.height / 2.0,
                p.radius,
                p.height / 2.0,
                p.rgb[0],
                p.rgb[1],
                p.rgb[2]
            ));
        }
        (assets, geoms)
    }
}

/// The eye images' settings (the `walk.vision` block of the walking task).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VisionConfig {
    /// Whether the observation carries the eye images.
    pub enabled: bool,
    /// Rendered side per eye (pixels; the paper's 32).
    pub render_px: usize,
    /// Side after downsampling (pixels; the paper's 16); must divide `render_px`.
    pub out_px: usize,
    /// What the eyes see (also what the snapshots show): built into the body by every stage
    /// that runs the walking task, [`crate::world::World::build`].
    #[serde(default)]
    pub arena: Arena,
}

impl Default for VisionConfig {
    fn default() -> Self {
        VisionConfig { enabled: false, render_px: 32, out_px: 16, arena: Arena::default() }
    }
}

impl VisionConfig {
    /// Checks the sizes.
    pub fn check(&self) -> Result<()> {
        self.arena.check()?;
        ensure!(self.render_px > 0 && self.out_px > 0, "vision: render_px and out_px must be positive");
        ensure!(self.render_px % self.out_px == 0, "vision: out_px ({}) must divide render_px ({})", self.out_px, self.render_px);
        Ok(())
    }

    /// Observation values the eyes add: `2 * out_px^2` when enabled, else 0.
    pub fn obs_len(&self) -> usize {
        if self.enabled {
            2 * self.out_px * self.out_px
        } else {
            0
        }
    }
}

/// `rgb` (`px` x `px` RGB bytes, rows top to bottom) as gray in [0, 1] (BT.601 luma), averaged
/// over `px / out_px` square blocks into `out` (`out_px^2` values). The sums run in a fixed
/// order, so the result is the same on every machine.
pub fn to_gray(rgb: &[u8], px: usize, out_px: usize, out: &mut [f32]) {
    assert!(rgb.len() == px * px * 3 && out.len() == out_px * out_px && px % out_px == 0, "to_gray: sizes do not fit");
    let f = px / out_px;
    let scale = 1.0 / (255.0 * (f * f) as f64);
    for by in 0..out_px {
        for bx in 0..out_px {
            let mut s = 0.0f64;
            for y in by * f..(by + 1) * f {
                for x in bx * f..(bx + 1) * f {
                    let p = &rgb[(y * px + x) * 3..(y * px + x) * 3 + 3];
                    s += 0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64;
                }
            }
            out[by * out_px + bx] = (s * scale) as f32;
        }
    }
}

/// Renders the two eyes of one model offscreen. Holds an EGL context: make one per thread that
/// renders (it is not `Send`).
pub struct Eyes {
    renderer: MjRenderer,
    cameras: [usize; 2],
    cfg: VisionConfig,
}

impl Eyes {
    /// A renderer for `model` (which must hold [`EYES`]) at `cfg.render_px` square.
    pub fn new(model: &MjModel, cfg: &VisionConfig) -> Result<Eyes> {
        cfg.check()?;
        let px = cfg.render_px;
        let renderer = MjRenderer::new(model, px, px, 0)
            .map_err(|e| anyhow!("eye renderer ({px} x {px}) through EGL: {e} (on a machine without a display this needs libEGL and Mesa: scripts/setup.sh installs libegl1 libegl-mesa0 libgl1-mesa-dri)"))?;
        let mut cameras = [0; 2];
        for (c, eye) in cameras.iter_mut().zip(&EYES) {
            *c = model.name_to_id(MjtObjBase::mjOBJ_CAMERA, eye.name).ok_or_else(|| anyhow!("the model has no camera {}", eye.name))?;
        }
        Ok(Eyes { renderer, cameras, cfg: cfg.clone() })
    }

    /// Draws the geoms the eyes leave out ([`HIDDEN_GROUP`]) too (for tests and pictures).
    pub fn show_hidden_group(&mut self, show: bool) {
        self.renderer.opts_mut().geomgroup[HIDDEN_GROUP] = show as u8;
    }

    /// Stops drawing the geoms of `groups` (a benchmark's probe of where the time goes).
    pub fn hide_groups(&mut self, groups: &[usize]) {
        for &g in groups {
            self.renderer.opts_mut().geomgroup[g] = 0;
        }
    }

    /// Both eyes' RGB images (`render_px^2 * 3` bytes each, left first) of the state in `data`
    /// (its kinematics must be current, as after a physics step or `forward`).
    pub fn rgb<M: ModelType>(&mut self, data: &mut MjData<M>) -> Result<[Vec<u8>; 2]> {
        let px = self.cfg.render_px;
        let mut out: [Vec<u8>; 2] = Default::default();
        for (img, &cam) in out.iter_mut().zip(&self.cameras) {
            self.renderer.set_camera(MjvCamera::new_fixed(cam));
            self.renderer.sync_data(data).map_err(|e| anyhow!("syncing the eye scene: {e}"))?;
            self.renderer.render().map_err(|e| anyhow!("rendering an eye: {e}"))?;
            let rgb = self.renderer.rgb_flat().ok_or_else(|| anyhow!("the eye renderer returned no image"))?;
            ensure!(rgb.len() == px * px * 3, "the eye renderer returned {} bytes for {px} x {px}", rgb.len());
            *img = rgb.to_vec();
        }
        Ok(out)
    }

    /// The eyes as observation values: `2 * out_px^2` grays in [0, 1] into `out` (module docs).
    pub fn observe<M: ModelType>(&mut self, data: &mut MjData<M>, out: &mut [f32]) -> Result<()> {
        let (px, op) = (self.cfg.render_px, self.cfg.out_px);
        ensure!(out.len() == 2 * op * op, "eye observation of {} values, expected {}", out.len(), 2 * op * op);
        let imgs = self.rgb(data)?;
        for (img, o) in imgs.iter().zip(out.chunks_exact_mut(op * op)) {
            to_gray(img, px, op, o);
        }
        Ok(())
    }
}

thread_local! {
    /// This thread's eye renderers, one per (model, settings); the model is held so that its
    /// address is never reused by another model while the renderer lives.
    static RENDERERS: std::cell::RefCell<Vec<(Arc<MjModel>, VisionConfig, Eyes)>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// The eye observation of `data` into `out`, with this thread's renderer for `model` (made on
/// first use: an EGL context per thread that renders, so parallel environments each render in
/// their own worker thread; the images do not depend on which thread renders, a test).
pub fn render_into(model: &Arc<MjModel>, data: &mut MjData<Arc<MjModel>>, cfg: &VisionConfig, out: &mut [f32]) -> Result<()> {
    RENDERERS.with(|cell| {
        let mut eyes = cell.borrow_mut();
        let i = match eyes.iter().position(|(m, c, _)| Arc::ptr_eq(m, model) && c == cfg) {
            Some(i) => i,
            None => {
                let e = Eyes::new(model, cfg)?;
                eyes.push((model.clone(), cfg.clone(), e));
                eyes.len() - 1
            }
        };
        eyes[i].2.observe(data, out)
    })
}

/// Makes this thread's eye renderer for `model` (when `cfg` is on), so that a machine that
/// cannot render is an error before any episode starts rather than a panic inside one.
pub fn check_renderer(model: &Arc<MjModel>, cfg: &VisionConfig) -> Result<()> {
    if !cfg.enabled {
        return Ok(());
    }
    let mut data = MjData::new(model.clone());
    data.forward();
    let mut out = vec![0f32; cfg.obs_len()];
    render_into(model, &mut data, cfg, &mut out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gray_is_luma_averaged_over_blocks() {
        // 4 x 4: the top-left 2 x 2 block white, the top-right red, the bottom half black.
        let mut rgb = vec![0u8; 4 * 4 * 3];
        for y in 0..2 {
            for x in 0..4 {
                let p = (y * 4 + x) * 3;
                if x < 2 {
                    rgb[p..p + 3].copy_from_slice(&[255, 255, 255]);
                } else {
                    rgb[p] = 255;
                }
            }
        }
        let mut out = [0f32; 4];
        to_gray(&rgb, 4, 2, &mut out);
        assert!((out[0] - 1.0).abs() < 1e-6 && (out[1] - 0.299).abs() < 1e-6 && out[2] == 0.0 && out[3] == 0.0, "{out:?}");
        let mut one = [0f32; 1];
        to_gray(&rgb, 4, 1, &mut one);
        assert!((one[0] - (1.0 + 0.299) / 4.0).abs() < 1e-6);
    }

    #[test]
    fn sizes_are_checked() {
        assert!(VisionConfig { enabled: true, render_px: 32, out_px: 12, ..VisionConfig::default() }.check().is_err());
        assert_eq!(VisionConfig { enabled: true, ..VisionConfig::default() }.obs_len(), 512);
        assert_eq!(VisionConfig::default().obs_len(), 0);
        assert!(Arena { checker_mm: -1.0, pillars: vec![] }.check().is_err());
        Arena::default().check().unwrap();
    }
}
