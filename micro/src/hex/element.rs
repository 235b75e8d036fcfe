//! The 8-node hexahedron with one-point integration: Flanagan–Belytschko
//! (1981) uniform-strain gradient and volume, viscous hourglass control with
//! the FB γ vectors, bulk viscosity, and the element's stable time step.

use materials::point::{update_point_prepared, PointCache, PreparedMaterial};
use materials::{Material, PointInput, PointState};

use crate::hex::mesh::HEX_CORNERS;
#[cfg(test)]
use crate::hex::mesh::HEX_FACES;

/// FB node permutations: row I lists the nodes that play the roles of
/// 1..8 when evaluating the volume derivative of node I.
#[cfg_attr(not(test), allow(dead_code))]
const PERM: [[usize; 8]; 8] = [
    [0, 1, 2, 3, 4, 5, 6, 7],
    [1, 2, 3, 0, 5, 6, 7, 4],
    [2, 3, 0, 1, 6, 7, 4, 5],
    [3, 0, 1, 2, 7, 4, 5, 6],
    [4, 7, 6, 5, 0, 3, 2, 1],
    [5, 4, 7, 6, 1, 0, 3, 2],
    [6, 5, 4, 7, 2, 1, 0, 3],
    [7, 6, 5, 4, 3, 2, 1, 0],
];

/// ∂V/∂(first coordinate) of node `p[0]` from the other two coordinates.
#[cfg(test)]
fn fb_term(y: &[f64; 8], z: &[f64; 8], p: &[usize; 8]) -> f64 {
    let (y2, y3, y4, y5, y6, y8) = (y[p[1]], y[p[2]], y[p[3]], y[p[4]], y[p[5]], y[p[7]]);
    let (z2, z3, z4, z5, z6, z8) = (z[p[1]], z[p[2]], z[p[3]], z[p[4]], z[p[5]], z[p[7]]);
    (y2 * ((z6 - z3) - (z4 - z5))
        + y3 * (z2 - z4)
        + y4 * ((z3 - z8) - (z5 - z2))
        + y5 * ((z8 - z6) - (z2 - z4))
        + y6 * (z5 - z2)
        + y8 * (z4 - z5))
        / 12.0
}

/// The 24 FB volume derivatives written out per node (generated from the FB
/// node permutations in `PERM`) so that the hot loop has no indexed gathers;
/// `$x, $y, $z` are 8-arrays of any number type with `f64 * T`.
macro_rules! fb_b_matrix {
    ($x:ident, $y:ident, $z:ident) => {{
        const K: f64 = 1.0 / 12.0;
        let (x, y, z) = (&$x, &$y, &$z);
        [
            [
                K * (y[1] * ((z[5] - z[2]) - (z[3] - z[4]))
                    + y[2] * (z[1] - z[3])
                    + y[3] * ((z[2] - z[7]) - (z[4] - z[1]))
                    + y[4] * ((z[7] - z[5]) - (z[1] - z[3]))
                    + y[5] * (z[4] - z[1])
                    + y[7] * (z[3] - z[4])),
                K * (z[1] * ((x[5] - x[2]) - (x[3] - x[4]))
                    + z[2] * (x[1] - x[3])
                    + z[3] * ((x[2] - x[7]) - (x[4] - x[1]))
                    + z[4] * ((x[7] - x[5]) - (x[1] - x[3]))
                    + z[5] * (x[4] - x[1])
                    + z[7] * (x[3] - x[4])),
                K * (x[1] * ((y[5] - y[2]) - (y[3] - y[4]))
                    + x[2] * (y[1] - y[3])
                    + x[3] * ((y[2] - y[7]) - (y[4] - y[1]))
                    + x[4] * ((y[7] - y[5]) - (y[1] - y[3]))
                    + x[5] * (y[4] - y[1])
                    + x[7] * (y[3] - y[4])),
            ],
            [
                K * (y[2] * ((z[6] - z[3]) - (z[0] - z[5]))
                    + y[3] * (z[2] - z[0])
                    + y[0] * ((z[3] - z[4]) - (z[5] - z[2]))
                    + y[5] * ((z[4] - z[6]) - (z[2] - z[0]))
                    + y[6] * (z[5] - z[2])
                    + y[4] * (z[0] - z[5])),
                K * (z[2] * ((x[6] - x[3]) - (x[0] - x[5]))
                    + z[3] * (x[2] - x[0])
                    + z[0] * ((x[3] - x[4]) - (x[5] - x[2]))
                    + z[5] * ((x[4] - x[6]) - (x[2] - x[0]))
                    + z[6] * (x[5] - x[2])
                    + z[4] * (x[0] - x[5])),
                K * (x[2] * ((y[6] - y[3]) - (y[0] - y[5]))
                    + x[3] * (y[2] - y[0])
                    + x[0] * ((y[3] - y[4]) - (y[5] - y[2]))
                    + x[5] * ((y[4] - y[6]) - (y[2] - y[0]))
                    + x[6] * (y[5] - y[2])
                    + x[4] * (y[0] - y[5])),
            ],
            [
                K * (y[3] * ((z[7] - z[0]) - (z[1] - z[6]))
                    + y[0] * (z[3] - z[1])
                    + y[1] * ((z[0] - z[5]) - (z[6] - z[3]))
                    + y[6] * ((z[5] - z[7]) - (z[3] - z[1]))
                    + y[7] * (z[6] - z[3])
                    + y[5] * (z[1] - z[6])),
                K * (z[3] * ((x[7] - x[0]) - (x[1] - x[6]))
                    + z[0] * (x[3] - x[1])
                    + z[1] * ((x[0] - x[5]) - (x[6] - x[3]))
                    + z[6] * ((x[5] - x[7]) - (x[3] - x[1]))
                    + z[7] * (x[6] - x[3])
                    + z[5] * (x[1] - x[6])),
                K * (x[3] * ((y[7] - y[0]) - (y[1] - y[6]))
                    + x[0] * (y[3] - y[1])
                    + x[1] * ((y[0] - y[5]) - (y[6] - y[3]))
                    + x[6] * ((y[5] - y[7]) - (y[3] - y[1]))
                    + x[7] * (y[6] - y[3])
                    + x[5] * (y[1] - y[6])),
            ],
            [
                K * (y[0] * ((z[4] - z[1]) - (z[2] - z[7]))
                    + y[1] * (z[0] - z[2])
                    + y[2] * ((z[1] - z[6]) - (z[7] - z[0]))
                    + y[7] * ((z[6] - z[4]) - (z[0] - z[2]))
                    + y[4] * (z[7] - z[0])
                    + y[6] * (z[2] - z[7])),
                K * (z[0] * ((x[4] - x[1]) - (x[2] - x[7]))
                    + z[1] * (x[0] - x[2])
                    + z[2] * ((x[1] - x[6]) - (x[7] - x[0]))
                    + z[7] * ((x[6] - x[4]) - (x[0] - x[2]))
                    + z[4] * (x[7] - x[0])
                    + z[6] * (x[2] - x[7])),
                K * (x[0] * ((y[4] - y[1]) - (y[2] - y[7]))
                    + x[1] * (y[0] - y[2])
                    + x[2] * ((y[1] - y[6]) - (y[7] - y[0]))
                    + x[7] * ((y[6] - y[4]) - (y[0] - y[2]))
                    + x[4] * (y[7] - y[0])
                    + x[6] * (y[2] - y[7])),
            ],
            [
                K * (y[7] * ((z[3] - z[6]) - (z[5] - z[0]))
                    + y[6] * (z[7] - z[5])
                    + y[5] * ((z[6] - z[1]) - (z[0] - z[7]))
                    + y[0] * ((z[1] - z[3]) - (z[7] - z[5]))
                    + y[3] * (z[0] - z[7])
                    + y[1] * (z[5] - z[0])),
                K * (z[7] * ((x[3] - x[6]) - (x[5] - x[0]))
                    + z[6] * (x[7] - x[5])
                    + z[5] * ((x[6] - x[1]) - (x[0] - x[7]))
                    + z[0] * ((x[1] - x[3]) - (x[7] - x[5]))
                    + z[3] * (x[0] - x[7])
                    + z[1] * (x[5] - x[0])),
                K * (x[7] * ((y[3] - y[6]) - (y[5] - y[0]))
                    + x[6] * (y[7] - y[5])
                    + x[5] * ((y[6] - y[1]) - (y[0] - y[7]))
                    + x[0] * ((y[1] - y[3]) - (y[7] - y[5]))
                    + x[3] * (y[0] - y[7])
                    + x[1] * (y[5] - y[0])),
            ],
            [
                K * (y[4] * ((z[0] - z[7]) - (z[6] - z[1]))
                    + y[7] * (z[4] - z[6])
                    + y[6] * ((z[7] - z[2]) - (z[1] - z[4]))
                    + y[1] * ((z[2] - z[0]) - (z[4] - z[6]))
                    + y[0] * (z[1] - z[4])
                    + y[2] * (z[6] - z[1])),
                K * (z[4] * ((x[0] - x[7]) - (x[6] - x[1]))
                    + z[7] * (x[4] - x[6])
                    + z[6] * ((x[7] - x[2]) - (x[1] - x[4]))
                    + z[1] * ((x[2] - x[0]) - (x[4] - x[6]))
                    + z[0] * (x[1] - x[4])
                    + z[2] * (x[6] - x[1])),
                K * (x[4] * ((y[0] - y[7]) - (y[6] - y[1]))
                    + x[7] * (y[4] - y[6])
                    + x[6] * ((y[7] - y[2]) - (y[1] - y[4]))
                    + x[1] * ((y[2] - y[0]) - (y[4] - y[6]))
                    + x[0] * (y[1] - y[4])
                    + x[2] * (y[6] - y[1])),
            ],
            [
                K * (y[5] * ((z[1] - z[4]) - (z[7] - z[2]))
                    + y[4] * (z[5] - z[7])
                    + y[7] * ((z[4] - z[3]) - (z[2] - z[5]))
                    + y[2] * ((z[3] - z[1]) - (z[5] - z[7]))
                    + y[1] * (z[2] - z[5])
                    + y[3] * (z[7] - z[2])),
                K * (z[5] * ((x[1] - x[4]) - (x[7] - x[2]))
                    + z[4] * (x[5] - x[7])
                    + z[7] * ((x[4] - x[3]) - (x[2] - x[5]))
                    + z[2] * ((x[3] - x[1]) - (x[5] - x[7]))
                    + z[1] * (x[2] - x[5])
                    + z[3] * (x[7] - x[2])),
                K * (x[5] * ((y[1] - y[4]) - (y[7] - y[2]))
                    + x[4] * (y[5] - y[7])
                    + x[7] * ((y[4] - y[3]) - (y[2] - y[5]))
                    + x[2] * ((y[3] - y[1]) - (y[5] - y[7]))
                    + x[1] * (y[2] - y[5])
                    + x[3] * (y[7] - y[2])),
            ],
            [
                K * (y[6] * ((z[2] - z[5]) - (z[4] - z[3]))
                    + y[5] * (z[6] - z[4])
                    + y[4] * ((z[5] - z[0]) - (z[3] - z[6]))
                    + y[3] * ((z[0] - z[2]) - (z[6] - z[4]))
                    + y[2] * (z[3] - z[6])
                    + y[0] * (z[4] - z[3])),
                K * (z[6] * ((x[2] - x[5]) - (x[4] - x[3]))
                    + z[5] * (x[6] - x[4])
                    + z[4] * ((x[5] - x[0]) - (x[3] - x[6]))
                    + z[3] * ((x[0] - x[2]) - (x[6] - x[4]))
                    + z[2] * (x[3] - x[6])
                    + z[0] * (x[4] - x[3])),
                K * (x[6] * ((y[2] - y[5]) - (y[4] - y[3]))
                    + x[5] * (y[6] - y[4])
                    + x[4] * ((y[5] - y[0]) - (y[3] - y[6]))
                    + x[3] * ((y[0] - y[2]) - (y[6] - y[4]))
                    + x[2] * (y[3] - y[6])
                    + x[0] * (y[4] - y[3])),
            ],
        ]
    }};
}

/// FB uniform-gradient matrix `B[I][a] = ∂V/∂x_aI` and the exact volume of
/// the trilinear hexahedron, `V = Σ_I x_I B[I][0]`.
#[inline]
pub fn b_matrix(p: &[[f64; 3]; 8]) -> ([[f64; 3]; 8], f64) {
    let x: [f64; 8] = std::array::from_fn(|i| p[i][0]);
    let y: [f64; 8] = std::array::from_fn(|i| p[i][1]);
    let z: [f64; 8] = std::array::from_fn(|i| p[i][2]);
    let b = fb_b_matrix!(x, y, z);
    let vol = (0..8).map(|i| x[i] * b[i][0]).sum();
    (b, vol)
}

/// Hourglass base vectors ξη, ηζ, ζξ, ξηζ at the nodes.
const fn hourglass_base() -> [[f64; 8]; 4] {
    let mut h = [[0.0; 8]; 4];
    let mut i = 0;
    while i < 8 {
        let c = HEX_CORNERS[i];
        h[0][i] = c[0] * c[1];
        h[1][i] = c[1] * c[2];
        h[2][i] = c[2] * c[0];
        h[3][i] = c[0] * c[1] * c[2];
        i += 1;
    }
    h
}
const HG_BASE: [[f64; 8]; 4] = hourglass_base();

/// FB γ vectors `γ_α = h_α − (1/V) Σ_a (h_α·x_a) B_a`: orthogonal to every
/// linear field on any hexahedron.
#[inline]
pub fn gamma_vectors(x: &[[f64; 3]; 8], b: &[[f64; 3]; 8], vol: f64) -> [[f64; 8]; 4] {
    let mut g = [[0.0; 8]; 4];
    let inv_v = 1.0 / vol;
    for (a, h) in HG_BASE.iter().enumerate() {
        let mut hx = [0.0; 3];
        for i in 0..8 {
            for c in 0..3 {
                hx[c] += h[i] * x[i][c];
            }
        }
        for i in 0..8 {
            g[a][i] = h[i] - inv_v * (hx[0] * b[i][0] + hx[1] * b[i][1] + hx[2] * b[i][2]);
        }
    }
    g
}

/// Viscous hourglass forces `f_I = −a_h Σ_α q_α γ_αI` with `q_α = Σ_I v_I γ_αI`
/// and `a_h = QH ρ c V^(2/3) / 4` (LS-DYNA type 1–2 scaling); adds them to `f`
/// and returns the (non-negative) dissipated power.
#[inline]
pub fn add_hourglass(
    gamma: &[[f64; 8]; 4],
    v: &[[f64; 3]; 8],
    a_h: f64,
    f: &mut [[f64; 3]; 8],
) -> f64 {
    let mut power = 0.0;
    for g in gamma {
        let mut q = [0.0; 3];
        for i in 0..8 {
            for c in 0..3 {
                q[c] += v[i][c] * g[i];
            }
        }
        power += a_h * (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]);
        for i in 0..8 {
            for c in 0..3 {
                f[i][c] -= a_h * q[c] * g[i];
            }
        }
    }
    power
}

/// Velocity gradient `L_ij = ∂v_i/∂x_j = (1/V) Σ_I v_iI B_jI`.
#[inline]
pub fn velocity_gradient(v: &[[f64; 3]; 8], b: &[[f64; 3]; 8], vol: f64) -> [[f64; 3]; 3] {
    let mut l = [[0.0; 3]; 3];
    for i in 0..8 {
        for r in 0..3 {
            for c in 0..3 {
                l[r][c] += v[i][r] * b[i][c];
            }
        }
    }
    let inv = 1.0 / vol;
    l.map(|row| row.map(|x| x * inv))
}

/// `(v^(1/3), v^(2/3))` for positive finite `v`: a bit-level guess of
/// v^(−1/3) and four division-free Newton steps (a libm `cbrt`, or Newton on
/// the cube root itself, costs a chain of divisions in the hot loop).
#[inline]
pub fn cbrt_and_square(v: f64) -> (f64, f64) {
    let mut r = f64::from_bits(0x553e_eeee_eeee_f000 - v.to_bits() / 3);
    for _ in 0..4 {
        r *= (4.0 - v * r * r * r) * (1.0 / 3.0);
    }
    (v * r * r, v * r)
}

/// Largest face area (diagonal cross product; exact for planar faces).
#[inline]
pub fn max_face_area(x: &[[f64; 3]; 8]) -> f64 {
    // Squared doubled area |d1 × d2|² of the quad (a, b, c, d), diagonals ac, bd.
    #[inline(always)]
    fn a2(x: &[[f64; 3]; 8], a: usize, b: usize, c: usize, d: usize) -> f64 {
        let d1 = [x[c][0] - x[a][0], x[c][1] - x[a][1], x[c][2] - x[a][2]];
        let d2 = [x[d][0] - x[b][0], x[d][1] - x[b][1], x[d][2] - x[b][2]];
        let n0 = d1[1] * d2[2] - d1[2] * d2[1];
        let n1 = d1[2] * d2[0] - d1[0] * d2[2];
        let n2 = d1[0] * d2[1] - d1[1] * d2[0];
        n0 * n0 + n1 * n1 + n2 * n2
    }
    // The six faces of HEX_FACES, written out so the indices are constants.
    let m = [
        a2(x, 0, 3, 2, 1),
        a2(x, 4, 5, 6, 7),
        a2(x, 0, 1, 5, 4),
        a2(x, 1, 2, 6, 5),
        a2(x, 2, 3, 7, 6),
        a2(x, 3, 0, 4, 7),
    ];
    let mut a2max = m[0];
    for &v in &m[1..] {
        if v > a2max {
            a2max = v;
        }
    }
    0.5 * a2max.sqrt()
}

/// One element's nodal forces `[node][component]`, N. Cache-line aligned
/// (192 B = 3 lines), so that the element phase can write a whole block with
/// streaming stores, which skip the read-for-ownership of lines it
/// overwrites anyway.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C, align(64))]
pub struct ForceBlock(pub [[f64; 3]; 8]);

impl ForceBlock {
    /// All blocks as one list of nodal vectors (entry `8 e + local node`).
    pub fn flat(blocks: &[ForceBlock]) -> &[[f64; 3]] {
        // SAFETY: ForceBlock is repr(C) around 24 doubles with no padding
        // (192 is a multiple of the alignment), so the blocks are
        // 8 · len contiguous [f64; 3].
        unsafe { std::slice::from_raw_parts(blocks.as_ptr().cast(), 8 * blocks.len()) }
    }
}

/// A fixed number of zero [`ForceBlock`]s on cache-line boundaries. The
/// memory comes zeroed from the system (calloc), so pages not yet written
/// cost nothing, as for `vec![0.0; n]`; a 64-byte aligned allocation would
/// be zeroed by hand, touching every page at model build.
pub struct ForceVec {
    blocks: std::ptr::NonNull<ForceBlock>,
    len: usize,
    raw: *mut u8,
    layout: std::alloc::Layout,
}

// SAFETY: ForceVec owns its blocks (plain doubles) as a Vec would.
unsafe impl Send for ForceVec {}
// SAFETY: shared access only reads.
unsafe impl Sync for ForceVec {}

impl ForceVec {
    pub fn zeros(n: usize) -> Self {
        // One block more than needed at 16-byte alignment: the first 64-byte
        // boundary is at most 48 bytes in.
        let size = (n + 1) * std::mem::size_of::<ForceBlock>();
        let layout = std::alloc::Layout::from_size_align(size, 16).expect("force array size");
        // SAFETY: the layout has non-zero size.
        let raw = unsafe { std::alloc::alloc_zeroed(layout) };
        if raw.is_null() {
            std::alloc::handle_alloc_error(layout);
        }
        let off = raw.align_offset(64);
        assert!(off <= 48);
        // SAFETY: raw + off + 192 n is within the allocation (off ≤ 48 <
        // 192); all-zero bytes are valid ForceBlocks.
        let blocks = unsafe { std::ptr::NonNull::new_unchecked(raw.add(off).cast()) };
        ForceVec {
            blocks,
            len: n,
            raw,
            layout,
        }
    }
}

impl Drop for ForceVec {
    fn drop(&mut self) {
        // SAFETY: allocated in `zeros` with this layout.
        unsafe { std::alloc::dealloc(self.raw, self.layout) };
    }
}

impl std::ops::Deref for ForceVec {
    type Target = [ForceBlock];
    fn deref(&self) -> &[ForceBlock] {
        // SAFETY: `len` initialised blocks at an aligned address (see `zeros`).
        unsafe { std::slice::from_raw_parts(self.blocks.as_ptr(), self.len) }
    }
}

impl std::ops::DerefMut for ForceVec {
    fn deref_mut(&mut self) -> &mut [ForceBlock] {
        // SAFETY: as in `deref`, and `&mut self` is exclusive.
        unsafe { std::slice::from_raw_parts_mut(self.blocks.as_ptr(), self.len) }
    }
}

impl std::ops::Deref for ForceBlock {
    type Target = [[f64; 3]; 8];
    fn deref(&self) -> &Self::Target {
        &self.0
    }
}

impl std::ops::DerefMut for ForceBlock {
    fn deref_mut(&mut self) -> &mut Self::Target {
        &mut self.0
    }
}

/// Per-element state carried between steps. Cache-line aligned (3 lines),
/// so that the element phase writes whole states with streaming stores.
#[derive(Debug, Clone, Copy, Default)]
#[repr(C, align(64))]
pub struct ElemState {
    pub pt: PointState,
    /// Current volume, m³.
    pub vol: f64,
    /// Sound speed at the current state, m/s.
    pub c: f64,
    /// Bulk viscosity of the last step, Pa.
    pub q: f64,
    /// Stable dt of this element (before the safety factor), s.
    pub dt: f64,
    /// Hourglass work dissipated in the last step, J.
    pub hg_work: f64,
    pub status: Status,
    /// Derived strength terms of the material update (results do not
    /// depend on it: a fresh [`PointCache::default`] recomputes them); it
    /// sits in the line padding, so it costs no memory traffic of its own.
    pub cache: PointCache,
}

/// Equal physical state (the cache is left out).
impl PartialEq for ElemState {
    fn eq(&self, o: &Self) -> bool {
        self.pt == o.pt
            && self.vol == o.vol
            && self.c == o.c
            && self.q == o.q
            && self.dt == o.dt
            && self.hg_work == o.hg_work
            && self.status == o.status
    }
}

/// Outcome of an element update.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Status {
    #[default]
    Ok,
    /// Damage reached 1 (candidate for erosion).
    Failed,
    /// Volume at mid-step or end of step is not positive.
    Inverted,
    /// Stress, energy or forces are not finite.
    NonFinite,
    /// Deleted.
    Eroded,
}

/// Constants of the element update shared by all elements.
#[derive(Debug, Clone, Copy)]
pub struct ElemParams {
    pub q_lin: f64,
    pub q_quad: f64,
    pub hourglass: f64,
}

/// Advance one element from `old` over `dt`: mid-step strain rate and spin
/// from `v` (at n+½) referred to the mid-step geometry, material update, end-of-step
/// nodal forces (stress + bulk viscosity + hourglass) at `x` (n+1).
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn update_element(
    mat: &Material,
    prm: &ElemParams,
    vol0: f64,
    old: &ElemState,
    new: &mut ElemState,
    x: &[[f64; 3]; 8],
    v: &[[f64; 3]; 8],
    dt: f64,
    force: &mut [[f64; 3]; 8],
) {
    let conn: [u32; 8] = std::array::from_fn(|i| i as u32);
    let (xl, vl) = (gather_lanes(x, &[&conn], 1), gather_lanes(v, &[&conn], 1));
    let pm = PreparedMaterial::new(mat);
    let inp = BlockInput::<1> {
        mats: [mat],
        prepared: [&pm],
        vol0: [vol0],
        inv_mass: [0.0],
        old: [old],
        x: &xl,
        v: &vl,
        n: 1,
    };
    struct One<'a>(&'a mut ElemState, &'a mut [[f64; 3]; 8]);
    impl BlockOut for One<'_> {
        fn state(&mut self, _: usize, st: &ElemState) {
            *self.0 = *st;
        }
        fn force(&mut self, _: usize) -> &mut [[f64; 3]; 8] {
            self.1
        }
    }
    update_block::<1, false>(prm, &inp, dt, &mut One(new, force));
}

/// Largest `a_h Σ_I 1/m_I · Δt` the viscous hourglass damping may reach: the
/// explicit limit of a dashpot is 2, the margin covers distorted elements
/// (|γ_αI| > 1) and uneven node masses. The same cap as the axisymmetric
/// quad's `a_h Σ γ²/m Δt ≤ 0.5` (|γ_αI| = 1 on a parallelepiped, and the FB
/// modes are orthogonal, so each mode's rate is a_h Σ_I 1/m_I).
pub const HG_RATE_LIMIT: f64 = 0.5;

/// One value per element of a block of `W` elements. The element kernel runs
/// its geometry and force arithmetic on the lanes in lock-step so that the
/// compiler emits packed SIMD instructions; each lane performs exactly the
/// operations of a lone element, so results do not depend on the blocking.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(transparent)]
pub struct Lanes<const W: usize>(pub [f64; W]);

impl<const W: usize> Lanes<W> {
    #[inline(always)]
    pub fn splat(v: f64) -> Self {
        Lanes([v; W])
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        Lanes(std::array::from_fn(|l| {
            if o.0[l] > self.0[l] {
                o.0[l]
            } else {
                self.0[l]
            }
        }))
    }
}

macro_rules! lane_op {
    ($tr:ident, $f:ident, $op:tt) => {
        impl<const W: usize> std::ops::$tr for Lanes<W> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                Lanes(std::array::from_fn(|l| self.0[l] $op o.0[l]))
            }
        }
        impl<const W: usize> std::ops::$tr<Lanes<W>> for f64 {
            type Output = Lanes<W>;
            #[inline(always)]
            fn $f(self, o: Lanes<W>) -> Lanes<W> {
                Lanes(std::array::from_fn(|l| self $op o.0[l]))
            }
        }
    };
}
lane_op!(Add, add, +);
lane_op!(Sub, sub, -);
lane_op!(Mul, mul, *);
lane_op!(Div, div, /);

impl<const W: usize> std::ops::Neg for Lanes<W> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Lanes(self.0.map(|v| -v))
    }
}

/// Signed sums `h_α · a` of 8 nodal values with the hourglass base vectors
/// (entries ±1, see `HG_BASE`), as add/subtract butterflies.
#[inline(always)]
fn hg_project<const W: usize>(a: &[Lanes<W>; 8]) -> [Lanes<W>; 4] {
    let (s01, s23, s45, s67) = (a[0] - a[1], a[2] - a[3], a[4] - a[5], a[6] - a[7]);
    let (a01, a23, a45, a67) = (a[0] + a[1], a[2] + a[3], a[4] + a[5], a[6] + a[7]);
    let (lo, hi) = (s01 + s23, s45 + s67);
    [
        lo + hi,
        (a01 + a67) - (a23 + a45),
        (s01 + s67) - (s23 + s45),
        hi - lo,
    ]
}

/// Nodal values `Σ_α h_αI q_α` (the transpose of [`hg_project`]).
#[inline(always)]
fn hg_expand<const W: usize>(q: &[Lanes<W>; 4]) -> [Lanes<W>; 8] {
    let (a, b) = (q[0] + q[2], q[0] - q[2]);
    let (c, d) = (q[1] + q[3], q[1] - q[3]);
    [a + d, c - a, b - c, -(b + d), b - d, -(b + c), a + c, d - a]
}

/// Largest face area of each lane's hexahedron (see [`max_face_area`]).
#[inline(always)]
fn max_face_area_lanes<const W: usize>(x: &[[Lanes<W>; 8]; 3]) -> Lanes<W> {
    #[inline(always)]
    fn a2<const W: usize>(
        x: &[[Lanes<W>; 8]; 3],
        a: usize,
        b: usize,
        c: usize,
        d: usize,
    ) -> Lanes<W> {
        let d1 = [x[0][c] - x[0][a], x[1][c] - x[1][a], x[2][c] - x[2][a]];
        let d2 = [x[0][d] - x[0][b], x[1][d] - x[1][b], x[2][d] - x[2][b]];
        let n0 = d1[1] * d2[2] - d1[2] * d2[1];
        let n1 = d1[2] * d2[0] - d1[0] * d2[2];
        let n2 = d1[0] * d2[1] - d1[1] * d2[0];
        n0 * n0 + n1 * n1 + n2 * n2
    }
    let m = a2(x, 0, 3, 2, 1)
        .max(a2(x, 4, 5, 6, 7))
        .max(a2(x, 0, 1, 5, 4))
        .max(a2(x, 1, 2, 6, 5))
        .max(a2(x, 2, 3, 7, 6))
        .max(a2(x, 3, 0, 4, 7));
    Lanes(std::array::from_fn(|l| 0.5 * m.0[l].sqrt()))
}

/// Inputs of [`update_block`] for `W` elements.
#[derive(Debug, Clone, Copy)]
pub struct BlockInput<'a, const W: usize> {
    pub mats: [&'a Material; W],
    /// The same materials with their update constants computed once.
    pub prepared: [&'a PreparedMaterial; W],
    /// Initial volumes, m³.
    pub vol0: [f64; W],
    /// Σ_I 1/m_I over each element's nodes, 1/kg, for the hourglass cap
    /// ([`HG_RATE_LIMIT`]); 0 leaves the damping uncapped.
    pub inv_mass: [f64; W],
    pub old: [&'a ElemState; W],
    /// Node coordinates at n+1, `x[component][node]`.
    pub x: &'a [[Lanes<W>; 8]; 3],
    /// Node velocities at n+½, `v[component][node]`.
    pub v: &'a [[Lanes<W>; 8]; 3],
    /// Lanes in use; the others are padding (copies) and their outputs are
    /// left untouched.
    pub n: usize,
}

/// Where [`update_block`] puts lane `k`'s new state and forces (each once,
/// whole, lanes in order).
pub trait BlockOut {
    /// Lane `k`'s new state; its forces are already written.
    fn state(&mut self, k: usize, st: &ElemState);
    fn force(&mut self, k: usize) -> &mut [[f64; 3]; 8];
}

/// [`update_element`] on a block of `W` elements (the first `inp.n` lanes).
#[inline(always)]
pub fn update_block<const W: usize, const AVX: bool>(
    prm: &ElemParams,
    inp: &BlockInput<W>,
    dt: f64,
    out: &mut impl BlockOut,
) {
    let [x, y, z] = inp.x;
    let vel = inp.v;
    let b = fb_b_matrix!(x, y, z);
    let mut vol = Lanes::splat(0.0);
    for i in 0..8 {
        vol = vol + x[i] * b[i][0];
    }
    let inv_vol = 1.0 / vol;
    // Velocity gradient at n+1: L_rc = (1/V) Σ_I v_rI B_cI.
    let mut l_end = [[Lanes::splat(0.0); 3]; 3];
    for i in 0..8 {
        for r in 0..3 {
            for c in 0..3 {
                l_end[r][c] = l_end[r][c] + vel[r][i] * b[i][c];
            }
        }
    }
    for row in &mut l_end {
        for v in row {
            *v = *v * inv_vol;
        }
    }
    // Mid-step gradient from the end-of-step one: x^{n+1} = x^{n+½} + ½Δt v
    // gives L_mid = L_end (I − ½Δt L_end)⁻¹, exact for linear fields (so a
    // rigid rotation gives D = 0 exactly) and one B-matrix cheaper than
    // evaluating the mid-step geometry.
    let h = 0.5 * dt;
    let mut m = [[Lanes::splat(0.0); 3]; 3];
    for r in 0..3 {
        for c in 0..3 {
            m[r][c] = Lanes::splat(if r == c { 1.0 } else { 0.0 }) - h * l_end[r][c];
        }
    }
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    let inv_det = 1.0 / det;
    let minv = [
        [
            (m[1][1] * m[2][2] - m[1][2] * m[2][1]) * inv_det,
            (m[0][2] * m[2][1] - m[0][1] * m[2][2]) * inv_det,
            (m[0][1] * m[1][2] - m[0][2] * m[1][1]) * inv_det,
        ],
        [
            (m[1][2] * m[2][0] - m[1][0] * m[2][2]) * inv_det,
            (m[0][0] * m[2][2] - m[0][2] * m[2][0]) * inv_det,
            (m[0][2] * m[1][0] - m[0][0] * m[1][2]) * inv_det,
        ],
        [
            (m[1][0] * m[2][1] - m[1][1] * m[2][0]) * inv_det,
            (m[0][1] * m[2][0] - m[0][0] * m[2][1]) * inv_det,
            (m[0][0] * m[1][1] - m[0][1] * m[1][0]) * inv_det,
        ],
    ];
    let mut l = [[Lanes::splat(0.0); 3]; 3];
    for r in 0..3 {
        for c in 0..3 {
            l[r][c] =
                l_end[r][0] * minv[0][c] + l_end[r][1] * minv[1][c] + l_end[r][2] * minv[2][c];
        }
    }
    // Material update, one lane at a time; the stress and the hourglass
    // coefficient go back into lanes for the forces.
    let mut live = [false; W];
    let mut sig6 = [Lanes::splat(0.0); 6];
    let mut pq = Lanes::splat(0.0);
    let mut a_h = Lanes::splat(0.0);
    let mut c_l = [0.0; W];
    let mut ev_l = [0.0; W];
    let mut failed = [false; W];
    // New states are built here and stored whole at the end (streaming
    // stores on AVX2): the old state with its cache, fields replaced below.
    // (Written lane by lane into place: a returned array is copied by a
    // memcpy call.)
    let mut new_buf = std::mem::MaybeUninit::<[ElemState; W]>::uninit();
    let p = new_buf.as_mut_ptr() as *mut ElemState;
    for k in 0..W {
        // SAFETY: k < W, within the array.
        unsafe { p.add(k).write(*inp.old[if k < inp.n { k } else { 0 }]) };
    }
    // SAFETY: all W states were written above.
    let new = unsafe { new_buf.assume_init_mut() };
    for k in 0..inp.n {
        let old = inp.old[k];
        let st = &mut new[k];
        st.hg_work = 0.0;
        let (vk, dk) = (vol.0[k], det.0[k]);
        if vk.is_nan() || vk <= 0.0 || dk.is_nan() || dk <= 0.0 {
            // Inverted at the end of the step, or the mid-step configuration
            // would be.
            let bad = if vk.is_nan() || vk <= 0.0 { vk } else { dk };
            st.status = if bad.is_finite() {
                Status::Inverted
            } else {
                Status::NonFinite
            };
            st.vol = if vk.is_nan() || vk <= 0.0 {
                vk
            } else {
                vk * dk
            };
            continue;
        }
        let lk = [
            [l[0][0].0[k], l[0][1].0[k], l[0][2].0[k]],
            [l[1][0].0[k], l[1][1].0[k], l[1][2].0[k]],
            [l[2][0].0[k], l[2][1].0[k], l[2][2].0[k]],
        ];
        let (d, spin) = materials::tensor::split_velocity_gradient(&lk);
        let mat = inp.mats[k];
        let rho0 = mat.density;
        let rho_old = rho0 * inp.vol0[k] / old.vol;
        let rho_new = rho0 * inp.vol0[k] / vk;
        // Bulk viscosity, compression only (LS-DYNA form, l = V^(1/3)).
        let ev = d[0] + d[1] + d[2];
        let (len, vol23) = cbrt_and_square(vk);
        let q = if ev < 0.0 {
            rho_new * len * (prm.q_quad * len * ev * ev - prm.q_lin * old.c * ev)
        } else {
            0.0
        };
        // The nodes moved over this step under the forces of t^n (with the
        // previous q) and t^{n+1} (with this q): book the mean, as the EOS
        // update does for the pressure, so q's work matches the nodal work.
        // (Bitwise `update_point_cached(mat, ..)`, without preparing the
        // material's constants again for every element.)
        let (res, c) = update_point_prepared(
            inp.prepared[k],
            &mut st.pt,
            &PointInput {
                d,
                spin,
                dt,
                rho_old,
                rho_new,
                q: 0.5 * (old.q + q),
            },
            &mut st.cache,
        );
        st.vol = vk;
        st.q = q;
        st.c = c;
        for j in 0..6 {
            sig6[j].0[k] = st.pt.s[j];
        }
        pq.0[k] = st.pt.p + q;
        let mut ah = prm.hourglass * rho_new * c * vol23 / 4.0;
        let rate = inp.inv_mass[k] * dt;
        if ah * rate > HG_RATE_LIMIT {
            ah = HG_RATE_LIMIT / rate;
        }
        a_h.0[k] = ah;
        c_l[k] = c;
        ev_l[k] = ev;
        failed[k] = res.failed;
        live[k] = true;
    }
    // Internal forces f_I = −σ B_I with σ = s − (p + q) I.
    let s = &sig6;
    let mut sig = [
        [s[0] - pq, s[3], s[5]],
        [s[3], s[1] - pq, s[4]],
        [s[5], s[4], s[2] - pq],
    ];
    // Hourglass (FB γ vectors, folded): q_α = Σ_I v_I γ_αI = h_α·v − L_end (h_α·x),
    // and f_I −= a_h Σ_α q_α γ_αI = −a_h Σ_α q_α h_αI + (a_h/V) M B_I with
    // M = Σ_α q_α ⊗ (h_α·x): the second term joins the stress, so the γ
    // vectors are never formed.
    let mut hg_work = Lanes::splat(0.0);
    // a_h q_α per component, when hourglass control is on.
    let mut hg_q = None;
    if prm.hourglass > 0.0 {
        let hx = [hg_project(x), hg_project(y), hg_project(z)];
        let hv = [
            hg_project(&vel[0]),
            hg_project(&vel[1]),
            hg_project(&vel[2]),
        ];
        // qa[r][α]
        let mut qa = [[Lanes::splat(0.0); 4]; 3];
        for r in 0..3 {
            for al in 0..4 {
                qa[r][al] = hv[r][al]
                    - (l_end[r][0] * hx[0][al] + l_end[r][1] * hx[1][al] + l_end[r][2] * hx[2][al]);
            }
        }
        let mut power = Lanes::splat(0.0);
        for r in 0..3 {
            for al in 0..4 {
                power = power + qa[r][al] * qa[r][al];
            }
        }
        hg_work = dt * a_h * power;
        let kv = a_h * inv_vol;
        for r in 0..3 {
            for j in 0..3 {
                let mm = qa[r][0] * hx[j][0]
                    + qa[r][1] * hx[j][1]
                    + qa[r][2] * hx[j][2]
                    + qa[r][3] * hx[j][3];
                sig[r][j] = sig[r][j] - kv * mm;
            }
        }
        let mut q = qa;
        for r in 0..3 {
            for al in 0..4 {
                q[r][al] = a_h * qa[r][al];
            }
        }
        hg_q = Some(q);
    }
    let stress_force =
        |i: usize, r: usize| -(sig[r][0] * b[i][0] + sig[r][1] * b[i][1] + sig[r][2] * b[i][2]);
    let mut f = [[Lanes::splat(0.0); 3]; 8];
    match &hg_q {
        Some(q) => {
            for r in 0..3 {
                let node = hg_expand(&q[r]);
                for i in 0..8 {
                    f[i][r] = stress_force(i, r) - node[i];
                }
            }
        }
        // Without hourglass forces: x − 0 = x, so this is the same sum.
        None => {
            for i in 0..8 {
                for r in 0..3 {
                    f[i][r] = stress_force(i, r);
                }
            }
        }
    }
    // The finiteness probe's force sum, lane-wise in the order of a plain
    // loop over the element's 24 values.
    let mut fsum = Lanes::splat(0.0);
    for fi in &f {
        for &fr in fi {
            fsum = fsum + fr;
        }
    }
    #[cfg(target_arch = "x86_64")]
    let rows = if AVX {
        // SAFETY: AVX is set only on CPUs with AVX2 (checked at run time).
        Some(unsafe { avx::force_rows(&f) })
    } else {
        None
    };
    #[cfg(not(target_arch = "x86_64"))]
    let rows: Option<[[[f64; 3]; 8]; W]> = None;
    // Stable dt: l_e / (Q + sqrt(Q² + c²)), l_e = V / A_max.
    let le = vol / max_face_area_lanes(inp.x);
    for k in 0..inp.n {
        let st = &mut new[k];
        let fk = out.force(k);
        if !live[k] {
            *fk = [[0.0; 3]; 8];
        } else {
            match &rows {
                // SAFETY: `rows` is only set on AVX2 CPUs.
                #[cfg(target_arch = "x86_64")]
                Some(rows) => unsafe { avx::stream(fk, &rows[k]) },
                #[cfg(not(target_arch = "x86_64"))]
                Some(rows) => *fk = rows[k],
                None => {
                    for i in 0..8 {
                        for r in 0..3 {
                            fk[i][r] = f[i][r].0[k];
                        }
                    }
                }
            }
            let fsum = fsum.0[k];
            st.hg_work = hg_work.0[k];
            let (c, ev, le) = (c_l[k], ev_l[k], le.0[k]);
            let qd = if ev < 0.0 {
                prm.q_lin * c + prm.q_quad * le * ev.abs()
            } else {
                0.0
            };
            st.dt = le / (qd + (qd * qd + c * c).sqrt());
            // One sum catches any NaN or infinity among the checked values.
            let probe = st.pt.p + st.pt.e_int + st.pt.s.iter().sum::<f64>() + st.dt + fsum;
            st.status = if !probe.is_finite() {
                Status::NonFinite
            } else if failed[k] {
                Status::Failed
            } else {
                Status::Ok
            };
        }
        out.state(k, st);
    }
}

/// Transposes the nodal values of up to `W` elements into lanes; lanes
/// beyond `n` repeat the first element.
#[inline(always)]
pub fn gather_lanes<const W: usize>(
    nodes: &[[f64; 3]],
    conn: &[&[u32; 8]; W],
    n: usize,
) -> [[Lanes<W>; 8]; 3] {
    let mut out = [[Lanes::splat(0.0); 8]; 3];
    for l in 0..W {
        let el = conn[if l < n { l } else { 0 }];
        for i in 0..8 {
            let p = nodes[el[i] as usize];
            out[0][i].0[l] = p[0];
            out[1][i].0[l] = p[1];
            out[2][i].0[l] = p[2];
        }
    }
    out
}

/// The lane transposes with AVX shuffles (W = 4): the same values moved,
/// no arithmetic, so results are those of the plain loops.
#[cfg(target_arch = "x86_64")]
pub mod avx {
    use super::Lanes;
    use std::arch::x86_64::*;
    use std::mem::MaybeUninit;

    /// [`gather_lanes`](super::gather_lanes) for `W = 4`: each node's xyz
    /// is read with one masked load (the fourth double is not touched) and
    /// four nodes are transposed into lanes by unpack/permute.
    ///
    /// # Safety
    /// The CPU must support AVX2, and every node index of the lanes in use
    /// (`conn[..n]`, and `conn[0]`) must be below `nodes.len()` (not checked).
    #[target_feature(enable = "avx2")]
    #[inline]
    pub unsafe fn gather_lanes<'a, const W: usize>(
        nodes: &[[f64; 3]],
        conn: &[&[u32; 8]; W],
        n: usize,
        out: &'a mut MaybeUninit<[[Lanes<W>; 8]; 3]>,
    ) -> &'a [[Lanes<W>; 8]; 3] {
        assert!(W == 4);
        let el: [&[u32; 8]; 4] = std::array::from_fn(|l| conn[if l < n { l } else { 0 }]);
        let mask = _mm256_setr_epi64x(-1, -1, -1, 0);
        // Every value is written below (no zero fill first), in place (a
        // returned array would be copied out by a memcpy call).
        let dst = out.as_mut_ptr() as *mut f64;
        for i in 0..8 {
            let r: [__m256d; 4] = std::array::from_fn(|l| {
                // SAFETY: the index is in bounds (the caller's contract), so
                // p is valid for 3 doubles; lane 3 is masked off.
                unsafe {
                    let p = nodes.get_unchecked(el[l][i] as usize);
                    _mm256_maskload_pd(p.as_ptr(), mask)
                }
            });
            let t0 = _mm256_unpacklo_pd(r[0], r[1]); // x0 x1 z0 z1
            let t1 = _mm256_unpackhi_pd(r[0], r[1]); // y0 y1 -  -
            let t2 = _mm256_unpacklo_pd(r[2], r[3]); // x2 x3 z2 z3
            let t3 = _mm256_unpackhi_pd(r[2], r[3]); // y2 y3 -  -
            let xyz = [
                _mm256_permute2f128_pd(t0, t2, 0x20),
                _mm256_permute2f128_pd(t1, t3, 0x20),
                _mm256_permute2f128_pd(t0, t2, 0x31),
            ];
            for c in 0..3 {
                // SAFETY: Lanes<4> is 4 contiguous doubles (repr transparent).
                unsafe { _mm256_storeu_pd(dst.add(4 * (8 * c + i)), xyz[c]) };
            }
        }
        // SAFETY: all 3 × 8 lanes of 4 doubles were stored above.
        unsafe { out.assume_init_ref() }
    }

    /// `*dst = *src` for a [`ForceBlock`](super::ForceBlock)'s forces or an
    /// [`ElemState`](super::ElemState) (192 bytes, 64-byte aligned), with
    /// streaming stores when `dst` is 32-byte aligned: the lines are written
    /// whole without being read first. The caller fences (`_mm_sfence`)
    /// before another thread may read `dst`.
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[target_feature(enable = "avx2")]
    #[inline]
    pub fn stream<T: Copy>(dst: &mut T, src: &T) {
        const { assert!(std::mem::size_of::<T>() == 192) };
        let d = dst as *mut T as *mut f64;
        if !(d as usize).is_multiple_of(32) {
            *dst = *src;
            return;
        }
        let s = src as *const T as *const f64;
        for g in 0..6 {
            // SAFETY: both are 192 bytes; d is 32-byte aligned.
            unsafe { _mm256_stream_pd(d.add(4 * g), _mm256_loadu_pd(s.add(4 * g))) };
        }
    }

    /// Orders this thread's streaming stores before its later stores (the
    /// signal that hands the data to another thread).
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[target_feature(enable = "avx2")]
    #[inline]
    pub fn fence() {
        _mm_sfence();
    }

    /// Lane forces `f[node][component]` (W = 4) as one `[[f64; 3]; 8]` per
    /// lane: six 4×4 transposes of consecutive values.
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[target_feature(enable = "avx2")]
    #[inline]
    pub fn force_rows<const W: usize>(f: &[[Lanes<W>; 3]; 8]) -> [[[f64; 3]; 8]; W] {
        assert!(W == 4);
        let mut rows = std::mem::MaybeUninit::<[[[f64; 3]; 8]; W]>::uninit();
        let src = f.as_ptr() as *const f64;
        let dst = rows.as_mut_ptr() as *mut f64;
        for g in 0..6 {
            // SAFETY: f is 24 groups of 4 contiguous doubles (Lanes<4> is
            // repr transparent) and rows 4 × 24 doubles; g < 6 stays in bounds.
            unsafe {
                let a: [__m256d; 4] =
                    std::array::from_fn(|j| _mm256_loadu_pd(src.add(4 * (4 * g + j))));
                let t0 = _mm256_unpacklo_pd(a[0], a[1]);
                let t1 = _mm256_unpackhi_pd(a[0], a[1]);
                let t2 = _mm256_unpacklo_pd(a[2], a[3]);
                let t3 = _mm256_unpackhi_pd(a[2], a[3]);
                _mm256_storeu_pd(dst.add(4 * g), _mm256_permute2f128_pd(t0, t2, 0x20));
                _mm256_storeu_pd(dst.add(24 + 4 * g), _mm256_permute2f128_pd(t1, t3, 0x20));
                _mm256_storeu_pd(dst.add(48 + 4 * g), _mm256_permute2f128_pd(t0, t2, 0x31));
                _mm256_storeu_pd(dst.add(72 + 4 * g), _mm256_permute2f128_pd(t1, t3, 0x31));
            }
        }
        // SAFETY: all 4 × 24 doubles were stored above.
        unsafe { rows.assume_init() }
    }
}

/// Stable dt of an element at rest in its initial state.
pub fn initial_dt(mat: &Material, x: &[[f64; 3]; 8]) -> (f64, f64, f64) {
    let (_, vol) = b_matrix(x);
    let c = mat.wave_speed(mat.density, 0.0);
    (vol, c, vol / max_face_area(x) / c)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Volume by 2×2×2 Gauss quadrature of det J (exact for trilinear hexes).
    fn gauss_volume(x: &[[f64; 3]; 8]) -> f64 {
        let g = 1.0 / 3.0_f64.sqrt();
        let mut v = 0.0;
        for &xi in &[-g, g] {
            for &eta in &[-g, g] {
                for &zeta in &[-g, g] {
                    let mut j = [[0.0; 3]; 3];
                    for (i, c) in HEX_CORNERS.iter().enumerate() {
                        let dn = [
                            c[0] * (1.0 + c[1] * eta) * (1.0 + c[2] * zeta) / 8.0,
                            c[1] * (1.0 + c[0] * xi) * (1.0 + c[2] * zeta) / 8.0,
                            c[2] * (1.0 + c[0] * xi) * (1.0 + c[1] * eta) / 8.0,
                        ];
                        for a in 0..3 {
                            for r in 0..3 {
                                j[a][r] += dn[a] * x[i][r];
                            }
                        }
                    }
                    let det = j[0][0] * (j[1][1] * j[2][2] - j[1][2] * j[2][1])
                        - j[0][1] * (j[1][0] * j[2][2] - j[1][2] * j[2][0])
                        + j[0][2] * (j[1][0] * j[2][1] - j[1][1] * j[2][0]);
                    v += det;
                }
            }
        }
        v
    }

    fn distorted() -> [[f64; 3]; 8] {
        let mut x = HEX_CORNERS.map(|c| c.map(|v| 0.5 * (v + 1.0)));
        let pert = [
            [0.05, -0.02, 0.03],
            [0.1, 0.04, -0.05],
            [-0.07, 0.12, 0.02],
            [0.03, -0.06, 0.08],
            [-0.04, 0.05, -0.1],
            [0.08, -0.03, 0.06],
            [0.15, 0.1, 0.2],
            [-0.05, 0.07, -0.03],
        ];
        for i in 0..8 {
            for c in 0..3 {
                x[i][c] += pert[i][c];
            }
        }
        x
    }

    /// The permutation-table form of the FB formula.
    fn b_generic(x: &[[f64; 3]; 8]) -> [[f64; 3]; 8] {
        let xs: [f64; 8] = std::array::from_fn(|i| x[i][0]);
        let ys: [f64; 8] = std::array::from_fn(|i| x[i][1]);
        let zs: [f64; 8] = std::array::from_fn(|i| x[i][2]);
        std::array::from_fn(|i| {
            let p = &PERM[i];
            [
                fb_term(&ys, &zs, p),
                fb_term(&zs, &xs, p),
                fb_term(&xs, &ys, p),
            ]
        })
    }

    #[test]
    fn unrolled_b_matches_permutation_table() {
        let x = distorted();
        let (b, _) = b_matrix(&x);
        let g = b_generic(&x);
        for i in 0..8 {
            for a in 0..3 {
                assert!((b[i][a] - g[i][a]).abs() < 1e-15, "{i} {a}");
            }
        }
    }

    #[test]
    fn unrolled_face_area_matches_table() {
        let x = distorted();
        let mut amax = 0.0_f64;
        for f in &HEX_FACES {
            let d1: [f64; 3] = std::array::from_fn(|c| x[f[2]][c] - x[f[0]][c]);
            let d2: [f64; 3] = std::array::from_fn(|c| x[f[3]][c] - x[f[1]][c]);
            let n = [
                d1[1] * d2[2] - d1[2] * d2[1],
                d1[2] * d2[0] - d1[0] * d2[2],
                d1[0] * d2[1] - d1[1] * d2[0],
            ];
            amax = amax.max(0.5 * (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt());
        }
        assert!((max_face_area(&x) - amax).abs() < 1e-15);
    }

    /// The folded hourglass force equals the γ-vector form on a distorted,
    /// moving element (stress-free material, so only hourglass remains).
    #[test]
    fn folded_hourglass_matches_gamma_vectors() {
        let lib = materials::MaterialLibrary::load_dir(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../cases/materials"
        ))
        .unwrap();
        let mat = lib
            .get("paper.fe")
            .unwrap()
            .clone()
            .with_strength(materials::Strength::Hydrodynamic);
        let x = distorted();
        let v: [[f64; 3]; 8] = std::array::from_fn(|i| {
            let h = HG_BASE[0][i] + 0.5 * HG_BASE[3][i];
            [3.0 * h + x[i][1], -2.0 * h, h - 0.5 * x[i][0]]
        });
        let (b, vol) = b_matrix(&x);
        let prm = ElemParams {
            q_lin: 0.0,
            q_quad: 0.0,
            hourglass: 0.1,
        };
        let old = ElemState {
            pt: PointState::new(300.0),
            vol,
            c: 4000.0,
            ..Default::default()
        };
        let mut new = old;
        let mut f = [[0.0; 3]; 8];
        update_element(&mat, &prm, vol, &old, &mut new, &x, &v, 0.0, &mut f);
        // Reference: stress forces with the state's pressure, plus γ hourglass.
        let p = new.pt.p;
        let mut want = [[0.0; 3]; 8];
        for i in 0..8 {
            for r in 0..3 {
                want[i][r] = p * b[i][r];
            }
        }
        let a_h = 0.1 * mat.density * new.c * cbrt_and_square(vol).1 / 4.0;
        let power = add_hourglass(&gamma_vectors(&x, &b, vol), &v, a_h, &mut want);
        let scale = want.iter().flatten().fold(0.0_f64, |m, v| m.max(v.abs()));
        let err = (0..8)
            .flat_map(|i| (0..3).map(move |r| (i, r)))
            .map(|(i, r)| (f[i][r] - want[i][r]).abs() / scale)
            .fold(0.0, f64::max);
        println!("folded vs gamma-vector hourglass: max force diff {err:.1e} of max force (tol 1e-12), power {power:.3e}");
        assert!(power > 0.0);
        assert!(err < 1e-12);
    }

    #[test]
    fn hourglass_butterflies_match_base_vectors() {
        let a: [Lanes<1>; 8] = std::array::from_fn(|i| Lanes([(i * i) as f64 + 0.5 * i as f64]));
        let p = hg_project(&a);
        let q: [Lanes<1>; 4] = std::array::from_fn(|al| Lanes([1.0 + al as f64 * 3.0]));
        let e = hg_expand(&q);
        for al in 0..4 {
            let want: f64 = (0..8).map(|i| HG_BASE[al][i] * a[i].0[0]).sum();
            assert_eq!(p[al].0[0], want, "project {al}");
        }
        for i in 0..8 {
            let want: f64 = (0..4).map(|al| HG_BASE[al][i] * q[al].0[0]).sum();
            assert_eq!(e[i].0[0], want, "expand {i}");
        }
    }

    #[test]
    fn force_blocks_are_zero_and_line_aligned() {
        let f = ForceVec::zeros(5);
        assert_eq!(f.len(), 5);
        assert!(f.iter().all(|b| *b == ForceBlock::default()));
        assert_eq!(f.as_ptr() as usize % 64, 0);
        assert_eq!(std::mem::size_of::<ElemState>() % 64, 0);
        assert_eq!(ForceBlock::flat(&f).len(), 40);
        println!("5 zeroed force blocks, 64-byte aligned (tol: exact)");
    }

    #[test]
    fn fast_cbrt_is_accurate() {
        let mut worst = 0.0_f64;
        for k in -300..300 {
            let v = 1.7_f64 * 10f64.powf(k as f64 / 10.0);
            let (c, c2) = cbrt_and_square(v);
            worst = worst.max((c / v.cbrt() - 1.0).abs());
            worst = worst.max((c2 / v.cbrt().powi(2) - 1.0).abs());
        }
        println!("fast cbrt: worst relative error {worst:.2e} (tol 1e-11)");
        assert!(worst < 1e-11);
    }

    #[test]
    fn b_matrix_is_volume_derivative() {
        let x = distorted();
        let (b, vol) = b_matrix(&x);
        let vg = gauss_volume(&x);
        assert!((vol - vg).abs() < 1e-13, "{vol} vs {vg}");
        let h = 1e-6;
        let mut worst = 0.0_f64;
        for i in 0..8 {
            for a in 0..3 {
                let mut xp = x;
                xp[i][a] += h;
                let mut xm = x;
                xm[i][a] -= h;
                let fd = (gauss_volume(&xp) - gauss_volume(&xm)) / (2.0 * h);
                worst = worst.max((fd - b[i][a]).abs());
            }
        }
        println!("FB B vs finite-difference dV/dx: worst {worst:.2e} (tol 1e-8)");
        assert!(worst < 1e-8);
    }
}
