//! Structure-of-arrays primitive buffers, in BVH leaf order.
//!
//! Intersection data (what every traversal reads) is kept apart from shading data (read once per
//! hit), and each component has its own array so that a leaf's triangles load as contiguous lanes.

use glam::{DMat3, DVec3, Vec3};

/// Which ray–triangle test the traversal runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Intersection {
    /// Woop, Benthin and Wald (JCGT 2013): no ray passes between triangles that share an edge.
    #[default]
    Watertight,
    /// Möller–Trumbore (JGT 1997): fewer operations, not watertight.
    MollerTrumbore,
}

/// Triangles as the kernels read them: the three world-space vertices, one array per component.
/// Every array has the same length; index `i` is triangle `i` in BVH leaf order. The vertices are
/// stored, not edges, so that a vertex shared by two triangles has the same bits in both (the
/// watertight kernel needs that); Möller–Trumbore computes its edges `v1 − v0`, `v2 − v0` from
/// them, the same bits the compiler would have stored. `mode` says which kernel the traversal runs.
#[derive(Clone, Debug, Default)]
pub struct TriangleSoa {
    pub v0: [Vec<f32>; 3],
    pub v1: [Vec<f32>; 3],
    pub v2: [Vec<f32>; 3],
    pub mode: Intersection,
}

impl TriangleSoa {
    pub fn len(&self) -> usize {
        self.v0[0].len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn push(&mut self, v: [Vec3; 3]) {
        for axis in 0..3 {
            self.v0[axis].push(v[0][axis]);
            self.v1[axis].push(v[1][axis]);
            self.v2[axis].push(v[2][axis]);
        }
    }

    /// The three world-space vertices of triangle `i`: the one way to read a triangle back (the
    /// kernels' [`Tri`](crate::trace::triangle::Tri), shading, the bench and Embree use it).
    #[inline]
    pub fn vertices(&self, i: usize) -> [Vec3; 3] {
        let at = |a: &[Vec<f32>; 3]| Vec3::new(a[0][i], a[1][i], a[2][i]);
        [at(&self.v0), at(&self.v1), at(&self.v2)]
    }

    pub fn bytes(&self) -> usize {
        9 * self.len() * size_of::<f32>()
    }
}

/// Spheres and ellipsoids as the kernels read them: `|L·(p − C)| = R` with `C` the centre, `L` a
/// linear map of unit determinant (the identity for spheres) and `R` the radius. One array per
/// component: `centre[axis]`, `lin[row][col]`, `radius`; `exact` holds the same in `f64`, read only
/// by rays that start close to the surface (see [`crate::trace::sphere`]).
#[derive(Clone, Debug, Default)]
pub struct SphereSoa {
    pub centre: [Vec<f32>; 3],
    pub lin: [[Vec<f32>; 3]; 3],
    pub radius: Vec<f32>,
    /// `L = I`: a sphere, not an ellipsoid.
    pub identity: Vec<bool>,
    pub exact: Vec<SphereExact>,
}

/// One sphere in `f64`: centre `c`, map `m` (`L`), radius `r`, and for the constant term
/// of rays that start near the surface, `lc = L·C` and `k = |L·C|² − R²` (summed in double-double,
/// so `k` is `c` of an origin at 0 to the last bit of `f64`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SphereExact {
    pub c: DVec3,
    pub m: DMat3,
    pub r: f64,
    pub lc: DVec3,
    pub k: f64,
}

impl SphereExact {
    /// The sphere or ellipsoid `world_from_unit · (unit sphere)`, with `L` scaled to unit
    /// determinant and `R` the matching radius; a similarity (`AᵀA = s²I` to 1 part in 10⁶)
    /// gets `L = I` and `R = s`, so that a sphere stays exactly a sphere.
    pub fn from_world_from_unit(world_from_unit: glam::DAffine3) -> SphereExact {
        let a = world_from_unit.matrix3;
        let ata = a.transpose() * a;
        let s2 = (ata.x_axis.x + ata.y_axis.y + ata.z_axis.z) / 3.0;
        let off = (ata - glam::DMat3::from_diagonal(glam::DVec3::splat(s2))).to_cols_array();
        let similar = off.iter().all(|e| e.abs() <= 1e-6 * s2);
        let (l, r) = if similar {
            (glam::DMat3::IDENTITY, s2.sqrt())
        } else {
            let s = a.determinant().abs().cbrt();
            (a.inverse() * s, s)
        };
        let c = world_from_unit.translation;
        let lc = l * c;
        // k = Σ lcᵢ² − r², each product split exactly (fused multiply-add), summed as a pair.
        let (mut hi, mut lo) = (0.0f64, 0.0f64);
        for (x, sign) in [(lc.x, 1.0), (lc.y, 1.0), (lc.z, 1.0), (r, -1.0)] {
            let p = sign * x * x;
            let e = (sign * x).mul_add(x, -p);
            let s = hi + p;
            let z = s - hi;
            lo += (hi - (s - z)) + (p - z) + e;
            hi = s;
        }
        SphereExact { c, m: l, r, lc, k: hi + lo }
    }
}

impl SphereExact {
    /// The map from the unit sphere to this one, `u ↦ C + R·L⁻¹·u`, rounded to `f32`.
    pub fn world_from_unit(&self) -> glam::Affine3A {
        let lin = self.m.inverse() * self.r;
        glam::Affine3A::from_mat3_translation(lin.as_mat3(), self.c.as_vec3())
    }
}

impl SphereSoa {
    pub fn len(&self) -> usize {
        self.radius.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn push(&mut self, e: SphereExact) {
        for r in 0..3 {
            self.centre[r].push(e.c[r] as f32);
            for c in 0..3 {
                self.lin[r][c].push(e.m.col(c)[r] as f32);
            }
        }
        self.radius.push(e.r as f32);
        self.identity.push(e.m == DMat3::IDENTITY);
        self.exact.push(e);
    }

    /// Bytes the kernels read per sphere on every test (the `f64` copy only near the surface).
    pub fn bytes(&self) -> usize {
        13 * self.len() * size_of::<f32>()
    }
}

/// What the `f64` reference engine ([`crate::trace::reference`]) reads beside the `f32` arrays,
/// compiled only when [`Settings::reference`](super::Settings::reference) asks for it:
/// the three render-space vertices of each triangle (in BVH leaf order, as [`TriangleSoa`]) as the
/// `f64` products of the scene's composed `f64` transforms, which [`TriangleSoa`] holds rounded
/// once. Spheres need nothing more: [`SphereSoa::exact`] is their `f64` form.
#[derive(Clone, Debug, Default)]
pub struct ReferenceGeometry {
    pub triangles: Vec<[DVec3; 3]>,
}

impl ReferenceGeometry {
    pub fn bytes(&self) -> usize {
        self.triangles.len() * size_of::<[DVec3; 3]>()
    }
}
