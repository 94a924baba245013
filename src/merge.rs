//! `rt merge`: partial images (`--tile K/N`, `--crop x0 y0 x1 y1`) back into the full image.
//!
//! Each partial image is a PNG whose `iTXt` chunk `rt-partial` records the full image's size, the
//! rectangle the PNG holds, the pixel-changing settings and a digest of every file the scene read
//! (see [`crate::image_io::PartInfo`]). Merging checks that every part agrees on size, settings
//! and input files (and names the first that differs), that every part's pixels match its
//! rectangle, and that the rectangles cover the image exactly once; the full image is then written
//! with the same encoder as a single render, so it is byte-identical to one.

use crate::image_io::{self, ImageIoError, PartInfo};
use crate::scene::Limits;
use std::path::{Path, PathBuf};

/// Why parts could not be merged.
#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    #[error("{0}")]
    Image(#[from] ImageIoError),
    #[error("{} is from another render than {}: {what}", .path.display(), .first.display())]
    Mismatch { path: PathBuf, first: PathBuf, what: String },
    #[error("{} overlaps {}: pixel ({x}, {y}) is in both", .path.display(), .other.display())]
    Overlap { path: PathBuf, other: PathBuf, x: u32, y: u32 },
    #[error(
        "the parts leave {missing} of the {width}x{height} pixels uncovered (the first at ({x}, {y})); \
         is a part missing?"
    )]
    Gap { missing: u64, width: u32, height: u32, x: u32, y: u32 },
    #[error("no partial images given")]
    Empty,
    /// An output that is not `.png` or `.ppm`: partial images hold 8-bit pixels, so a float image
    /// merged from them would not be a float render (and an unknown type is no image rt writes).
    #[error(
        "{}: rt merge writes .png or .ppm: partial images hold 8-bit pixels (render the whole image \
         to get .exr or .pfm)",
        .0.display()
    )]
    FloatOutput(PathBuf),
    #[error("{0}")]
    OverInput(#[from] crate::util::fs::OverInput),
}

/// What was merged.
#[derive(Debug)]
pub struct Merged {
    pub width: u32,
    pub height: u32,
    pub parts: usize,
}

/// Reads, checks and assembles `parts`, and writes the full image to `output` (PNG or PPM by
/// extension, atomically).
pub fn merge(parts: &[PathBuf], output: &Path) -> Result<Merged, MergeError> {
    // Not format_for's own error for an unknown type, which offers .exr and .pfm.
    if !image_io::format_for(output).is_ok_and(|f| !f.is_float()) {
        return Err(MergeError::FloatOutput(output.to_path_buf()));
    }
    if parts.iter().any(|p| crate::util::fs::same_file(p, output)) {
        return Err(
            crate::util::fs::OverInput { path: output.to_path_buf(), input: "one of the parts" }.into()
        );
    }
    let max_pixels = Limits::for_memory(crate::util::memory::default_budget()).max_pixels;
    let mut first: Option<(PathBuf, PartInfo)> = None;
    let mut image: Vec<u8> = Vec::new();
    // Which part wrote each pixel (index + 1; 0 = none yet), to report overlaps by name.
    let mut owner: Vec<u32> = Vec::new();
    for (index, path) in parts.iter().enumerate() {
        let (info, rgb) = image_io::read_partial(path, max_pixels)?;
        let (first_path, reference) = match &first {
            Some((p, r)) => (p.clone(), r.clone()),
            None => {
                let pixels = u64::from(info.width) * u64::from(info.height);
                if pixels > max_pixels {
                    return Err(ImageIoError::BadPartial {
                        path: path.clone(),
                        message: format!(
                            "the full image of {}x{} pixels is over the limit of {max_pixels} pixels",
                            info.width, info.height
                        ),
                    }
                    .into());
                }
                image = vec![0; pixels as usize * 3];
                owner = vec![0; pixels as usize];
                first = Some((path.clone(), info.clone()));
                (path.clone(), info.clone())
            }
        };
        let mismatch =
            |what: String| MergeError::Mismatch { path: path.clone(), first: first_path.clone(), what };
        if (info.width, info.height) != (reference.width, reference.height) {
            return Err(mismatch(format!(
                "full size {}x{}, not {}x{}",
                info.width, info.height, reference.width, reference.height
            )));
        }
        if let Some(what) = difference(&info, &reference) {
            return Err(mismatch(what));
        }
        let r = info.region;
        let w = r.width() as usize;
        for (row, src) in rgb.chunks_exact(w * 3).enumerate() {
            let y = r.y0 as usize + row;
            let start = y * info.width as usize + r.x0 as usize;
            if let Some(dx) = owner[start..start + w].iter().position(|&o| o != 0) {
                let other = parts[owner[start + dx] as usize - 1].clone();
                return Err(MergeError::Overlap {
                    path: path.clone(),
                    other,
                    x: r.x0 + dx as u32,
                    y: y as u32,
                });
            }
            owner[start..start + w].fill(index as u32 + 1);
            image[start * 3..(start + w) * 3].copy_from_slice(src);
        }
    }
    let Some((_, info)) = first else { return Err(MergeError::Empty) };
    let missing = owner.iter().filter(|&&o| o == 0).count() as u64;
    if missing > 0 {
        let at = owner.iter().position(|&o| o == 0).unwrap_or(0) as u64;
        let w = u64::from(info.width);
        return Err(MergeError::Gap {
            missing,
            width: info.width,
            height: info.height,
            x: (at % w) as u32,
            y: (at / w) as u32,
        });
    }
    image_io::write_rgb8(output, info.width, info.height, &image)?;
    Ok(Merged { width: info.width, height: info.height, parts: parts.len() })
}

/// The first way in which part `a` was rendered differently from part `b`: a pixel-changing
/// setting, or an input file (by name: another digest, or read by only one of them).
fn difference(a: &PartInfo, b: &PartInfo) -> Option<String> {
    if let Some((name, here, there)) = a.settings.differences(&b.settings).into_iter().next() {
        return Some(format!("setting {name} is {here}, not {there}"));
    }
    for file in &a.inputs {
        match b.inputs.iter().find(|f| f.name == file.name) {
            None => return Some(format!("it read {}, which the other did not", file.name)),
            Some(other) if other != file => {
                return Some(format!(
                    "input file {} differs ({} bytes, digest {}; not {} bytes, digest {})",
                    file.name, file.bytes, file.digest, other.bytes, other.digest
                ));
            }
            Some(_) => {}
        }
    }
    b.inputs
        .iter()
        .find(|f| !a.inputs.iter().any(|g| g.name == f.name))
        .map(|f| format!("it did not read {}, which the other did", f.name))
}
