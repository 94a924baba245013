//! The ray segment every stage speaks: the camera and the shader make rays, the tracers take them.

use glam::Vec3;

/// A ray segment: points `origin + t·dir` for `t_min < t < t_max`. `dir` need not be unit length;
/// `t` is in units of `dir`. Eight `f32` in this order (`repr(C)`), so that eight rays transpose
/// into a packet with vector loads.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub struct Ray {
    pub origin: Vec3,
    pub dir: Vec3,
    pub t_min: f32,
    pub t_max: f32,
}

impl Ray {
    /// A ray with a NaN or infinite component, or an empty interval, can hit nothing.
    #[inline]
    pub fn is_valid(&self) -> bool {
        self.origin.is_finite()
            && self.dir.is_finite()
            && self.dir != Vec3::ZERO
            && !self.t_min.is_nan()
            && !self.t_max.is_nan()
            && self.t_min < self.t_max
    }
}
