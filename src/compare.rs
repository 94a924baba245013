//! Image comparison: how far a render is from a reference, in the measures the tests and
//! `rt diff` report.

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
    let mut result = Comparison { compared: 0, edges: 0, over: 0, rmse: 0.0, max_diff: 0 };
    let mut sum_sq = 0.0f64;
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
            }
            result.max_diff = result.max_diff.max(worst);
            if worst > threshold {
                result.over += 1;
            }
        }
    }
    result.rmse = (sum_sq / (3 * result.compared.max(1)) as f64).sqrt();
    result
}
