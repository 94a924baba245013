//! The image at the end of the pipeline: linear RGB → 8 bits → PNG or PPM on disk.
//!
//! Conversion follows the course: clamp each channel to [0, 1], scale by 255 and truncate (0.7 is
//! stored as 178). A file is written under a temporary name in the destination folder and renamed
//! into place only once complete, so an existing image is never left half-written.

use glam::Vec3;
use image::codecs::pnm::{PnmEncoder, PnmSubtype, SampleEncoding};
use image::{ImageEncoder, ImageFormat};
use std::io::BufWriter;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum ImageIoError {
    #[error("{}: unsupported image type {} (expected .png or .ppm)", .path.display(), if .ext.is_empty() { "(no extension)".to_string() } else { format!("`.{}`", .ext) })]
    UnsupportedFormat { path: PathBuf, ext: String },
    #[error("cannot write image {path}: {source}")]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot encode image {path}: {source}")]
    Encode {
        path: PathBuf,
        #[source]
        source: image::ImageError,
    },
    #[error("cannot read image {path}: {source}")]
    Read {
        path: PathBuf,
        #[source]
        source: image::ImageError,
    },
}

/// One channel to 8 bits: clamp to [0, 1], then truncate `255 · c`. NaN becomes 0.
#[inline]
pub fn to_u8(c: f32) -> u8 {
    (c.clamp(0.0, 1.0) * 255.0) as u8
}

/// Linear RGB pixels to interleaved 8-bit RGB.
pub fn to_rgb8(pixels: &[Vec3]) -> Vec<u8> {
    pixels.iter().flat_map(|p| [to_u8(p.x), to_u8(p.y), to_u8(p.z)]).collect()
}

/// The format for a file name, from its extension.
pub fn format_for(path: &Path) -> Result<ImageFormat, ImageIoError> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    match ext.as_str() {
        "png" => Ok(ImageFormat::Png),
        "ppm" => Ok(ImageFormat::Pnm),
        _ => Err(ImageIoError::UnsupportedFormat { path: path.to_path_buf(), ext }),
    }
}

/// Writes 8-bit RGB to `path` (PNG or binary PPM by extension) through a temporary file that is
/// renamed into place when complete; on any error the temporary is removed and `path` untouched.
pub fn write_rgb8(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<(), ImageIoError> {
    let format = format_for(path)?;
    let tmp = temporary_path(path);
    let write_err = |source| ImageIoError::Write { path: path.to_path_buf(), source };
    let result = (|| {
        let mut w = BufWriter::new(std::fs::File::create(&tmp).map_err(write_err)?);
        let color = image::ExtendedColorType::Rgb8;
        let encoded = if format == ImageFormat::Pnm {
            // Binary PPM (P6); the crate's default PNM subtype would be PAM (P7).
            PnmEncoder::new(&mut w)
                .with_subtype(PnmSubtype::Pixmap(SampleEncoding::Binary))
                .write_image(rgb, width, height, color)
        } else {
            image::write_buffer_with_format(&mut w, rgb, width, height, color, format)
        };
        encoded.map_err(|source| ImageIoError::Encode { path: path.to_path_buf(), source })?;
        let file = w.into_inner().map_err(|e| write_err(e.into_error()))?;
        file.sync_all().map_err(write_err)?;
        std::fs::rename(&tmp, path).map_err(write_err)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// `dir/.name.rt-<pid>.tmp` beside the destination, so the final rename stays on one file system.
pub fn temporary_path(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.rt-{}.tmp", std::process::id()))
}

/// Reads any image `image` can decode as 8-bit RGB: `(width, height, pixels)`.
pub fn read_rgb8(path: &Path) -> Result<(u32, u32, Vec<u8>), ImageIoError> {
    let img = image::open(path)
        .map_err(|source| ImageIoError::Read { path: path.to_path_buf(), source })?
        .to_rgb8();
    Ok((img.width(), img.height(), img.into_raw()))
}
