//! The image at the end of the pipeline: linear RGB → PNG or PPM (8 bits) or OpenEXR or PFM
//! (32-bit float, linear, unclamped) on disk.
//!
//! One rule for every image rt writes (renders, `rt merge`, `rt diff --heatmap`): the extension
//! picks the format ([`format_for`]), and an unknown one is refused before any work. 8-bit
//! conversion follows the course: clamp each channel to [0, 1], scale by 255 and truncate (0.7 is
//! stored as 178). Float formats hold the renderer's values as they are. A file is written under a temporary name in the destination folder and renamed
//! into place only once complete, so an existing image is never left half-written.

use crate::util::fs::OutputDir;
use glam::Vec3;
use image::codecs::pnm::{PnmEncoder, PnmSubtype, SampleEncoding};
use image::{ImageEncoder, ImageFormat};
use std::io::BufWriter;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum ImageIoError {
    #[error("{}: unsupported image type {} (expected .png or .ppm for 8 bits, .exr or .pfm for linear float)", .path.display(), if .ext.is_empty() { "(no extension)".to_string() } else { format!("`.{}`", .ext) })]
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
    /// A partial image (`--tile`, `--crop`) is always a PNG, since its metadata is a PNG chunk.
    #[error("{}: a partial image must be a .png file (it carries its place in the full image)", .path.display())]
    PartialNotPng { path: PathBuf },
    /// A file `rt merge` cannot use as a partial image.
    #[error("{}: {message}", .path.display())]
    BadPartial { path: PathBuf, message: String },
}

/// One channel to 8 bits: clamp to [0, 1], then truncate `255 · c`. NaN becomes 0.
#[inline]
pub fn to_u8(c: f32) -> u8 {
    (c.clamp(0.0, 1.0) * 255.0) as u8
}

/// Linear RGB pixels to interleaved 8-bit RGB, each channel as [`to_u8`].
pub fn to_rgb8(pixels: &[Vec3]) -> Vec<u8> {
    let mut rgb = Vec::with_capacity(3 * pixels.len());
    // Eight pixels are three rows of eight channels.
    for eight in pixels.chunks(8) {
        let mut channels = [0.0f32; 24];
        for (c, p) in channels.chunks_exact_mut(3).zip(eight) {
            c.copy_from_slice(&p.to_array());
        }
        let mut bytes = [0u8; 24];
        for (b, c) in bytes.chunks_exact_mut(8).zip(channels.chunks_exact(8)) {
            b.copy_from_slice(&crate::simd::to_u8_lanes(c.try_into().expect("eight channels")));
        }
        rgb.extend_from_slice(&bytes[..3 * eight.len()]);
    }
    rgb
}

/// The image formats rt writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutputFormat {
    /// `.png`: 8-bit RGB.
    Png,
    /// `.ppm`: binary PPM (`P6`, maxval 255).
    Ppm,
    /// `.exr`: OpenEXR, 32-bit float RGB, linear (the `image` crate's encoder).
    Exr,
    /// `.pfm`: Portable Float Map (`PF`), 32-bit float RGB little-endian, rows bottom to top.
    Pfm,
}

impl OutputFormat {
    /// Whether the format holds linear floats (unclamped, unquantised) rather than 8 bits.
    pub fn is_float(self) -> bool {
        matches!(self, OutputFormat::Exr | OutputFormat::Pfm)
    }
}

/// The format for a file name, from its extension (any case).
pub fn format_for(path: &Path) -> Result<OutputFormat, ImageIoError> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    match ext.as_str() {
        "png" => Ok(OutputFormat::Png),
        "ppm" => Ok(OutputFormat::Ppm),
        "exr" => Ok(OutputFormat::Exr),
        "pfm" => Ok(OutputFormat::Pfm),
        _ => Err(ImageIoError::UnsupportedFormat { path: path.to_path_buf(), ext }),
    }
}

/// Writes a render (linear RGB, row-major from the top left) in the format of `path`'s
/// extension: 8 bits with the course's truncation, or the floats as they are; atomically like
/// [`write_rgb8`].
pub fn write_image(path: &Path, width: u32, height: u32, pixels: &[Vec3]) -> Result<(), ImageIoError> {
    format_for(path)?;
    write_image_in(&folder_of(path)?, path, width, height, pixels)
}

/// [`write_image`] into `dir`, the folder of `path` opened before the render.
pub fn write_image_in(
    dir: &OutputDir,
    path: &Path,
    width: u32,
    height: u32,
    pixels: &[Vec3],
) -> Result<(), ImageIoError> {
    match format_for(path)? {
        OutputFormat::Png | OutputFormat::Ppm => write_rgb8_in(dir, path, width, height, &to_rgb8(pixels)),
        format => {
            let floats: Vec<f32> = pixels.iter().flat_map(|p| p.to_array()).collect();
            write_float(dir, path, format, width, height, &floats)
        }
    }
}

/// Writes 8-bit RGB to `path` in the format of its extension through a temporary file that is
/// renamed into place when complete; on any error the temporary is removed and `path` untouched.
/// A float format gets the values divided by 255.
pub fn write_rgb8(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<(), ImageIoError> {
    format_for(path)?;
    write_rgb8_in(&folder_of(path)?, path, width, height, rgb)
}

/// [`write_rgb8`] into `dir`, the folder of `path` opened before the render.
pub fn write_rgb8_in(
    dir: &OutputDir,
    path: &Path,
    width: u32,
    height: u32,
    rgb: &[u8],
) -> Result<(), ImageIoError> {
    let format = format_for(path)?;
    if format.is_float() {
        let floats: Vec<f32> = rgb.iter().map(|&c| f32::from(c) / 255.0).collect();
        return write_float(dir, path, format, width, height, &floats);
    }
    write_atomically(dir, path, |w| {
        let color = image::ExtendedColorType::Rgb8;
        let encoded = if format == OutputFormat::Ppm {
            // Binary PPM (P6); the crate's default PNM subtype would be PAM (P7).
            PnmEncoder::new(w)
                .with_subtype(PnmSubtype::Pixmap(SampleEncoding::Binary))
                .write_image(rgb, width, height, color)
        } else {
            image::write_buffer_with_format(w, rgb, width, height, color, ImageFormat::Png)
        };
        encoded.map_err(|source| ImageIoError::Encode { path: path.to_path_buf(), source })
    })
}

/// Writes interleaved float RGB as OpenEXR or PFM into `dir`, atomically.
fn write_float(
    dir: &OutputDir,
    path: &Path,
    format: OutputFormat,
    width: u32,
    height: u32,
    rgb: &[f32],
) -> Result<(), ImageIoError> {
    write_atomically(dir, path, |w| match format {
        OutputFormat::Exr => image::codecs::openexr::OpenExrEncoder::new(w)
            .write_image(bytemuck::cast_slice(rgb), width, height, image::ExtendedColorType::Rgb32F)
            .map_err(|source| ImageIoError::Encode { path: path.to_path_buf(), source }),
        _ => {
            use std::io::Write;
            let write_err = |source| ImageIoError::Write { path: path.to_path_buf(), source };
            // A negative scale says little-endian; rows run from the bottom of the image up.
            write!(w, "PF\n{width} {height}\n-1.0\n").map_err(write_err)?;
            for row in rgb.chunks_exact(width as usize * 3).rev() {
                let bytes: Vec<u8> = row.iter().flat_map(|v| v.to_le_bytes()).collect();
                w.write_all(&bytes).map_err(write_err)?;
            }
            Ok(())
        }
    })
}

/// Creates a temporary for `path` in `dir` (the folder of `path`, opened before the work began),
/// lets `encode` fill it, syncs it and renames it onto `path` (see [`OutputDir`]); on any error
/// the temporary is removed and `path` is untouched.
fn write_atomically(
    dir: &OutputDir,
    path: &Path,
    encode: impl FnOnce(&mut BufWriter<std::fs::File>) -> Result<(), ImageIoError>,
) -> Result<(), ImageIoError> {
    let write_err = |source| ImageIoError::Write { path: path.to_path_buf(), source };
    let name =
        path.file_name().ok_or_else(|| write_err(std::io::Error::other("names a folder, not a file")))?;
    dir.write(name, encode, write_err)
}

/// The folder of `path`, opened for [`write_atomically`].
fn folder_of(path: &Path) -> Result<OutputDir, ImageIoError> {
    OutputDir::of(path).map_err(|source| ImageIoError::Write { path: path.to_path_buf(), source })
}

/// The keyword of the PNG `iTXt` chunk that makes a PNG a partial image.
pub const PARTIAL_KEYWORD: &str = "rt-partial";

/// Version of the [`PartInfo`] record; parts of another version are refused.
pub const PARTIAL_VERSION: u32 = 2;

/// Where a partial image belongs and what it was rendered from: the full image's size, the
/// rectangle it holds, every pixel-changing setting and a digest of every file the scene read.
/// Stored as JSON in an `iTXt` chunk `rt-partial`.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PartInfo {
    pub version: u32,
    pub width: u32,
    pub height: u32,
    pub region: crate::util::rect::PixelRect,
    pub settings: crate::compile::Settings,
    pub inputs: Vec<crate::scene::InputFile>,
}

impl PartInfo {
    pub fn to_text(&self) -> String {
        serde_json::to_string(self).expect("a PartInfo serialises")
    }

    pub fn from_text(text: &str) -> Result<PartInfo, String> {
        #[derive(serde::Deserialize)]
        struct Version {
            version: u32,
        }
        let version = serde_json::from_str::<Version>(text).map(|v| v.version).unwrap_or(1);
        if version != PARTIAL_VERSION {
            return Err(format!(
                "partial-image record of version {version}, not {PARTIAL_VERSION} (render the part again \
                 with this rt)"
            ));
        }
        let info: PartInfo =
            serde_json::from_str(text).map_err(|e| format!("bad partial-image record: {e}"))?;
        let (r, width, height) = (info.region, info.width, info.height);
        if !(r.x0 < r.x1 && r.y0 < r.y1 && r.x1 <= width && r.y1 <= height) {
            return Err(format!(
                "rectangle {} {} {} {} is not inside the {width}x{height} image",
                r.x0, r.y0, r.x1, r.y1
            ));
        }
        Ok(info)
    }
}

/// A partial image's name must end in `.png`.
pub fn check_partial_name(path: &Path) -> Result<(), ImageIoError> {
    match format_for(path) {
        Ok(OutputFormat::Png) => Ok(()),
        _ => Err(ImageIoError::PartialNotPng { path: path.to_path_buf() }),
    }
}

/// Writes the pixels of `info.region` (8-bit RGB) as a PNG with its `rt-partial` chunk,
/// atomically like [`write_rgb8`].
pub fn write_partial(path: &Path, info: &PartInfo, rgb: &[u8]) -> Result<(), ImageIoError> {
    check_partial_name(path)?;
    write_partial_in(&folder_of(path)?, path, info, rgb)
}

/// [`write_partial`] into `dir`, the folder of `path` opened before the render.
pub fn write_partial_in(
    dir: &OutputDir,
    path: &Path,
    info: &PartInfo,
    rgb: &[u8],
) -> Result<(), ImageIoError> {
    check_partial_name(path)?;
    let encode_err = |e: png::EncodingError| ImageIoError::Encode {
        path: path.to_path_buf(),
        source: image::ImageError::IoError(std::io::Error::other(e.to_string())),
    };
    write_atomically(dir, path, |w| {
        let mut encoder = png::Encoder::new(w, info.region.width(), info.region.height());
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        encoder.add_itxt_chunk(PARTIAL_KEYWORD.to_string(), info.to_text()).map_err(encode_err)?;
        let mut writer = encoder.write_header().map_err(encode_err)?;
        writer.write_image_data(rgb).map_err(encode_err)?;
        writer.finish().map_err(encode_err)
    })
}

/// Reads a partial image: its metadata, checked against its own size, and its 8-bit RGB pixels.
/// `max_pixels` bounds what is allocated for it.
pub fn read_partial(path: &Path, max_pixels: u64) -> Result<(PartInfo, Vec<u8>), ImageIoError> {
    let bad = |message: String| ImageIoError::BadPartial { path: path.to_path_buf(), message };
    let file = crate::util::fs::open_regular(path).map_err(|e| bad(format!("cannot read: {e}")))?;
    let limits = png::Limits { bytes: usize::try_from(max_pixels.saturating_mul(3)).unwrap_or(usize::MAX) };
    let decoder = png::Decoder::new_with_limits(std::io::BufReader::new(file), limits);
    let mut reader = decoder.read_info().map_err(|e| bad(format!("not a PNG rt can read: {e}")))?;
    let info_chunks = reader.info();
    let text = match info_chunks.utf8_text.iter().find(|c| c.keyword == PARTIAL_KEYWORD) {
        Some(c) => c.get_text().map_err(|e| bad(format!("unreadable `{PARTIAL_KEYWORD}` chunk: {e}")))?,
        // rt before partial-image version 2 wrote a tEXt chunk.
        None if info_chunks.uncompressed_latin1_text.iter().any(|c| c.keyword == PARTIAL_KEYWORD) => {
            "{\"version\":1}".to_string()
        }
        None => {
            return Err(bad(format!(
                "not a partial image (no `{PARTIAL_KEYWORD}` chunk; render it with --tile or --crop)"
            )));
        }
    };
    let info = PartInfo::from_text(&text).map_err(bad)?;
    let (w, h) = (reader.info().width, reader.info().height);
    if (w, h) != (info.region.width(), info.region.height()) {
        return Err(bad(format!(
            "holds {w}x{h} pixels but its chunk says {}x{}",
            info.region.width(),
            info.region.height()
        )));
    }
    let (color, depth) = reader.output_color_type();
    if (color, depth) != (png::ColorType::Rgb, png::BitDepth::Eight) {
        return Err(bad(format!("is {color:?} {depth:?}, not 8-bit RGB")));
    }
    let mut rgb = vec![0; reader.output_buffer_size().ok_or_else(|| bad("too large".to_string()))?];
    reader.next_frame(&mut rgb).map_err(|e| bad(format!("cannot decode: {e}")))?;
    rgb.truncate(w as usize * h as usize * 3);
    Ok((info, rgb))
}

/// The most bytes of pixel data [`read_pfm`] takes (the `image` crate's default allocation limit
/// for the formats it decodes).
pub const MAX_PFM_BYTES: u64 = 512 << 20;

/// Decodes a Portable Float Map (`PF` colour or `Pf` grey, either byte order, rows bottom to
/// top) into interleaved float RGB, top row first: `(width, height, pixels)`. `len` is the
/// file's length, which the header must agree with before any pixel memory is taken.
pub fn read_pfm(r: &mut impl std::io::BufRead, len: u64) -> Result<(u32, u32, Vec<f32>), String> {
    // The header: magic, width, height and scale, each ended by one white-space byte.
    let mut header = Vec::new();
    let mut words: Vec<String> = Vec::new();
    while words.len() < 4 {
        let mut byte = [0u8];
        r.read_exact(&mut byte).map_err(|_| "the PFM header ends early".to_string())?;
        header.push(byte[0]);
        if byte[0].is_ascii_whitespace() {
            if let Some(word) = std::str::from_utf8(&header).ok().map(str::trim).filter(|w| !w.is_empty()) {
                words.push(word.to_string());
            }
            header.clear();
        } else if header.len() > 32 {
            return Err("not a PFM header (PF or Pf, width, height, scale)".to_string());
        }
    }
    let channels = match words[0].as_str() {
        "PF" => 3,
        "Pf" => 1,
        _ => return Err(format!("not a PFM file (starts with `{}`, not PF or Pf)", words[0])),
    };
    let number = |w: &str, what: &str| {
        w.parse::<u32>()
            .ok()
            .filter(|&n| n > 0)
            .ok_or(format!("PFM {what} `{w}` is not a whole number above 0"))
    };
    let (width, height) = (number(&words[1], "width")?, number(&words[2], "height")?);
    let scale: f32 = words[3].parse().ok().filter(|s: &f32| *s != 0.0 && s.is_finite()).ok_or(format!(
        "PFM scale `{}` is not a number other than 0 (its sign gives the byte order)",
        words[3]
    ))?;
    let bytes = u64::from(width) * u64::from(height) * channels * 4;
    if bytes > MAX_PFM_BYTES {
        return Err(format!("a {width}x{height} PFM is over the limit of {MAX_PFM_BYTES} bytes of pixels"));
    }
    let header_len = words.iter().map(|w| w.len() as u64 + 1).sum::<u64>();
    if len < header_len + bytes {
        return Err(format!(
            "the file holds less than the {bytes} bytes of pixels of a {width}x{height} PFM"
        ));
    }
    let mut data = vec![0u8; bytes as usize];
    r.read_exact(&mut data).map_err(|e| format!("cannot read the PFM pixels: {e}"))?;
    let little = scale < 0.0;
    let values: Vec<f32> = data
        .chunks_exact(4)
        .map(|b| {
            let b = [b[0], b[1], b[2], b[3]];
            if little { f32::from_le_bytes(b) } else { f32::from_be_bytes(b) }
        })
        .collect();
    let row = width as usize * channels as usize;
    let mut rgb = Vec::with_capacity(width as usize * height as usize * 3);
    for line in values.chunks_exact(row).rev() {
        if channels == 3 {
            rgb.extend_from_slice(line);
        } else {
            rgb.extend(line.iter().flat_map(|&v| [v, v, v]));
        }
    }
    Ok((width, height, rgb))
}

/// Reads any image `image` can decode as 8-bit RGB: `(width, height, pixels)`.
pub fn read_rgb8(path: &Path) -> Result<(u32, u32, Vec<u8>), ImageIoError> {
    let img = image::open(path)
        .map_err(|source| ImageIoError::Read { path: path.to_path_buf(), source })?
        .to_rgb8();
    Ok((img.width(), img.height(), img.into_raw()))
}

#[cfg(test)]
mod tests {
    use super::{to_rgb8, to_u8};
    use glam::Vec3;

    /// The eight-lane conversion gives every channel what the scalar one does: NaN, infinities,
    /// values outside [0, 1], and each step of 1/255 with its neighbouring floats; for pixel
    /// counts that are not multiples of eight too.
    #[test]
    fn pixels_to_8_bits_as_channel_by_channel() {
        let mut values = vec![
            f32::NAN,
            -f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::MAX,
            f32::MIN,
            -1.0,
            -0.0,
            0.0,
            1e-40,
            1.0 - f32::EPSILON,
            1.0,
            1.0 + f32::EPSILON,
            2.0,
        ];
        for k in 0..=255u32 {
            let step = k as f32 / 255.0;
            values.extend([
                step,
                f32::from_bits(step.to_bits() + 1),
                f32::from_bits(step.to_bits().max(1) - 1),
            ]);
        }
        let pixels: Vec<Vec3> =
            values.chunks(3).map(|c| Vec3::new(c[0], c[c.len() / 2], c[c.len() - 1])).collect();
        for n in [0, 1, 7, 8, 9, 13, pixels.len()] {
            let expected: Vec<u8> = pixels[..n].iter().flat_map(|p| p.to_array().map(to_u8)).collect();
            assert_eq!(to_rgb8(&pixels[..n]), expected, "{n} pixels");
        }
    }
}
