//! Images mapped onto models: loaded with `image` (PPM, PNG, JPEG), sampled with bilinear
//! filtering.
//!
//! Texels keep the file's 8-bit values divided by 255, with no gamma decoding, as the renderer
//! writes its images: a texel of 178 multiplies a colour by 178/255, and a texture of the colour a
//! scene would have used renders the same. Texture coordinates wrap (repeat); `v = 0` is the bottom
//! row of the image, as in OBJ files.

use glam::{Vec2, Vec3};
use std::path::{Path, PathBuf};

/// Why a texture could not be loaded.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum TextureError {
    /// The file is missing, unreadable or not an image `image` decodes; `reason` is its message.
    #[error("cannot read texture {}: {reason}", .path.display())]
    Read { path: PathBuf, reason: String },
    #[error("texture {} has no pixels", .path.display())]
    Empty { path: PathBuf },
}

/// An RGB image in [0, 1], row-major from the top left.
#[derive(Clone, Debug, PartialEq)]
pub struct Texture {
    pub width: u32,
    pub height: u32,
    pub texels: Vec<Vec3>,
}

impl Texture {
    /// Loads an image file of any format `image` reads (by content, not by extension).
    pub fn load(path: &Path) -> Result<Texture, TextureError> {
        let bytes = crate::util::fs::read_regular(path)
            .map_err(|e| TextureError::Read { path: path.to_path_buf(), reason: e.to_string() })?;
        Texture::decode(&bytes, path)
    }

    /// Decodes the bytes of an image file of any format `image` reads (by content); `path` names
    /// it in errors.
    pub fn decode(bytes: &[u8], path: &Path) -> Result<Texture, TextureError> {
        let read = |reason: String| TextureError::Read { path: path.to_path_buf(), reason };
        let reader = image::ImageReader::new(std::io::Cursor::new(bytes));
        let reader = reader.with_guessed_format().map_err(|e| read(e.to_string()))?;
        let rgb = reader.decode().map_err(|e| read(e.to_string()))?.into_rgb8();
        let (width, height) = rgb.dimensions();
        if width == 0 || height == 0 {
            return Err(TextureError::Empty { path: path.to_path_buf() });
        }
        let texels = rgb.pixels().map(|p| Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32) / 255.0).collect();
        Ok(Texture { width, height, texels })
    }

    /// A texture from texels (row-major from the top left); `None` unless there are
    /// `width · height > 0` of them.
    pub fn from_texels(width: u32, height: u32, texels: Vec<Vec3>) -> Option<Texture> {
        (width > 0 && height > 0 && texels.len() == width as usize * height as usize).then_some(Texture {
            width,
            height,
            texels,
        })
    }

    /// The texel at column `x`, row `y` (from the top), wrapped into the image.
    #[inline]
    fn at(&self, x: i64, y: i64) -> Vec3 {
        let x = x.rem_euclid(i64::from(self.width)) as usize;
        let y = y.rem_euclid(i64::from(self.height)) as usize;
        self.texels[y * self.width as usize + x]
    }

    /// Bilinear sample at texture coordinates `uv` (texel centres at (i + 0.5) / width), wrapping.
    pub fn sample(&self, uv: Vec2) -> Vec3 {
        if !uv.is_finite() {
            return self.texels[0];
        }
        // Texel space with centres at integers; v counts from the bottom row.
        let x = uv.x.rem_euclid(1.0) * self.width as f32 - 0.5;
        let y = (1.0 - uv.y.rem_euclid(1.0)) * self.height as f32 - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let (x0, y0) = (x0 as i64, y0 as i64);
        let top = self.at(x0, y0).lerp(self.at(x0 + 1, y0), fx);
        let bottom = self.at(x0, y0 + 1).lerp(self.at(x0 + 1, y0 + 1), fx);
        top.lerp(bottom, fy)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bilinear_between_texel_centres() {
        // 2×1: black on the left, white on the right.
        let t = Texture::from_texels(2, 1, vec![Vec3::ZERO, Vec3::ONE]).unwrap();
        assert_eq!(t.sample(Vec2::new(0.25, 0.5)), Vec3::ZERO);
        assert_eq!(t.sample(Vec2::new(0.75, 0.5)), Vec3::ONE);
        assert!((t.sample(Vec2::new(0.5, 0.5)) - Vec3::splat(0.5)).abs().max_element() < 1e-6);
        // Wrapping: u = 1.25 is u = 0.25.
        assert_eq!(t.sample(Vec2::new(1.25, 0.5)), Vec3::ZERO);
    }

    #[test]
    fn v_counts_from_the_bottom_row() {
        // 1×2: red on top, blue below.
        let t = Texture::from_texels(1, 2, vec![Vec3::X, Vec3::Z]).unwrap();
        assert_eq!(t.sample(Vec2::new(0.5, 0.75)), Vec3::X);
        assert_eq!(t.sample(Vec2::new(0.5, 0.25)), Vec3::Z);
    }
}
