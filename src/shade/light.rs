//! Light sampling: the direction and unshadowed radiance of each light at a point, and the shadow
//! ray that decides whether it arrives.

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
    /// Light colour divided by attenuation.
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
        Light::Point { position, color, attenuation } => {
            let to_light = position - p;
            let r = to_light.length();
            let att = attenuation.x + attenuation.y * r + attenuation.z * r * r;
            LightSample { l: to_light / r, radiance: color / att, position: Some(position) }
        }
    }
}
