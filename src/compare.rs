//! Image comparison: how far a render is from a reference, in the measures the tests and
//! `rt diff` report.
//!
//! - RMSE and PSNR over 8-bit channel values (peak 255).
//! - Relative MSE: the mean over channels of `(a − b)² / (b² + 0.01)`, with values in [0, 1] and
//!   `b` the reference (the form of Rousselle, Knaus and Zwicker, "Adaptive sampling and
//!   reconstruction using greedy error minimization", 2011; the 0.01 keeps dark pixels from
//!   dominating).
//! - The share of pixels whose largest channel difference exceeds a threshold.
//! - [`heatmap`]: the largest channel difference per pixel through a black–red–yellow–white ramp.
//!
//! - [`flip_mean`]: the mean LDR-FLIP error (Andersson et al., "FLIP: A Difference Evaluator for
//!   Alternating Images", HPG 2020), through the `nv-flip` crate (NVIDIA's C++ reference, built
//!   from source by cargo), at its default 67 pixels per degree.

/// Differences between two 8-bit RGB images of the same size.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Comparison {
    /// Pixels compared (all, or all but the edge pixels when edges are excluded).
    pub compared: usize,
    /// Pixels left out as edge pixels.
    pub edges: usize,
    /// Compared pixels where some channel differs by more than the threshold.
    pub over: usize,
    /// Root mean square difference over compared channels, in 8-bit units.
    pub rmse: f64,
    /// Largest channel difference among compared pixels.
    pub max_diff: u8,
    /// Relative mean squared error over compared channels: mean of `(a − b)² / (b² + 0.01)`, with
    /// `b` (the second image, the reference) and `a` in [0, 1].
    pub rel_mse: f64,
}

impl Comparison {
    /// Share of compared pixels over the threshold, in [0, 1].
    pub fn over_fraction(&self) -> f64 {
        self.over as f64 / self.compared.max(1) as f64
    }

    /// Peak signal-to-noise ratio in dB (infinite for identical images).
    pub fn psnr(&self) -> f64 {
        if self.rmse == 0.0 { f64::INFINITY } else { 20.0 * (255.0 / self.rmse).log10() }
    }
}

/// Whether pixel (x, y) sits on an edge of `img`: its 3×3 neighbourhood spans more than
/// `threshold` in some channel.
fn is_edge(img: &[u8], width: usize, height: usize, x: usize, y: usize, threshold: u8) -> bool {
    let (x0, x1) = (x.saturating_sub(1), (x + 1).min(width - 1));
    let (y0, y1) = (y.saturating_sub(1), (y + 1).min(height - 1));
    (0..3).any(|c| {
        let (mut lo, mut hi) = (u8::MAX, 0u8);
        for yy in y0..=y1 {
            for xx in x0..=x1 {
                let v = img[(yy * width + xx) * 3 + c];
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
        hi - lo > threshold
    })
}

/// Compares `a` with `b` (interleaved 8-bit RGB, `width × height`). With `exclude_edges`, pixels
/// that are edge pixels in either image (see the conformance notes) are left out.
pub fn compare(
    a: &[u8],
    b: &[u8],
    width: u32,
    height: u32,
    threshold: u8,
    exclude_edges: bool,
) -> Comparison {
    let (w, h) = (width as usize, height as usize);
    assert_eq!(a.len(), w * h * 3, "image a has the wrong size");
    assert_eq!(b.len(), w * h * 3, "image b has the wrong size");
    let mut result = Comparison { compared: 0, edges: 0, over: 0, rmse: 0.0, max_diff: 0, rel_mse: 0.0 };
    let mut sum_sq = 0.0f64;
    let mut sum_rel = 0.0f64;
    for y in 0..h {
        for x in 0..w {
            if exclude_edges && (is_edge(a, w, h, x, y, threshold) || is_edge(b, w, h, x, y, threshold)) {
                result.edges += 1;
                continue;
            }
            result.compared += 1;
            let i = (y * w + x) * 3;
            let mut worst = 0u8;
            for c in 0..3 {
                let d = a[i + c].abs_diff(b[i + c]);
                worst = worst.max(d);
                sum_sq += f64::from(d) * f64::from(d);
                let (x, r) = (f64::from(a[i + c]) / 255.0, f64::from(b[i + c]) / 255.0);
                sum_rel += (x - r) * (x - r) / (r * r + 0.01);
            }
            result.max_diff = result.max_diff.max(worst);
            if worst > threshold {
                result.over += 1;
            }
        }
    }
    result.rmse = (sum_sq / (3 * result.compared.max(1)) as f64).sqrt();
    result.rel_mse = sum_rel / (3 * result.compared.max(1)) as f64;
    result
}

/// The error image of `a` against `b`: per pixel the largest channel difference `e`, mapped from
/// black (0) through red and yellow to white (`full_scale` and above). Interleaved 8-bit RGB.
pub fn heatmap(a: &[u8], b: &[u8], width: u32, height: u32, full_scale: u8) -> Vec<u8> {
    let n = width as usize * height as usize;
    assert!(a.len() == n * 3 && b.len() == n * 3, "images of the wrong size");
    let scale = f32::from(full_scale.max(1));
    let mut out = Vec::with_capacity(n * 3);
    for (pa, pb) in a.chunks_exact(3).zip(b.chunks_exact(3)) {
        let e = (0..3).map(|c| pa[c].abs_diff(pb[c])).max().unwrap_or(0);
        let x = (f32::from(e) / scale).min(1.0) * 3.0;
        let ramp = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
        out.extend_from_slice(&[ramp(x), ramp(x - 1.0), ramp(x - 2.0)]);
    }
    out
}

/// What `rt diff` reports for two image files.
#[derive(Clone, Debug)]
pub struct FileDiff {
    pub width: u32,
    pub height: u32,
    pub threshold: u8,
    pub comparison: Comparison,
    /// Mean FLIP error ([`flip_mean`]).
    pub flip: f32,
    /// `worst[d]`: pixels whose largest channel difference is `d` (8-bit units).
    pub worst: Box<[u64; 256]>,
}

impl FileDiff {
    /// Share of pixels, in [0, 1], whose largest channel difference exceeds `threshold`.
    pub fn share_over(&self, threshold: u8) -> f64 {
        let over: u64 = self.worst[usize::from(threshold) + 1..].iter().sum();
        over as f64 / (u64::from(self.width) * u64::from(self.height)).max(1) as f64
    }

    /// Each gate with the measured value and whether it holds.
    pub fn check(&self, gates: &[Gate]) -> Vec<GateResult> {
        gates
            .iter()
            .map(|&gate| {
                let (value, pass) = match gate {
                    Gate::MaxRmse(max) => (self.comparison.rmse, self.comparison.rmse <= max),
                    Gate::MinPsnr(min) => (self.comparison.psnr(), self.comparison.psnr() >= min),
                    Gate::MaxShareOver { threshold, percent } => {
                        let share = 100.0 * self.share_over(threshold);
                        (share, share <= percent)
                    }
                };
                GateResult { gate, value, pass }
            })
            .collect()
    }

    /// The report and the gates as one JSON object (`rt diff --json`); infinite PSNR is `null`.
    pub fn json(&self, results: &[GateResult]) -> String {
        let c = &self.comparison;
        let num = |v: f64| if v.is_finite() { format!("{v}") } else { "null".to_string() };
        let gates: Vec<String> = results
            .iter()
            .map(|r| {
                let limit = match r.gate {
                    Gate::MaxRmse(m) => format!("\"gate\":\"max_rmse\",\"limit\":{}", num(m)),
                    Gate::MinPsnr(m) => format!("\"gate\":\"min_psnr\",\"limit\":{}", num(m)),
                    Gate::MaxShareOver { threshold, percent } => format!(
                        "\"gate\":\"max_share_over\",\"threshold\":{threshold},\"limit\":{}",
                        num(percent)
                    ),
                };
                format!("{{{limit},\"value\":{},\"pass\":{}}}", num(r.value), r.pass)
            })
            .collect();
        format!(
            "{{\"width\":{},\"height\":{},\"rmse\":{},\"psnr\":{},\"rel_mse\":{},\"max_diff\":{},\
             \"flip\":{},\"threshold\":{},\"over_percent\":{},\"gates\":[{}],\"pass\":{}}}\n",
            self.width,
            self.height,
            num(c.rmse),
            num(c.psnr()),
            num(c.rel_mse),
            c.max_diff,
            num(f64::from(self.flip)),
            self.threshold,
            num(100.0 * c.over_fraction()),
            gates.join(","),
            results.iter().all(|r| r.pass)
        )
    }
}

/// A limit `rt diff` holds the images to (`--max-rmse`, `--min-psnr`, `--max-share-over`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Gate {
    /// RMSE in 8-bit units at most this.
    MaxRmse(f64),
    /// PSNR in dB at least this.
    MinPsnr(f64),
    /// At most `percent` % of pixels with some channel off by more than `threshold` (8-bit units).
    MaxShareOver { threshold: u8, percent: f64 },
}

impl std::fmt::Display for Gate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            Gate::MaxRmse(m) => write!(f, "rmse <= {m}"),
            Gate::MinPsnr(m) => write!(f, "psnr >= {m} dB"),
            Gate::MaxShareOver { threshold, percent } => {
                write!(f, "pixels over {threshold} <= {percent}%")
            }
        }
    }
}

/// A gate with what was measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GateResult {
    pub gate: Gate,
    /// RMSE, PSNR (dB) or share over (percent), as the gate measures.
    pub value: f64,
    pub pass: bool,
}

impl std::fmt::Display for GateResult {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let verdict = if self.pass { "pass" } else { "FAIL" };
        let value = match self.gate {
            Gate::MaxRmse(_) => format!("{:.4}", self.value),
            Gate::MinPsnr(_) => format!("{:.2} dB", self.value),
            Gate::MaxShareOver { .. } => format!("{:.4}%", self.value),
        };
        write!(f, "{verdict:<11} {} (measured {value})", self.gate)
    }
}

impl std::fmt::Display for FileDiff {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let c = &self.comparison;
        writeln!(f, "size        {}x{}", self.width, self.height)?;
        writeln!(f, "rmse        {:.4} (8-bit units)", c.rmse)?;
        writeln!(f, "psnr        {:.2} dB", c.psnr())?;
        writeln!(f, "rel_mse     {:.6e} (mean (a-b)^2/(b^2+0.01), b = second image)", c.rel_mse)?;
        writeln!(f, "max_diff    {}", c.max_diff)?;
        writeln!(f, "flip        {:.6} (mean LDR-FLIP, 67 pixels per degree)", self.flip)?;
        write!(
            f,
            "over        {:.4}% of pixels differ by more than {} in some channel",
            100.0 * c.over_fraction(),
            self.threshold
        )
    }
}

/// Errors of [`diff_files`].
#[derive(Debug, thiserror::Error)]
pub enum DiffError {
    #[error("cannot read image {path}: {source}")]
    Read { path: std::path::PathBuf, source: image::ImageError },
    /// A `.pfm` file (`PF` or `Pf` at its start) that cannot be decoded.
    #[error("cannot read image {}: {message}", .path.display())]
    Pfm { path: std::path::PathBuf, message: String },
    #[error("the images differ in size: {0}x{1} against {2}x{3}")]
    Size(u32, u32, u32, u32),
    /// An image too large to compare within the memory budget, found from its header.
    #[error(
        "image {} is {width}x{height} pixels: comparing it would need {} ({BYTES_PER_COMPARED_PIXEL} bytes a \
         pixel); the memory budget is {} (see --max-memory)",
        .path.display(),
        crate::util::fs::human_bytes(u128::from(*.width) * u128::from(*.height) * u128::from(BYTES_PER_COMPARED_PIXEL)),
        crate::util::fs::human_bytes(u128::from(*.limit))
    )]
    TooLarge { path: std::path::PathBuf, width: u32, height: u32, limit: u64 },
    /// The heatmap's name has an unknown extension, or it cannot be written.
    #[error("heatmap: {0}")]
    Heatmap(#[from] crate::image_io::ImageIoError),
    #[error("{0}")]
    OverInput(#[from] crate::util::fs::OverInput),
}

/// Bytes comparing two images takes per pixel, at most: both as 8-bit images, FLIP's float
/// planes and the heatmap (a hostile-input probe measured about 80: 1.3 GB for two 4000×4000
/// images of 15 KB each, before `rt diff` had a budget).
pub const BYTES_PER_COMPARED_PIXEL: u64 = 96;

/// Compares image file `a` with reference `b` (any format the `image` crate reads, and PFM; float
/// images as their 8-bit image, clamped and truncated as rt writes PNG), optionally
/// writing the [`heatmap`] (full scale at 4 × `threshold`) to `heatmap_out`. Each image's size
/// is checked against `max_bytes` at [`BYTES_PER_COMPARED_PIXEL`] from its header, before it is
/// decoded.
pub fn diff_files(
    a: &std::path::Path,
    b: &std::path::Path,
    threshold: u8,
    heatmap_out: Option<&std::path::Path>,
    max_bytes: u64,
) -> Result<FileDiff, DiffError> {
    if let Some(out) = heatmap_out {
        if let Some(input) = [a, b].into_iter().find(|p| crate::util::fs::same_file(p, out)) {
            let what = if input == a { "the image compared" } else { "the reference" };
            return Err(crate::util::fs::OverInput { path: out.to_path_buf(), input: what }.into());
        }
    }
    // Each image is decoded from the handle that was checked to be a regular file. Float images
    // (.exr, .pfm) are compared as their 8-bit image, as rt would write it (clamp, truncate).
    let load = |p: &std::path::Path| -> Result<image::RgbImage, DiffError> {
        use std::io::BufRead as _;
        let read = |source| DiffError::Read { path: p.to_path_buf(), source };
        let io = |e| read(image::ImageError::IoError(e));
        let fits = |width: u32, height: u32| {
            let bytes = u128::from(width) * u128::from(height) * u128::from(BYTES_PER_COMPARED_PIXEL);
            if bytes > u128::from(max_bytes) {
                return Err(DiffError::TooLarge { path: p.to_path_buf(), width, height, limit: max_bytes });
            }
            Ok(())
        };
        let file = crate::util::fs::open_regular(p).map_err(io)?;
        let len = file.metadata().map_err(io)?.len();
        let mut reader = std::io::BufReader::new(file);
        if matches!(reader.fill_buf().map_err(io)?, [b'P', b'F' | b'f', ..]) {
            // Its data is read whole (no more than the file holds) before its size is checked.
            let (w, h, rgb) = crate::image_io::read_pfm(&mut reader, len)
                .map_err(|message| DiffError::Pfm { path: p.to_path_buf(), message })?;
            fits(w, h)?;
            let rgb = rgb.into_iter().map(crate::image_io::to_u8).collect();
            return Ok(image::RgbImage::from_raw(w, h, rgb).expect("read_pfm gives w·h·3 values"));
        }
        use image::ImageDecoder as _;
        let mut decoder = image::ImageReader::new(reader)
            .with_guessed_format()
            .map_err(io)?
            .into_decoder()
            .map_err(read)?;
        let (w, h) = decoder.dimensions();
        fits(w, h)?;
        let mut limits = image::Limits::default();
        limits.max_alloc = Some(max_bytes);
        decoder.set_limits(limits).map_err(read)?;
        let decoded = image::DynamicImage::from_decoder(decoder).map_err(read)?;
        Ok(match decoded {
            image::DynamicImage::ImageRgb32F(_) | image::DynamicImage::ImageRgba32F(_) => {
                let f = decoded.to_rgb32f();
                let (w, h) = f.dimensions();
                let rgb = f.into_raw().into_iter().map(crate::image_io::to_u8).collect();
                image::RgbImage::from_raw(w, h, rgb).expect("same size")
            }
            other => other.to_rgb8(),
        })
    };
    if let Some(out) = heatmap_out {
        crate::image_io::format_for(out)?;
    }
    let (ia, ib) = (load(a)?, load(b)?);
    if ia.dimensions() != ib.dimensions() {
        return Err(DiffError::Size(ia.width(), ia.height(), ib.width(), ib.height()));
    }
    let (w, h) = ia.dimensions();
    let comparison = compare(ia.as_raw(), ib.as_raw(), w, h, threshold, false);
    if let Some(out) = heatmap_out {
        let map = heatmap(ia.as_raw(), ib.as_raw(), w, h, threshold.saturating_mul(4).max(1));
        crate::image_io::write_rgb8(out, w, h, &map)?;
    }
    let flip = flip_mean(ia.as_raw(), ib.as_raw(), w, h);
    let mut worst = Box::new([0u64; 256]);
    for (pa, pb) in ia.as_raw().chunks_exact(3).zip(ib.as_raw().chunks_exact(3)) {
        let e = (0..3).map(|c| pa[c].abs_diff(pb[c])).max().unwrap_or(0);
        worst[usize::from(e)] += 1;
    }
    Ok(FileDiff { width: w, height: h, threshold, comparison, flip, worst })
}

/// The mean LDR-FLIP error of `test` against `reference` (8-bit sRGB, interleaved), in [0, 1].
pub fn flip_mean(test: &[u8], reference: &[u8], width: u32, height: u32) -> f32 {
    let r = nv_flip::FlipImageRgb8::with_data(width, height, reference);
    let t = nv_flip::FlipImageRgb8::with_data(width, height, test);
    let error = nv_flip::flip(r, t, nv_flip::DEFAULT_PIXELS_PER_DEGREE);
    nv_flip::FlipPool::from_image(&error).mean()
}
