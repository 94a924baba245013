//! Light sampling: the direction and unshadowed radiance of each light at a point, and the shadow
//! ray that decides whether it arrives.
//!
//! An area light (a sphere of radius `r`) is sampled `N` times per shading point: directions
//! uniform in the solid angle of the cone the sphere subtends, each ending on the sphere's near
//! side, each sample a point light of `1/N` of the colour, attenuated by the distance to it. The
//! `N` samples are a correlated multi-jittered pattern (Kensler, "Correlated Multi-Jittered
//! Sampling", Pixar 2013): stratified in 2D and in each axis, its permutation chosen by a hash of
//! the pixel, the light and the depth of the ray tree only, so an image never depends on threads,
//! engines or time.

use crate::compile::Light;
use crate::trace::Ray;
use glam::Vec3;

/// Shadow rays to a point light end this far short of it (as a fraction of the distance), so the
/// light's own position never counts as an occluder.
pub const SHADOW_END: f32 = 1.0 - 1e-4;

/// What one light contributes at a surface point, before visibility.
#[derive(Clone, Copy, Debug)]
pub struct LightSample {
    /// Unit direction toward the light.
    pub l: Vec3,
    /// Light colour divided by attenuation, held to `f32::MAX` (see [`crate::shade`]).
    pub radiance: Vec3,
    /// The light's position, or `None` for a light at infinity (in direction `l`).
    pub position: Option<Vec3>,
}

impl LightSample {
    /// The segment from `origin` (the surface point, offset toward the light) that must be free of
    /// occluders.
    #[inline]
    pub fn shadow_ray(&self, origin: Vec3) -> Ray {
        match self.position {
            None => Ray { origin, dir: self.l, t_min: 0.0, t_max: f32::INFINITY },
            Some(p) => Ray { origin, dir: p - origin, t_min: 0.0, t_max: SHADOW_END },
        }
    }
}

/// Samples `light` at the surface point `p`.
#[inline]
pub fn sample(light: &Light, p: Vec3) -> LightSample {
    match *light {
        Light::Directional { direction, color } => {
            LightSample { l: direction, radiance: color, position: None }
        }
        Light::Point { position, color, attenuation } => point(position, color, attenuation, p),
        // A point light at its centre (the shader samples area lights with `sample_area`).
        Light::Area { center, color, attenuation, .. } => point(center, color, attenuation, p),
    }
}

#[inline]
fn point(position: Vec3, color: Vec3, attenuation: Vec3, p: Vec3) -> LightSample {
    let to_light = position - p;
    let r = distance(to_light);
    LightSample {
        l: to_light / r,
        radiance: super::finite(color / attenuate(attenuation, r)),
        position: Some(position),
    }
}

/// The length of `v`, also where its square overflows (a light 10¹⁹ or more away): then the
/// length of `v` scaled to its largest component, scaled back (∞ only beyond `f32::MAX`).
/// Otherwise exactly `v.length()`.
#[inline]
fn distance(v: Vec3) -> f32 {
    let r = v.length();
    if r == f32::INFINITY {
        let m = v.abs().max_element();
        return (v / m).length() * m;
    }
    r
}

/// The attenuation `c + l·r + q·r²` at distance `r`; a zero coefficient contributes nothing, also
/// where `r` or `r²` is ∞ (0·∞ would be NaN).
#[inline]
fn attenuate(attenuation: Vec3, r: f32) -> f32 {
    let linear = if attenuation.y == 0.0 { 0.0 } else { attenuation.y * r };
    let quadratic = if attenuation.z == 0.0 { 0.0 } else { attenuation.z * r * r };
    attenuation.x + linear + quadratic
}

/// Sample `xi` ∈ [0, 1)² of a spherical light seen from `p`: a direction uniform in the cone the
/// sphere subtends and the point where it meets the sphere, with the light's full colour
/// attenuated by the distance to that point (the caller divides by the number of samples). From
/// inside the sphere, the centre.
#[inline]
pub fn sample_area(
    center: Vec3,
    radius: f32,
    color: Vec3,
    attenuation: Vec3,
    p: Vec3,
    xi: [f32; 2],
) -> LightSample {
    let axis = center - p;
    let d2 = axis.length_squared();
    let r2 = radius * radius;
    if d2 <= r2 {
        return point(center, color, attenuation, p);
    }
    let d = distance(axis);
    let w = axis / d;
    let cos_max = (1.0 - r2 / d2).max(0.0).sqrt();
    let cos_t = 1.0 - xi[0] * (1.0 - cos_max);
    let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
    let phi = std::f32::consts::TAU * xi[1];
    let (u, v) = w.any_orthonormal_pair();
    let l = (u * (sin_t * phi.cos()) + v * (sin_t * phi.sin()) + w * cos_t).normalize();
    // Nearest intersection with the sphere along l (tangent at the rim: the discriminant is 0).
    let b = d * cos_t;
    let dist = b - (r2 - d2 * sin_t * sin_t).max(0.0).sqrt();
    let q = p + l * dist;
    LightSample { l, radiance: super::finite(color / attenuate(attenuation, dist)), position: Some(q) }
}

/// A 32-bit hash of a few words (the finaliser of MurmurHash3 folded over them).
#[inline]
pub fn hash(words: &[u32]) -> u32 {
    let mut h = 0x9e37_79b9u32;
    for &w in words {
        h ^= w;
        h = h.wrapping_mul(0x85eb_ca6b);
        h ^= h >> 13;
        h = h.wrapping_mul(0xc2b2_ae35);
        h ^= h >> 16;
    }
    h
}

/// Kensler's hashed permutation of `0..l`: element `i` of the permutation chosen by `p`.
#[inline]
fn permute(mut i: u32, l: u32, p: u32) -> u32 {
    let mut w = l.wrapping_sub(1);
    w |= w >> 1;
    w |= w >> 2;
    w |= w >> 4;
    w |= w >> 8;
    w |= w >> 16;
    loop {
        i ^= p;
        i = i.wrapping_mul(0xe170_893d);
        i ^= p >> 16;
        i ^= (i & w) >> 4;
        i ^= p >> 8;
        i = i.wrapping_mul(0x0929_eb3f);
        i ^= p >> 23;
        i ^= (i & w) >> 1;
        i = i.wrapping_mul(1 | p >> 27);
        i = i.wrapping_mul(0x6935_fa69);
        i ^= (i & w) >> 11;
        i = i.wrapping_mul(0x74dc_b303);
        i ^= (i & w) >> 2;
        i = i.wrapping_mul(0x9e50_1cc3);
        i ^= (i & w) >> 2;
        i = i.wrapping_mul(0xc860_a3df);
        i &= w;
        i ^= i >> 5;
        if i < l {
            break;
        }
    }
    (i.wrapping_add(p)) % l
}

/// Kensler's hashed float in [0, 1).
#[inline]
fn rand_float(mut i: u32, p: u32) -> f32 {
    i ^= p;
    i ^= i >> 17;
    i ^= i >> 10;
    i = i.wrapping_mul(0xb365_34e5);
    i ^= i >> 12;
    i ^= i >> 21;
    i = i.wrapping_mul(0x93fc_4795);
    i ^= 0xdf6e_307f;
    i ^= i >> 17;
    i = i.wrapping_mul(1 | p >> 18);
    // 24 bits, so the result is exactly representable and below 1.
    (i >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// Sample `s` of `n` of the correlated multi-jittered pattern `pattern`, in [0, 1)².
#[inline]
pub fn cmj(s: u32, n: u32, pattern: u32) -> [f32; 2] {
    cmj_cell(permute(s, n, pattern.wrapping_mul(0x51633e2d)), n, pattern)
}

/// Columns of the coarse grid of a pattern of `n` samples (`⌊√n⌋`, at least 1).
#[inline]
fn columns(n: u32) -> u32 {
    ((n as f32).sqrt() as u32).max(1)
}

/// The sample of pattern `pattern` in cell `c` (row `c / m`, column `c mod m` of the coarse grid
/// before its permutations, `m` = `columns`). The `n` cells hold the same `n` points as
/// [`cmj`] over `0..n`, in another order.
#[inline]
pub fn cmj_cell(c: u32, n: u32, pattern: u32) -> [f32; 2] {
    let m = columns(n);
    let rows = n.div_ceil(m);
    let s = c;
    let sx = permute(s % m, m, pattern.wrapping_mul(0x68bc21eb));
    let sy = permute(s / m, rows, pattern.wrapping_mul(0x02e5be93));
    let jx = rand_float(s, pattern.wrapping_mul(0x967a889b));
    let jy = rand_float(s, pattern.wrapping_mul(0x368cc8b7));
    let x = (sx as f32 + (sy as f32 + jx) / rows as f32) / m as f32;
    let y = (s as f32 + jy) / n as f32;
    [x.min(ONE_BELOW), y.min(ONE_BELOW)]
}

/// Whether cell `c` of a pattern of `n` samples is in its pilot: the cell of column `r mod m` in
/// each row `r`, so one per row and (for a square `n`) one per column of the coarse grid after
/// the permutations too, which permute rows and columns as wholes. `⌈n/m⌉` cells: 4 of 16, 8 of
/// 64, 32 of 1024; every cell for `n` ≤ 3.
#[inline]
pub fn in_pilot(c: u32, n: u32) -> bool {
    let m = columns(n);
    c % m == (c / m) % m
}

/// The largest f32 below 1.
const ONE_BELOW: f32 = 1.0 - f32::EPSILON / 2.0;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_are_the_pattern_and_the_pilot_is_spread() {
        for n in [1, 2, 3, 5, 16, 17, 64, 1024] {
            let p = hash(&[9, n]);
            let bits = |v: [f32; 2]| (v[0].to_bits(), v[1].to_bits());
            let mut by_index: Vec<_> = (0..n).map(|s| bits(cmj(s, n, p))).collect();
            let mut by_cell: Vec<_> = (0..n).map(|c| bits(cmj_cell(c, n, p))).collect();
            by_index.sort_unstable();
            by_cell.sort_unstable();
            assert_eq!(by_index, by_cell, "n = {n}: the cells hold the pattern's points");
            let pilot: Vec<u32> = (0..n).filter(|&c| in_pilot(c, n)).collect();
            let m = columns(n);
            assert_eq!(pilot.len() as u32, n.div_ceil(m).min(n), "n = {n}: one pilot cell per row");
            if n == m * m {
                // One per column of the coarse grid: the points' x strata are all different.
                let mut xs: Vec<u32> =
                    pilot.iter().map(|&c| (cmj_cell(c, n, p)[0] * m as f32) as u32).collect();
                xs.sort_unstable();
                assert_eq!(xs, (0..m).collect::<Vec<_>>(), "n = {n}");
            }
        }
        assert!((0..3).all(|c| in_pilot(c, 3)), "tiny patterns are all pilot");
    }

    #[test]
    fn cmj_is_stratified_in_each_axis() {
        for n in [1, 2, 5, 16, 17, 64] {
            let xs: Vec<[f32; 2]> = (0..n).map(|s| cmj(s, n, hash(&[3, 4]))).collect();
            let mut ys: Vec<usize> = xs.iter().map(|p| (p[1] * n as f32) as usize).collect();
            ys.sort_unstable();
            assert_eq!(ys, (0..n as usize).collect::<Vec<_>>(), "n = {n}: one sample per row stratum");
            assert!(xs.iter().all(|p| (0.0..1.0).contains(&p[0]) && (0.0..1.0).contains(&p[1])));
        }
        // A square count is a jittered grid: one sample per cell.
        let mut cells: Vec<(u32, u32)> =
            (0..16).map(|s| cmj(s, 16, 7)).map(|p| ((p[0] * 4.0) as u32, (p[1] * 4.0) as u32)).collect();
        cells.sort_unstable();
        cells.dedup();
        assert_eq!(cells.len(), 16);
    }

    #[test]
    fn a_light_beyond_the_range_of_its_squared_distance_gives_finite_samples() {
        // (1, 1, −10³⁸) from the origin: the squared distance overflows `f32`.
        let c = Vec3::new(1.0, 1.0, -1e38);
        for (sample, what) in [
            (
                sample(&Light::Point { position: c, color: Vec3::ONE, attenuation: Vec3::X }, Vec3::ZERO),
                "point",
            ),
            (sample_area(c, 1.0, Vec3::ONE, Vec3::X, Vec3::ZERO, cmj(3, 16, 5)), "area"),
        ] {
            assert_eq!(sample.radiance, Vec3::ONE, "{what}");
            assert!((sample.l - Vec3::NEG_Z).length() < 1e-6, "{what}: {}", sample.l);
        }
    }

    #[test]
    fn area_samples_lie_on_the_near_side_of_the_sphere() {
        let c = Vec3::new(0.0, 0.0, 5.0);
        let p = Vec3::ZERO;
        for s in 0..64 {
            let ls = sample_area(c, 1.0, Vec3::ONE, Vec3::X, p, cmj(s, 64, 11));
            let q = ls.position.unwrap();
            assert!(((q - c).length() - 1.0).abs() < 1e-4, "{q}");
            assert!((q - p).dot(q - c) <= 1e-4, "{q} is on the far side");
            assert!((ls.l - (q - p).normalize()).length() < 1e-5);
        }
    }
}
