//! One camera's frame renderer. Built once per camera (background and noise
//! table precomputed); each frame then costs a pass that copies the
//! background with noise added, plus drawing in the primitives' bounding
//! boxes. Rendering is a pure function of `(camera, params, scene, seq)`.

use super::background::render_background;
use super::camera::Camera;
use super::checkerboard::{BoardPose, BoardView, Checkerboard};
use super::draw::{Bgr, Canvas};
use super::drawlist::{DrawList, SphereLook};
use super::frame::Frame;
use super::noise::NoiseTable;
use super::scene::Scene;
use super::RenderError;

/// How frames look. Every field has a documented range, checked by
/// [`RenderParams::validate`].
#[derive(Debug, Clone, PartialEq)]
pub struct RenderParams {
    /// Seed of the background clutter and the sensor noise. Give each camera
    /// its own.
    pub seed: u64,
    /// Standard deviation of the sensor noise, digital numbers (0–20).
    pub noise_sigma: f64,
    /// Peak glow of a fully lit sphere just outside its rim, as a fraction
    /// of full scale (0–2).
    pub glow_gain: f32,
    /// How far the glow reaches beyond the rim, in sphere radii (0–5).
    pub glow_extent: f64,
    /// The arm body's colour, B G R (0–255): translucent grey silicone.
    pub body_bgr: [u8; 3],
}

impl Default for RenderParams {
    fn default() -> Self {
        RenderParams {
            seed: 0,
            noise_sigma: 2.5,
            glow_gain: 0.7,
            glow_extent: 1.5,
            body_bgr: [150, 160, 168],
        }
    }
}

impl RenderParams {
    /// The defaults with another seed.
    pub fn with_seed(seed: u64) -> Self {
        RenderParams {
            seed,
            ..RenderParams::default()
        }
    }

    /// Checks every field against its range.
    pub fn validate(&self) -> Result<(), RenderError> {
        let check = |name: &'static str, v: f64, lo: f64, hi: f64| {
            if v.is_finite() && (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(RenderError::BadParam {
                    name,
                    detail: format!("{v} is outside {lo}..={hi}"),
                })
            }
        };
        check("noise_sigma", self.noise_sigma, 0.0, 20.0)?;
        check("glow_gain", self.glow_gain as f64, 0.0, 2.0)?;
        check("glow_extent", self.glow_extent, 0.0, 5.0)
    }
}

/// A virtual camera's renderer.
#[derive(Debug, Clone)]
pub struct CameraRenderer {
    camera: Camera,
    params: RenderParams,
    background: Vec<u8>,
    noise: NoiseTable,
}

impl CameraRenderer {
    /// Checks the camera and parameters and precomputes the background and
    /// the noise table (tens of milliseconds).
    pub fn new(camera: Camera, params: RenderParams) -> Result<CameraRenderer, RenderError> {
        camera.validate()?;
        params.validate()?;
        let background = render_background(&camera, params.seed);
        let row_bytes = camera.width as usize * 3;
        let noise = NoiseTable::new(
            params.seed ^ 0x006e_6f69_7365,
            params.noise_sigma,
            row_bytes,
        );
        Ok(CameraRenderer {
            camera,
            params,
            background,
            noise,
        })
    }

    /// The camera it renders through.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// The precomputed background, BGR8 without noise.
    pub fn background(&self) -> &[u8] {
        &self.background
    }

    /// Its parameters.
    pub fn params(&self) -> &RenderParams {
        &self.params
    }

    /// Renders frame `seq` of `scene` into `out` (resized to the camera's
    /// size; its buffer is reused). `seq` picks the frame's noise.
    pub fn render_into(&self, scene: &Scene, seq: u64, out: &mut Frame) -> Result<(), RenderError> {
        scene.validate()?;
        let body: Bgr = self.params.body_bgr.map(f32::from);
        let look = SphereLook {
            glow_gain: self.params.glow_gain,
            glow_extent: self.params.glow_extent,
        };
        let mut list = DrawList::default();
        list.scene(&self.camera, scene, body);
        self.base_into(seq, out, |canvas| list.draw(canvas, look));
        Ok(())
    }

    /// [`CameraRenderer::render_into`] a new frame.
    pub fn render(&self, scene: &Scene, seq: u64) -> Result<Frame, RenderError> {
        let mut out = Frame::new(self.camera.width, self.camera.height);
        self.render_into(scene, seq, &mut out)?;
        Ok(out)
    }

    /// Renders `board` at `pose` (in front of the background, no arm), and
    /// returns its inner corners' true pixel positions.
    pub fn render_checkerboard(
        &self,
        board: &Checkerboard,
        pose: &BoardPose,
        seq: u64,
        out: &mut Frame,
    ) -> Result<BoardView, RenderError> {
        pose.validate()?;
        self.base_into(seq, out, |canvas| board.draw(canvas, &self.camera, pose));
        Ok(board.view(&self.camera, pose))
    }

    /// The background plus frame `seq`'s noise into `out`, then `draw`.
    fn base_into(&self, seq: u64, out: &mut Frame, draw: impl FnOnce(&mut Canvas)) {
        let (w, h) = (self.camera.width, self.camera.height);
        out.resize(w, h);
        let noise = self.noise.frame(seq, h);
        let stride = w as usize * 3;
        for (y, (dst, src)) in out
            .data
            .chunks_exact_mut(stride)
            .zip(self.background.chunks_exact(stride))
            .enumerate()
        {
            noise.add_row(y, src, dst);
        }
        let mut canvas = Canvas {
            data: &mut out.data,
            width: w as usize,
            height: h as usize,
            noise: Some(&noise),
        };
        draw(&mut canvas);
    }
}
