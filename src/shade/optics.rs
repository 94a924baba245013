//! Light at the boundary of two media: Snell's law, total internal reflection and the Fresnel
//! equations.
//!
//! The split between reflected and refracted light is the exact Fresnel reflectance of a smooth
//! dielectric boundary for unpolarised light, the mean of the s- and p-polarised terms:
//! `R = (r_s² + r_p²) / 2`, `r_s = (η cos θᵢ − cos θₜ) / (η cos θᵢ + cos θₜ)`,
//! `r_p = (cos θᵢ − η cos θₜ) / (cos θᵢ + η cos θₜ)`, with `η = n_from / n_to`. Unlike Schlick's
//! approximation it is exactly 0 for matched indices, so an index of 1 in air changes nothing.

use glam::Vec3;

/// What a boundary does to a ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interface {
    /// The share of the light that is reflected, in [0, 1]; 1 under total internal reflection.
    pub reflectance: f32,
    /// The unit refracted direction; `None` under total internal reflection.
    pub refracted: Option<Vec3>,
}

/// The boundary seen by a ray of unit direction `d` hitting a surface with unit normal `n` on the
/// side the ray comes from (`d · n ≤ 0`), going from index `n_from` into `n_to` (`eta` =
/// `n_from / n_to`).
#[inline]
pub fn interface(d: Vec3, n: Vec3, eta: f32) -> Interface {
    if eta == 1.0 {
        return Interface { reflectance: 0.0, refracted: Some(d) };
    }
    let cos_i = (-d.dot(n)).clamp(0.0, 1.0);
    let sin2_t = eta * eta * (1.0 - cos_i * cos_i);
    if sin2_t >= 1.0 {
        return Interface { reflectance: 1.0, refracted: None };
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    let rs = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    let rp = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    let reflectance = (0.5 * (rs * rs + rp * rp)).clamp(0.0, 1.0);
    let refracted = (eta * d + (eta * cos_i - cos_t) * n).normalize();
    Interface { reflectance, refracted: Some(refracted) }
}

/// The mirror direction of `d` about `n`.
#[inline]
pub fn reflect(d: Vec3, n: Vec3) -> Vec3 {
    d - 2.0 * d.dot(n) * n
}

/// The critical angle (radians) for light going from `n_from` into a lower `n_to`.
pub fn critical_angle(n_from: f32, n_to: f32) -> Option<f32> {
    (n_to < n_from).then(|| (n_to / n_from).asin())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn snell_holds_and_normal_incidence_reflects_the_classic_four_percent() {
        let n = Vec3::Z;
        let i = interface(-Vec3::Z, n, 1.0 / 1.5);
        assert!((i.reflectance - 0.04).abs() < 1e-6, "{}", i.reflectance);
        assert!((i.refracted.unwrap() + Vec3::Z).length() < 1e-6);
        let theta = 0.6f32;
        let d = Vec3::new(theta.sin(), 0.0, -theta.cos());
        let t = interface(d, n, 1.0 / 1.5).refracted.unwrap();
        assert!((t.x - theta.sin() / 1.5).abs() < 1e-6, "sin θₜ = sin θᵢ / 1.5");
    }

    #[test]
    fn total_internal_reflection_past_the_critical_angle() {
        let c = critical_angle(1.5, 1.0).unwrap();
        for (angle, tir) in [(c - 0.01, false), (c + 0.01, true)] {
            let d = Vec3::new(angle.sin(), 0.0, -angle.cos());
            let i = interface(d, Vec3::Z, 1.5);
            assert_eq!(i.refracted.is_none(), tir, "at {angle} rad (critical {c})");
            assert_eq!(i.reflectance == 1.0, tir);
        }
    }
}
