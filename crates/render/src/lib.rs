//! Offscreen snapshots of the body (paper Figs. 4-6: strips of the fly at chosen moments).
//!
//! MuJoCo renders through EGL with whatever OpenGL the machine has; on a CPU-only machine that is
//! Mesa's software rasteriser (llvmpipe; Debian's `libegl1`, `libegl-mesa0`, `libgl1-mesa-dri`,
//! installed by `scripts/setup.sh`). mujoco-rs's `renderer` feature loads `libEGL.so.1` at run
//! time, so only the binaries that render need it.
//!
//! A [`Snapshotter`] owns one renderer and one `MjData` on the body's model: [`Snapshotter::frame`]
//! sets the whole generalised position (`qpos`, as `eval` records it per step), runs MuJoCo's
//! forward kinematics (no dynamics: a snapshot is a pose) and renders it from a free camera that
//! looks at the thorax ([`Camera`]), and once more without the fly to measure how much of the
//! frame it fills ([`Frame::fly_coverage`]). [`Frame::write_png`] writes 8-bit RGB, no compression
//! options that vary: the same pose gives the same bytes on every run. [`strip`] renders one
//! recorded episode at evenly spaced moments (the snapshot strips).

#![deny(missing_docs)]

pub mod strip;

use anyhow::{anyhow, ensure, Context, Result};
use mujoco_rs::prelude::*;
use mujoco_rs::renderer::MjRenderer;
use std::path::Path;
use std::sync::Arc;

/// Where the free camera sits, relative to the point it looks at.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    /// Distance to the look-at point (model units: mm).
    pub distance: f64,
    /// MuJoCo's free-camera azimuth (degrees), added to the heading given to
    /// [`Snapshotter::frame`] (so a strip keeps its view as the fly turns away from it).
    pub azimuth_deg: f64,
    /// Elevation (degrees; negative looks down).
    pub elevation_deg: f64,
}

/// One rendered image, RGB, rows top to bottom.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// `width * height * 3` bytes.
    pub rgb: Vec<u8>,
    /// Share of the pixels where the fly is: those that differ from the same view rendered
    /// without the fly's geoms ([`flypipe_sim::vision::FLY_GROUPS`]); 0 when the fly is out of view.
    pub fly_coverage: f64,
}

impl Frame {
    /// Writes the frame as an 8-bit RGB PNG (written whole to `path.tmp`, then renamed).
    pub fn write_png(&self, path: &Path) -> Result<()> {
        let mut bytes = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut bytes, self.width, self.height);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            let mut w = enc.write_header().context("PNG header")?;
            w.write_image_data(&self.rgb).context("PNG data")?;
        }
        let tmp = path.with_extension("png.tmp");
        std::fs::write(&tmp, &bytes).with_context(|| format!("writing {}", tmp.display()))?;
        std::fs::rename(&tmp, path).with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))
    }
}

/// Renders poses of one model offscreen (module docs).
pub struct Snapshotter {
    renderer: MjRenderer,
    data: MjData<Arc<MjModel>>,
    width: u32,
    height: u32,
}

impl Snapshotter {
    /// A `width` x `height` renderer on `model` (at most the model's offscreen buffer,
    /// `<visual><global offwidth offheight>`, 640 x 480 unless the model says otherwise).
    pub fn new(model: &Arc<MjModel>, width: u32, height: u32) -> Result<Snapshotter> {
        ensure!(width > 0 && height > 0, "snapshot size {width} x {height} must be positive");
        let renderer = MjRenderer::new(model, width as usize, height as usize, 0)
            .map_err(|e| anyhow!("offscreen renderer ({width} x {height}) through EGL: {e} (on a machine without a display this needs libEGL and Mesa: scripts/setup.sh installs libegl1 libegl-mesa0 libgl1-mesa-dri)"))?;
        let mut renderer = renderer;
        // The whole fly: the head and thorax geoms the eye images leave out are drawn too.
        renderer.opts_mut().geomgroup[flypipe_sim::vision::HIDDEN_GROUP] = 1;
        Ok(Snapshotter { renderer, data: MjData::new(model.clone()), width, height })
    }

    /// The pose `qpos` (the model's whole generalised position) seen from `camera`, looking at
    /// `lookat` (mm), the camera's azimuth offset by `heading_rad` (the fly's reference heading).
    pub fn frame(&mut self, qpos: &[f64], lookat: [f64; 3], heading_rad: f64, camera: &Camera) -> Result<Frame> {
        let nq = self.data.qpos().len();
        ensure!(qpos.len() == nq, "a pose of {} values for a model with nq = {nq}", qpos.len());
        ensure!(qpos.iter().all(|x| x.is_finite()), "a pose with a non-finite value");
        self.data.qpos_mut().copy_from_slice(qpos);
        self.data.qvel_mut().fill(0.0);
        self.data.forward();
        let mut cam = MjvCamera::new_free(self.data.model());
        cam.lookat = lookat;
        cam.distance = camera.distance;
        cam.azimuth = heading_rad.to_degrees() + camera.azimuth_deg;
        cam.elevation = camera.elevation_deg;
        self.renderer.set_camera(cam);
        let rgb = self.render()?;
        // The same view without the fly: what differs is the fly.
        let groups = self.renderer.opts().geomgroup;
        for g in flypipe_sim::vision::FLY_GROUPS {
            self.renderer.opts_mut().geomgroup[g] = 0;
        }
        let empty = self.render();
        self.renderer.opts_mut().geomgroup = groups;
        let empty = empty?;
        let fly = rgb.chunks_exact(3).zip(empty.chunks_exact(3)).filter(|(a, b)| a != b).count();
        Ok(Frame { width: self.width, height: self.height, fly_coverage: fly as f64 / (rgb.len() / 3).max(1) as f64, rgb })
    }

    fn render(&mut self) -> Result<Vec<u8>> {
        self.renderer.sync_data(&mut self.data).map_err(|e| anyhow!("syncing the scene: {e}"))?;
        self.renderer.render().map_err(|e| anyhow!("rendering: {e}"))?;
        let rgb = self.renderer.rgb_flat().ok_or_else(|| anyhow!("the renderer returned no RGB image"))?.to_vec();
        ensure!(rgb.len() == (self.width * self.height * 3) as usize, "the renderer returned {} bytes for {} x {}", rgb.len(), self.width, self.height);
        Ok(rgb)
    }
}
