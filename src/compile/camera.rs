//! The pinhole camera of the course format and the primary rays it makes: one through each pixel
//! centre, in tiles, ordered in 4×2 pixel blocks so that each run of eight consecutive rays is a
//! coherent packet.

use crate::scene::CameraDesc;
use crate::util::ray::Ray;
use crate::util::rect::PixelRect;
use glam::Vec3;

/// The camera basis, from the course's construction: `w` points back from the view direction,
/// `u = normalize(up × w)`, `v = w × u`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub eye: Vec3,
    pub u: Vec3,
    pub v: Vec3,
    pub w: Vec3,
    /// tan(fovx / 2) and tan(fovy / 2).
    pub tan_half_fov: (f32, f32),
    pub width: u32,
    pub height: u32,
}

impl Camera {
    /// The camera basis of `c` for a `width × height` image (the vertical field of view is the
    /// scene's; the horizontal one follows from the aspect ratio).
    pub fn new(c: &CameraDesc, width: u32, height: u32) -> Camera {
        let w = (c.eye - c.center).normalize();
        let u = c.up.cross(w).normalize();
        let v = w.cross(u);
        let tan_y = (c.fovy_deg.to_radians() * 0.5).tan();
        let tan_x = tan_y * width as f32 / height as f32;
        Camera { eye: c.eye, u, v, w, tan_half_fov: (tan_x, tan_y), width, height }
    }

    /// The camera with its eye in render space (world − `origin`, from `f64`): see
    /// [`crate::compile::render_origin`].
    pub fn moved_by(mut self, origin: glam::DVec3) -> Camera {
        self.eye = (self.eye.as_dvec3() - origin).as_vec3();
        self
    }

    /// The normalised direction of the ray through image point (x, y), in pixels from the top left
    /// corner (pixel centres at i + 0.5).
    #[inline]
    pub fn direction(&self, x: f32, y: f32) -> Vec3 {
        let half_w = self.width as f32 * 0.5;
        let half_h = self.height as f32 * 0.5;
        let a = self.tan_half_fov.0 * ((x - half_w) / half_w);
        let b = self.tan_half_fov.1 * ((half_h - y) / half_h);
        (a * self.u + b * self.v - self.w).normalize()
    }
}

/// Width and height of the pixel block that one packet covers.
pub const BLOCK: (u32, u32) = (4, 2);

/// Appends the primary rays of `tile` to `rays` and the tile-local index of each ray's pixel
/// (`(y - y0) · width + (x - x0)`) to `pixels`.
pub fn primary_rays(camera: &Camera, tile: &PixelRect, rays: &mut Vec<Ray>, pixels: &mut Vec<u32>) {
    primary_rays_for(camera, tile, |_, _| (0.5, 0.5), rays, pixels)
}

/// [`primary_rays`] through point `offset(x, y)` of each pixel (x, y), in [0, 1)² from the pixel's
/// top left corner: one sample of each pixel (`--spp`, see `shade::PixelSample`).
#[inline]
pub fn primary_rays_for(
    camera: &Camera,
    tile: &PixelRect,
    offset: impl Fn(u32, u32) -> (f32, f32),
    rays: &mut Vec<Ray>,
    pixels: &mut Vec<u32>,
) {
    for by in (tile.y0..tile.y1).step_by(BLOCK.1 as usize) {
        for bx in (tile.x0..tile.x1).step_by(BLOCK.0 as usize) {
            for y in by..(by + BLOCK.1).min(tile.y1) {
                for x in bx..(bx + BLOCK.0).min(tile.x1) {
                    let (dx, dy) = offset(x, y);
                    let dir = camera.direction(x as f32 + dx, y as f32 + dy);
                    rays.push(Ray { origin: camera.eye, dir, t_min: 0.0, t_max: f32::INFINITY });
                    pixels.push((y - tile.y0) * tile.width() + (x - tile.x0));
                }
            }
        }
    }
}
