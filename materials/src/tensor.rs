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
    let m = trace(a) / 3.0;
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
    let (wxy, wyz, wzx) = (w[0] * dt, w[1] * dt, w[2] * dt);
    // W = [[0, wxy, -wzx], [-wxy, 0, wyz], [wzx, -wyz, 0]]
    let (sxx, syy, szz, sxy, syz, szx) = (s[0], s[1], s[2], s[3], s[4], s[5]);
    // (W s − s W) = W s + (W s)^T because s symmetric and W skew.
    let ws = |i: usize, j: usize| -> f64 {
        let wm = [[0.0, wxy, -wzx], [-wxy, 0.0, wyz], [wzx, -wyz, 0.0]];
        let sm = [[sxx, sxy, szx], [sxy, syy, syz], [szx, syz, szz]];
        (0..3).map(|k| wm[i][k] * sm[k][j]).sum::<f64>()
    };
    let r = |i: usize, j: usize| ws(i, j) + ws(j, i);
    [
        sxx + r(0, 0),
        syy + r(1, 1),
        szz + r(2, 2),
        sxy + r(0, 1),
        syz + r(1, 2),
        szx + r(2, 0),
    ]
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
