//! Primary rays: one through each pixel centre, in tiles, ordered in 4×2 pixel blocks so that each
//! run of eight consecutive rays is a coherent packet.

use crate::compile::Camera;
use crate::trace::Ray;

/// A rectangle of pixels: columns `x0..x1`, rows `y0..y1`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Tile {
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

impl Tile {
    pub fn width(&self) -> u32 {
        self.x1 - self.x0
    }

    pub fn height(&self) -> u32 {
        self.y1 - self.y0
    }

    pub fn pixel_count(&self) -> usize {
        self.width() as usize * self.height() as usize
    }
}

/// Splits a `width × height` image into tiles of `size × size` pixels, row by row.
pub fn tiles(width: u32, height: u32, size: u32) -> Vec<Tile> {
    let mut out = Vec::new();
    for y0 in (0..height).step_by(size as usize) {
        for x0 in (0..width).step_by(size as usize) {
            out.push(Tile { x0, y0, x1: (x0 + size).min(width), y1: (y0 + size).min(height) });
        }
    }
    out
}

/// Width and height of the pixel block that one packet covers.
pub const BLOCK: (u32, u32) = (4, 2);

/// Appends the primary rays of `tile` to `rays` and the tile-local index of each ray's pixel
/// (`(y - y0) · width + (x - x0)`) to `pixels`.
pub fn primary_rays(camera: &Camera, tile: &Tile, rays: &mut Vec<Ray>, pixels: &mut Vec<u32>) {
    for by in (tile.y0..tile.y1).step_by(BLOCK.1 as usize) {
        for bx in (tile.x0..tile.x1).step_by(BLOCK.0 as usize) {
            for y in by..(by + BLOCK.1).min(tile.y1) {
                for x in bx..(bx + BLOCK.0).min(tile.x1) {
                    let dir = camera.direction(x as f32 + 0.5, y as f32 + 0.5);
                    rays.push(Ray { origin: camera.eye, dir, t_min: 0.0, t_max: f32::INFINITY });
                    pixels.push((y - tile.y0) * tile.width() + (x - tile.x0));
                }
            }
        }
    }
}
