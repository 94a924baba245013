//! Floating-point error bounds shared by every kernel, so that the scalar oracle and the packet
//! paths widen boxes and bound errors by the same constants (pbrt-v4, section 6.8, "Managing
//! Rounding Error").

/// Widens the far end of every slab interval by `1 + 2γ₃` (pbrt-v4, "Robust ray–bounds
/// intersections"), so rounding never makes a ray miss a box that holds its hit, and by a further
/// 2⁻¹⁵ for the rounding error of a sphere's `t`. The far end is also the current closest hit's
/// far end ([`crate::trace::Closest::t_far`]): a primitive in the box may report a `t` below the
/// box's computed entry, and were such a box culled, the closest hit would depend on the order of
/// visits, and the engines would disagree. Triangles report their own error bound in `t_far`;
/// spheres do not, and their rounding (relative, a few ulps where the sphere is not much larger
/// than its distance) is what the 2⁻¹⁵ covers.
pub const BOX_FAR_SCALE: f32 = 1.0 + 2.0 * gamma(3) + 1.0 / 32768.0;

/// γₙ = nε / (1 − nε), the bound on the relative error of n floating-point operations.
pub const fn gamma(n: u32) -> f32 {
    let e = f32::EPSILON * 0.5;
    (n as f32 * e) / (1.0 - n as f32 * e)
}

/// [`gamma`] in `f64`, for the reference engine's error bounds.
pub const fn gamma_f64(n: u32) -> f64 {
    let e = f64::EPSILON * 0.5;
    (n as f64 * e) / (1.0 - n as f64 * e)
}
