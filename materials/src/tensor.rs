//! Small symmetric-tensor helpers. Hot loops in the solvers call these, so
//! they are plain arrays and inline functions rather than a matrix library.

/// Symmetric 3×3 tensor in Voigt order `xx, yy, zz, xy, yz, zx` (tensor shear).
pub type Sym6 = [f64; 6];

#[inline]
pub fn trace(a: &Sym6) -> f64 {
    a[0] + a[1] + a[2]
}

/// Deviatoric part `a - tr(a)/3 I`.
#[inline]
pub fn deviator(a: &Sym6) -> Sym6 {
    let m = trace(a) * (1.0 / 3.0);
    [a[0] - m, a[1] - m, a[2] - m, a[3], a[4], a[5]]
}

/// Double contraction `a : b` (shear terms count twice).
#[inline]
pub fn ddot(a: &Sym6, b: &Sym6) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + 2.0 * (a[3] * b[3] + a[4] * b[4] + a[5] * b[5])
}

/// Von Mises equivalent of a deviatoric tensor: `sqrt(3/2 s:s)`.
#[inline]
pub fn von_mises(s: &Sym6) -> f64 {
    (1.5 * ddot(s, s)).sqrt()
}

/// Jaumann co-rotation of `s` over `dt`: `s + dt (W s − s W)`, where the spin
/// `W` is the skew part of the velocity gradient given by its three
/// independent components `w = [W_xy, W_yz, W_zx]` (`W_xy = ½(∂vx/∂y − ∂vy/∂x)`).
#[inline]
pub fn jaumann_rotate(s: &Sym6, w: &[f64; 3], dt: f64) -> Sym6 {
    // W = [[0, a, -c], [-a, 0, b], [c, -b, 0]]; W s − s W = W s + (W s)ᵀ for
    // symmetric s and skew W, written out (this runs once per point per step).
    let (a, b, c) = (w[0] * dt, w[1] * dt, w[2] * dt);
    let (sxx, syy, szz, sxy, syz, szx) = (s[0], s[1], s[2], s[3], s[4], s[5]);
    let ws00 = a * sxy - c * szx;
    let ws01 = a * syy - c * syz;
    let ws02 = a * syz - c * szz;
    let ws10 = -a * sxx + b * szx;
    let ws11 = -a * sxy + b * syz;
    let ws12 = -a * szx + b * szz;
    let ws20 = c * sxx - b * sxy;
    let ws21 = c * sxy - b * syy;
    let ws22 = c * szx - b * syz;
    [
        sxx + 2.0 * ws00,
        syy + 2.0 * ws11,
        szz + 2.0 * ws22,
        sxy + ws01 + ws10,
        syz + ws12 + ws21,
        szx + ws20 + ws02,
    ]
}

/// Split a velocity gradient L into the rate of deformation D = sym(L) and
/// the spin components `[W_xy, W_yz, W_zx]` of W = skew(L), as `update_point` takes them.
#[inline]
pub fn split_velocity_gradient(l: &[[f64; 3]; 3]) -> (Sym6, [f64; 3]) {
    let d = [
        l[0][0],
        l[1][1],
        l[2][2],
        0.5 * (l[0][1] + l[1][0]),
        0.5 * (l[1][2] + l[2][1]),
        0.5 * (l[2][0] + l[0][2]),
    ];
    let spin = [
        0.5 * (l[0][1] - l[1][0]),
        0.5 * (l[1][2] - l[2][1]),
        0.5 * (l[2][0] - l[0][2]),
    ];
    (d, spin)
}

#[inline]
pub fn scale(a: &Sym6, k: f64) -> Sym6 {
    [a[0] * k, a[1] * k, a[2] * k, a[3] * k, a[4] * k, a[5] * k]
}

#[inline]
pub fn add(a: &Sym6, b: &Sym6) -> Sym6 {
    [
        a[0] + b[0],
        a[1] + b[1],
        a[2] + b[2],
        a[3] + b[3],
        a[4] + b[4],
        a[5] + b[5],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The written-out rotation against the matrix product W s − s W.
    #[test]
    fn jaumann_matches_matrix_product() {
        let s = [1.0, -2.0, 0.5, 0.3, -0.7, 0.2];
        let w = [0.4, -0.1, 0.25];
        let m = [[s[0], s[3], s[5]], [s[3], s[1], s[4]], [s[5], s[4], s[2]]];
        let wm = [[0.0, w[0], -w[2]], [-w[0], 0.0, w[1]], [w[2], -w[1], 0.0]];
        let mut r = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                for k in 0..3 {
                    r[i][j] += wm[i][k] * m[k][j] - m[i][k] * wm[k][j];
                }
            }
        }
        let got = jaumann_rotate(&s, &w, 1.0);
        let want = [
            s[0] + r[0][0],
            s[1] + r[1][1],
            s[2] + r[2][2],
            s[3] + r[0][1],
            s[4] + r[1][2],
            s[5] + r[2][0],
        ];
        let err = got
            .iter()
            .zip(&want)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        println!("Jaumann written out vs matrix product: max diff {err:.1e} (tol 1e-15)");
        assert!(err < 1e-15);
    }
}
