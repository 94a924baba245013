//! Structure-of-arrays primitive buffers, in BVH leaf order.
//!
//! Intersection data (what every traversal reads) is kept apart from shading data (read once per
//! hit). Triangles are kept in blocks of eight, one row of lanes per component, so that a leaf's
//! triangles load as contiguous lanes from one place in memory; spheres in one array per component.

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

/// Triangles per [`TriangleBlock`], one per lane of an 8-wide kernel.
pub const BLOCK: usize = 8;

/// Eight consecutive triangles (in BVH leaf order) as one contiguous run of nine rows of eight
/// `f32`: row `3·vertex + axis` holds that component of the eight triangles' vertex, so that the
/// 288 bytes a leaf reads lie side by side (4.5 cache lines, one page) rather than in nine arrays
/// far apart (the AoSoA layout of Embree's `Triangle8v` leaves, without their per-leaf padding).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C, align(32))]
pub struct TriangleBlock {
    pub rows: [[f32; BLOCK]; 9],
}

const _: () = assert!(size_of::<TriangleBlock>() == 288);

/// Triangles as the kernels read them: the three world-space vertices, in blocks of [`BLOCK`]
/// ([`TriangleBlock`]); triangle `i` (in BVH leaf order) is lane `i % BLOCK` of block
/// `i / BLOCK`, and lanes past `len()` in the last block are zero. The vertices are stored, not
/// edges, so that a vertex shared by two triangles has the same bits in both (the watertight
/// kernel needs that); Möller–Trumbore computes its edges `v1 − v0`, `v2 − v0` from them, the
/// same bits the compiler would have stored. `mode` says which kernel the traversal runs.
#[derive(Clone, Debug, Default)]
pub struct TriangleSoa {
    blocks: Vec<TriangleBlock>,
    len: usize,
    pub mode: Intersection,
}

impl TriangleSoa {
    /// No triangles yet, room for `n`, tested by `mode`.
    pub fn with_capacity(n: usize, mode: Intersection) -> TriangleSoa {
        TriangleSoa { blocks: Vec::with_capacity(n.div_ceil(BLOCK)), len: 0, mode }
    }

    /// The `n` triangles `vertices(0..n)`, in that order, tested by `mode`; the blocks are
    /// filled on the current rayon pool's workers.
    pub fn from_fn(
        n: usize,
        mode: Intersection,
        vertices: impl Fn(usize) -> [Vec3; 3] + Sync,
    ) -> TriangleSoa {
        use rayon::prelude::*;
        let blocks = (0..n.div_ceil(BLOCK))
            .into_par_iter()
            .map(|b| {
                let mut block = TriangleBlock::default();
                for lane in 0..BLOCK.min(n - b * BLOCK) {
                    for (vertex, p) in vertices(b * BLOCK + lane).iter().enumerate() {
                        for axis in 0..3 {
                            block.rows[3 * vertex + axis][lane] = p[axis];
                        }
                    }
                }
                block
            })
            .collect();
        TriangleSoa { blocks, len: n, mode }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn push(&mut self, v: [Vec3; 3]) {
        let lane = self.len % BLOCK;
        if lane == 0 {
            self.blocks.push(TriangleBlock::default());
        }
        let block = self.blocks.last_mut().expect("a block for the lane");
        for (vertex, p) in v.iter().enumerate() {
            for axis in 0..3 {
                block.rows[3 * vertex + axis][lane] = p[axis];
            }
        }
        self.len += 1;
    }

    /// The three world-space vertices of triangle `i`: the one way to read a triangle back (the
    /// kernels' [`Tri`](crate::trace::triangle::Tri), shading, the bench and Embree use it).
    #[inline]
    pub fn vertices(&self, i: usize) -> [Vec3; 3] {
        assert!(i < self.len, "triangle {i} of {}", self.len);
        let b = &self.blocks[i / BLOCK].rows;
        let lane = i % BLOCK;
        let at = |v: usize| Vec3::new(b[3 * v][lane], b[3 * v + 1][lane], b[3 * v + 2][lane]);
        [at(0), at(1), at(2)]
    }

    /// The blocks, triangle `i` in lane `i % BLOCK` of block `i / BLOCK` (the kernels' view).
    #[inline(always)]
    pub fn blocks(&self) -> &[TriangleBlock] {
        &self.blocks
    }

    /// Bytes of the blocks (the last one's padding lanes included).
    pub fn bytes(&self) -> usize {
        self.blocks.len() * size_of::<TriangleBlock>()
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
