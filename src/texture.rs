//! Images mapped onto models: loaded with `image` (PPM, PNG, JPEG), sampled with bilinear
//! filtering.
//!
//! Texels keep the file's 8-bit values (3 bytes a texel), standing for the value divided by 255,
//! with no gamma decoding, as the renderer
//! writes its images: a texel of 178 multiplies a colour by 178/255, and a texture of the colour a
//! scene would have used renders the same. Texture coordinates wrap (repeat); `v = 0` is the bottom
//! row of the image, as in OBJ files.

use crate::util::fs::human_bytes;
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
    /// Decoding would need more memory than the budget leaves; checked from the header, before
    /// anything is decoded.
    #[error(
        "texture {} is {width}x{height} pixels: decoding it would need {} and keeping it {}, {} in \
         all; the memory budget leaves {} (see --max-memory)",
        .path.display(),
        human_bytes(*.decode_bytes),
        human_bytes(*.keep_bytes),
        human_bytes(u128::from(*.decode_bytes) + u128::from(*.keep_bytes)),
        human_bytes(*.limit)
    )]
    TooLarge { path: PathBuf, width: u32, height: u32, decode_bytes: u64, keep_bytes: u64, limit: u64 },
}

/// Bytes a texture keeps per texel: 8-bit RGB.
pub const BYTES_PER_TEXEL: u64 = 3;

/// An RGB image of 8-bit texels, row-major from the top left; a texel `k` stands for `k / 255`.
#[derive(Clone, Debug, PartialEq)]
pub struct Texture {
    pub width: u32,
    pub height: u32,
    /// Shared, so that the compiled scene's copy of a description's texture is not a second
    /// copy of its texels (a grey 8000×8000 PNG peaked at 1.7 times its budget with two).
    texels: std::sync::Arc<Vec<[u8; 3]>>,
}

impl Texture {
    /// Loads an image file of any format `image` reads (by content, not by extension), read once
    /// as a regular file; see [`Texture::decode`] for `max_bytes`.
    pub fn load(path: &Path, max_bytes: u64) -> Result<Texture, TextureError> {
        let bytes = crate::util::fs::read_regular(path)
            .map_err(|e| TextureError::Read { path: path.to_path_buf(), reason: e.to_string() })?;
        Texture::decode(&bytes, path, max_bytes)
    }

    /// Decodes the bytes of an image file of any format `image` reads (by content); `path` names
    /// it in errors. Its decoded size, from the header, is checked against `max_bytes` (what
    /// decoding and keeping it need together) before anything is decoded.
    pub fn decode(bytes: &[u8], path: &Path, max_bytes: u64) -> Result<Texture, TextureError> {
        use image::ImageDecoder;
        let read = |reason: String| TextureError::Read { path: path.to_path_buf(), reason };
        let reader = image::ImageReader::new(std::io::Cursor::new(bytes));
        let reader = reader.with_guessed_format().map_err(|e| read(e.to_string()))?;
        let mut decoder = reader.into_decoder().map_err(|e| read(e.to_string()))?;
        let (width, height) = decoder.dimensions();
        if width == 0 || height == 0 {
            return Err(TextureError::Empty { path: path.to_path_buf() });
        }
        let texels = u64::from(width) * u64::from(height);
        let decode_bytes = decoder.total_bytes();
        let keep_bytes = texels * BYTES_PER_TEXEL;
        if decode_bytes.saturating_add(keep_bytes) > max_bytes {
            let path = path.to_path_buf();
            return Err(TextureError::TooLarge {
                path,
                width,
                height,
                decode_bytes,
                keep_bytes,
                limit: max_bytes,
            });
        }
        // The decoder's own allocations are held to the same budget.
        let mut limits = image::Limits::default();
        limits.max_alloc = Some(max_bytes);
        decoder.set_limits(limits).map_err(|e| read(e.to_string()))?;
        let image = image::DynamicImage::from_decoder(decoder).map_err(|e| read(e.to_string()))?;
        let mut texels: Vec<[u8; 3]> = Vec::with_capacity(texels as usize);
        match image {
            image::DynamicImage::ImageRgb8(rgb) => texels.extend(rgb.pixels().map(|p| p.0)),
            image::DynamicImage::ImageLuma8(grey) => texels.extend(grey.pixels().map(|p| [p.0[0]; 3])),
            other => texels.extend(other.into_rgb8().pixels().map(|p| p.0)),
        }
        Ok(Texture { width, height, texels: std::sync::Arc::new(texels) })
    }

    /// A texture from texels in [0, 1] (row-major from the top left), stored as 8-bit values
    /// (rounded); `None` unless there are `width · height > 0` of them.
    pub fn from_texels(width: u32, height: u32, texels: Vec<Vec3>) -> Option<Texture> {
        let to_u8 = |c: f32| (c.clamp(0.0, 1.0) * 255.0).round() as u8;
        (width > 0 && height > 0 && texels.len() == width as usize * height as usize).then(|| Texture {
            width,
            height,
            texels: std::sync::Arc::new(
                texels.iter().map(|t| [to_u8(t.x), to_u8(t.y), to_u8(t.z)]).collect(),
            ),
        })
    }

    /// Bytes the texels take.
    pub fn bytes(&self) -> u64 {
        self.texels.len() as u64 * BYTES_PER_TEXEL
    }

    /// The texel at column `x`, row `y` (from the top), wrapped into the image.
    #[inline]
    fn at(&self, x: i64, y: i64) -> Vec3 {
        let x = x.rem_euclid(i64::from(self.width)) as usize;
        let y = y.rem_euclid(i64::from(self.height)) as usize;
        let [r, g, b] = self.texels[y * self.width as usize + x];
        Vec3::new(f32::from(r), f32::from(g), f32::from(b)) / 255.0
    }

    /// Bilinear sample at texture coordinates `uv` (texel centres at (i + 0.5) / width), wrapping.
    pub fn sample(&self, uv: Vec2) -> Vec3 {
        if !uv.is_finite() {
            return self.at(0, 0);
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
