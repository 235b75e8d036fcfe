//! One material point's update over one step: the constitutive driver that
//! the FE hex, the axisymmetric quad and SPH all call, so the physics lives
//! in one place.

use crate::damage::{triaxiality, JcDamage};
use crate::eos::PreparedEos;
use crate::jc::{return_scale, ReturnScale};
use crate::library::{Material, Strength};
use crate::tensor::{add, ddot, deviator, jaumann_rotate, scale, von_mises, Sym6};
use crate::thermal::plastic_heating;

/// State carried by each element or particle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PointState {
    /// Deviatoric Cauchy stress, Pa.
    pub s: Sym6,
    /// Pressure (positive in compression), Pa, excluding artificial viscosity.
    pub p: f64,
    pub eps_p: f64,
    /// Plastic strain rate of the last step, 1/s.
    pub eps_dot_p: f64,
    pub temp: f64,
    /// JC damage D; the point has failed at D ≥ 1.
    pub damage: f64,
    /// Internal energy per initial volume, J/m³.
    pub e_int: f64,
    /// Flow stress at the current state, Pa.
    pub yield_stress: f64,
}

/// Number of values in [`PointState::to_values`].
pub const POINT_VALUES: usize = 13;

impl PointState {
    /// The state as plain numbers in a fixed order, for checkpoints: every
    /// solver writes and reads its points through this pair.
    pub fn to_values(&self) -> [f64; POINT_VALUES] {
        let s = &self.s;
        [
            s[0],
            s[1],
            s[2],
            s[3],
            s[4],
            s[5],
            self.p,
            self.eps_p,
            self.eps_dot_p,
            self.temp,
            self.damage,
            self.e_int,
            self.yield_stress,
        ]
    }

    /// The inverse of [`to_values`](Self::to_values); `v` holds at least
    /// [`POINT_VALUES`] numbers.
    pub fn from_values(v: &[f64]) -> PointState {
        PointState {
            s: [v[0], v[1], v[2], v[3], v[4], v[5]],
            p: v[6],
            eps_p: v[7],
            eps_dot_p: v[8],
            temp: v[9],
            damage: v[10],
            e_int: v[11],
            yield_stress: v[12],
        }
    }

    pub fn new(temp0: f64) -> Self {
        PointState {
            temp: temp0,
            ..Default::default()
        }
    }

    /// Full Cauchy stress σ = s − p I (without viscosity).
    pub fn stress(&self) -> Sym6 {
        let s = &self.s;
        [
            s[0] - self.p,
            s[1] - self.p,
            s[2] - self.p,
            s[3],
            s[4],
            s[5],
        ]
    }

    pub fn von_mises(&self) -> f64 {
        von_mises(&self.s)
    }
}

/// Kinematics of one step at a point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointInput {
    /// Rate of deformation D (symmetric velocity gradient), 1/s.
    pub d: Sym6,
    /// Spin components `[W_xy, W_yz, W_zx]`, 1/s.
    pub spin: [f64; 3],
    pub dt: f64,
    pub rho_old: f64,
    pub rho_new: f64,
    /// Artificial (bulk) viscosity pressure applied this step, Pa; its work
    /// is dissipated into internal energy.
    pub q: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PointOutcome {
    pub d_eps_p: f64,
    /// Damage reached 1 this step or earlier.
    pub failed: bool,
    /// At or above melt: no deviatoric strength.
    pub melted: bool,
}

/// Start-of-step strength terms of a point, kept between steps by a solver
/// so that the elastic path needs no `powf`. Each value is keyed by the
/// exact input it came from and recomputed when that changes, so results are
/// bitwise those of [`update_point`]; the cache is derived state (start a
/// restored run with [`PointCache::default`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointCache {
    temp: f64,
    thermal: f64,
    eps_p: f64,
    hardening: f64,
}

impl Default for PointCache {
    fn default() -> Self {
        // NaN keys never match: the first use computes.
        PointCache {
            temp: f64::NAN,
            thermal: 0.0,
            eps_p: f64::NAN,
            hardening: 0.0,
        }
    }
}

/// The constants of a material's point update, computed once (at model
/// setup) instead of in every call: the same operations on the same numbers,
/// so [`update_point_prepared`] is bitwise [`update_point_cached`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PreparedMaterial {
    rho0: f64,
    shear: f64,
    /// 2G.
    two_shear: f64,
    strength: Strength,
    damage: Option<JcDamage>,
    eos: PreparedEos,
    pressure_cutoff: f64,
    taylor_quinney: f64,
    specific_heat: f64,
    /// Floor of the bulk modulus in the sound speed, K · 1e-3.
    bulk_floor: f64,
    /// 4G/3 of the sound speed (0 without strength).
    four_thirds_shear: f64,
}

impl PreparedMaterial {
    pub fn new(mat: &Material) -> Self {
        let g = mat.elastic.shear;
        let gs = match mat.strength {
            Strength::Hydrodynamic => 0.0,
            _ => g,
        };
        PreparedMaterial {
            rho0: mat.density,
            shear: g,
            two_shear: 2.0 * g,
            strength: mat.strength,
            damage: mat.damage,
            eos: PreparedEos::new(&mat.eos),
            pressure_cutoff: mat.pressure_cutoff,
            taylor_quinney: mat.taylor_quinney,
            specific_heat: mat.specific_heat,
            bulk_floor: mat.elastic.bulk * 1e-3,
            four_thirds_shear: 4.0 * gs / 3.0,
        }
    }
}

/// How a deviatoric tensor is stored: the full [`Sym6`], or the four
/// non-zero components `[rr, zz, θθ, rz]` of an axisymmetric point (the zθ
/// and θr shears are zero there, and the only spin is W_rz). Both forms do
/// the same operations on the non-zero components, so an axisymmetric point
/// gets bitwise the results of the full form with zeros in the other slots.
pub trait StressForm: Copy {
    /// The independent spin components.
    type Spin: Copy;
    fn zero() -> Self;
    fn deviator(&self) -> Self;
    /// Jaumann co-rotation over `dt` (see [`jaumann_rotate`]).
    fn rotate(&self, w: &Self::Spin, dt: f64) -> Self;
    fn add(&self, o: &Self) -> Self;
    fn scale(&self, k: f64) -> Self;
    /// Double contraction (shear terms twice).
    fn ddot(&self, o: &Self) -> f64;
}

impl StressForm for Sym6 {
    type Spin = [f64; 3];
    #[inline(always)]
    fn zero() -> Self {
        [0.0; 6]
    }
    #[inline(always)]
    fn deviator(&self) -> Self {
        deviator(self)
    }
    #[inline(always)]
    fn rotate(&self, w: &[f64; 3], dt: f64) -> Self {
        jaumann_rotate(self, w, dt)
    }
    #[inline(always)]
    fn add(&self, o: &Self) -> Self {
        add(self, o)
    }
    #[inline(always)]
    fn scale(&self, k: f64) -> Self {
        scale(self, k)
    }
    #[inline(always)]
    fn ddot(&self, o: &Self) -> f64 {
        ddot(self, o)
    }
}

/// Axisymmetric deviator `[rr, zz, θθ, rz]` (Sym6 slots 0–3 with r, z, θ as
/// x, y, z).
pub type Axi4 = [f64; 4];

impl StressForm for Axi4 {
    /// W_rz.
    type Spin = f64;
    #[inline(always)]
    fn zero() -> Self {
        [0.0; 4]
    }
    #[inline(always)]
    fn deviator(&self) -> Self {
        let m = (self[0] + self[1] + self[2]) * (1.0 / 3.0);
        [self[0] - m, self[1] - m, self[2] - m, self[3]]
    }
    #[inline(always)]
    fn rotate(&self, w: &f64, dt: f64) -> Self {
        // `jaumann_rotate` with W_yz = W_zx = 0, term by term in its order.
        let a = w * dt;
        let [srr, szz, stt, srz] = *self;
        [
            srr + 2.0 * (a * srz),
            szz + 2.0 * (-a * srz),
            stt,
            srz + a * szz + -a * srr,
        ]
    }
    #[inline(always)]
    fn add(&self, o: &Self) -> Self {
        [
            self[0] + o[0],
            self[1] + o[1],
            self[2] + o[2],
            self[3] + o[3],
        ]
    }
    #[inline(always)]
    fn scale(&self, k: f64) -> Self {
        [self[0] * k, self[1] * k, self[2] * k, self[3] * k]
    }
    #[inline(always)]
    fn ddot(&self, o: &Self) -> f64 {
        self[0] * o[0] + self[1] * o[1] + self[2] * o[2] + 2.0 * (self[3] * o[3])
    }
}

/// Advance a point by one step.
///
/// Deviatoric stress: Jaumann co-rotation, elastic trial, JC radial return.
/// Pressure and energy: `E¹ = E⁰ + W_dev − (½(p⁰ + p¹) + q) ΔV/V0`, solved
/// exactly because the EOS is linear in E; then the spall cutoff.
/// Heating: Taylor–Quinney from the plastic increment.
pub fn update_point(mat: &Material, st: &mut PointState, inp: &PointInput) -> PointOutcome {
    let pm = PreparedMaterial::new(mat);
    let mut s = st.s;
    let r = update::<_, false>(
        &pm,
        st,
        &mut s,
        &Kinematics::of(inp),
        &mut PointCache::default(),
    );
    st.s = s;
    r.0
}

/// [`update_point`] with a solver-held [`PointCache`], also returning the
/// sound speed at the new state: `mat.wave_speed(rho_new, e_int)` (to
/// rounding) from the EOS evaluation the pressure update already made.
#[inline]
pub fn update_point_cached(
    mat: &Material,
    st: &mut PointState,
    inp: &PointInput,
    cache: &mut PointCache,
) -> (PointOutcome, f64) {
    update_point_prepared(&PreparedMaterial::new(mat), st, inp, cache)
}

/// [`update_point_cached`] with the material's constants prepared once.
#[inline]
pub fn update_point_prepared(
    pm: &PreparedMaterial,
    st: &mut PointState,
    inp: &PointInput,
    cache: &mut PointCache,
) -> (PointOutcome, f64) {
    let mut s = st.s;
    let r = update::<_, true>(pm, st, &mut s, &Kinematics::of(inp), cache);
    st.s = s;
    r
}

/// Kinematics of one step at an axisymmetric point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxiInput {
    /// Rate of deformation `[D_rr, D_zz, D_θθ, D_rz]`, 1/s.
    pub d: Axi4,
    /// Spin W_rz = ½(∂v_r/∂z − ∂v_z/∂r), 1/s.
    pub w_rz: f64,
    pub dt: f64,
    pub rho_old: f64,
    pub rho_new: f64,
    /// Artificial viscosity pressure, Pa (see [`PointInput::q`]).
    pub q: f64,
}

/// The update of an axisymmetric point (`st.s[4]` = `st.s[5]` = 0, which
/// stay 0) on its four non-zero components: bitwise [`update_point_prepared`]
/// with `d = [D_rr, D_zz, D_θθ, D_rz, 0, 0]` and `spin = [W_rz, 0, 0]`.
#[inline]
pub fn update_point_axi(
    pm: &PreparedMaterial,
    st: &mut PointState,
    inp: &AxiInput,
    cache: &mut PointCache,
) -> (PointOutcome, f64) {
    let mut s = [st.s[0], st.s[1], st.s[2], st.s[3]];
    let kin = Kinematics {
        d: inp.d,
        spin: inp.w_rz,
        dt: inp.dt,
        rho_old: inp.rho_old,
        rho_new: inp.rho_new,
        q: inp.q,
    };
    let r = update::<_, true>(pm, st, &mut s, &kin, cache);
    st.s[..4].copy_from_slice(&s);
    r
}

/// Kinematics of `W` axisymmetric points over one step (see [`AxiInput`]);
/// lane `l` of every array is point `l`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxiLanes<const W: usize> {
    pub d: [[f64; W]; 4],
    pub w_rz: [f64; W],
    pub dt: f64,
    pub rho_old: [f64; W],
    pub rho_new: [f64; W],
    pub q: [f64; W],
}

/// [`update_point_axi`] of `W` points of one material at once, for the common
/// case only: a Johnson–Cook material with a Mie–Grüneisen EOS (linear
/// denominator), every lane's cache current, every trial stress inside the
/// yield surface and no melt. The arithmetic runs on lanes (packed SIMD);
/// each lane gets bitwise the result of [`update_point_axi`] (the same
/// operations in the same order, the branches as selects). Returns the sound
/// speeds, or `None` with nothing changed if any lane is not such a point
/// (update those one by one).
#[inline(always)]
pub fn update_axi_elastic_lanes<const W: usize>(
    pm: &PreparedMaterial,
    st: &mut [PointState; W],
    cache: &[PointCache; W],
    inp: &AxiLanes<W>,
) -> Option<[f64; W]> {
    use lanes::V;
    let Strength::JohnsonCook(jc) = &pm.strength else {
        return None;
    };
    let PreparedEos::MieGruneisen(mg) = &pm.eos else {
        return None;
    };
    if !mg.linear_den {
        return None;
    }
    #[inline(always)]
    fn lane<const W: usize>(st: &[PointState; W], f: impl Fn(&PointState) -> f64) -> V<W> {
        V(std::array::from_fn(|l| f(&st[l])))
    }
    let s_old: [V<W>; 4] = std::array::from_fn(|i| lane(st, |p| p.s[i]));
    let dt = inp.dt;
    // Deviator, rotation, trial: `update` with the Axi4 form, on lanes.
    let d = inp.d.map(V);
    let m = (d[0] + d[1] + d[2]) * (1.0 / 3.0);
    let dd = [d[0] - m, d[1] - m, d[2] - m, d[3]];
    let a = V(inp.w_rz) * dt;
    let na = -a;
    let rot = [
        s_old[0] + 2.0 * (a * s_old[3]),
        s_old[1] + 2.0 * (na * s_old[3]),
        s_old[2],
        s_old[3] + a * s_old[1] + na * s_old[0],
    ];
    let k2g = pm.two_shear * dt;
    let trial: [V<W>; 4] = std::array::from_fn(|i| rot[i] + dd[i] * k2g);
    let q2 = 1.5
        * (trial[0] * trial[0]
            + trial[1] * trial[1]
            + trial[2] * trial[2]
            + 2.0 * (trial[3] * trial[3]));
    let hard = V::<W>(std::array::from_fn(|l| cache[l].hardening));
    let thermal = V::<W>(std::array::from_fn(|l| cache[l].thermal));
    let sy0 = hard * thermal;
    let yield2 = sy0 * sy0;
    let mut ok = true;
    for l in 0..W {
        let (p, c) = (&st[l], &cache[l]);
        // `return_scale`'s elastic exit with the cache `update` would keep.
        ok &= c.temp == p.temp
            && c.eps_p == p.eps_p
            && thermal.0[l] > 0.0
            && q2.0[l] <= yield2.0[l]
            && !(jc.thermal_softening && p.temp >= jc.t_melt);
    }
    if !ok {
        return None;
    }
    let rho0 = pm.rho0;
    let (rho_old, rho_new, q) = (V(inp.rho_old), V(inp.rho_new), V(inp.q));
    let p_old = lane(st, |p| p.p);
    let e_old = lane(st, |p| p.e_int);
    let v_ratio_mid = rho0 / (0.5 * (rho_old + rho_new));
    let s_mid: [V<W>; 4] = std::array::from_fn(|i| (s_old[i] + trial[i]) * 0.5);
    let sd = s_mid[0] * dd[0] + s_mid[1] * dd[1] + s_mid[2] * dd[2] + 2.0 * (s_mid[3] * dd[3]);
    let w_dev = dt * sd * v_ratio_mid;
    let dv = rho0 / rho_new - rho0 / rho_old;
    // MgPrepared::eval with both branches and a select.
    let mu = rho_new * mg.inv_rho0 - 1.0;
    let g1 = mg.gamma0 + mg.a * mu;
    let num = mg.k0 * mu * (1.0 + mg.alpha * mu - mg.beta * mu * mu);
    let dnum = mg.k0 * (1.0 + mu * (mg.two_alpha - mg.three_beta * mu));
    let (den, dden) = (1.0 - mg.s1m1 * mu, -mg.s1m1);
    let inv_den = 1.0 / den;
    let inv_den2 = inv_den * inv_den;
    let zero = V::splat(0.0);
    let f1 = V::select_lt(zero, mu, num * inv_den2, mg.k0 * mu);
    let df = V::select_lt(
        zero,
        mu,
        (dnum - 2.0 * num * dden * inv_den) * inv_den2 * mg.inv_rho0,
        V::splat(mg.k0 * mg.inv_rho0),
    );
    let inv_e = 1.0 / (1.0 + 0.5 * g1 * dv);
    let e_a = (e_old + w_dev - (0.5 * p_old + 0.5 * f1 + q) * dv) * inv_e;
    let p_a = f1 + g1 * e_a;
    let cutoff = V::splat(pm.pressure_cutoff);
    let p1 = V::select_lt(p_a, cutoff, cutoff, p_a);
    let e_b = e_old + w_dev - (0.5 * p_old + 0.5 * p1 + q) * dv;
    let e1 = V::select_lt(p_a, cutoff, e_b, e_a);
    // Sound speed (MgPrepared::tangent_bulk_inv, Material::wave_speed).
    let inv_rho = 1.0 / rho_new;
    let pt = f1 + g1 * e1;
    let dpdrho = df + mg.dg * e1 + g1 * pt * rho0 * inv_rho * inv_rho;
    let k = (rho_new * dpdrho).max(mg.k_floor).max(pm.bulk_floor);
    let c = ((k + pm.four_thirds_shear) * inv_rho).sqrt();
    for (l, p) in st.iter_mut().enumerate() {
        for (si, ti) in p.s.iter_mut().zip(&trial) {
            *si = ti.0[l];
        }
        p.p = p1.0[l];
        p.e_int = e1.0[l];
        p.eps_p += 0.0;
        p.eps_dot_p = 0.0;
        p.yield_stress = sy0.0[l];
    }
    Some(c.0)
}

/// Packed lanes for [`update_axi_elastic_lanes`]: one value per point, each
/// operation lane by lane (the compiler emits SIMD instructions).
mod lanes {
    #[derive(Debug, Clone, Copy)]
    #[repr(transparent)]
    pub struct V<const W: usize>(pub [f64; W]);

    impl<const W: usize> V<W> {
        #[inline(always)]
        pub fn splat(v: f64) -> Self {
            V([v; W])
        }
        /// `x` where `a < b`, else `y`.
        #[inline(always)]
        pub fn select_lt(a: Self, b: Self, x: Self, y: Self) -> Self {
            V(std::array::from_fn(|l| {
                if a.0[l] < b.0[l] {
                    x.0[l]
                } else {
                    y.0[l]
                }
            }))
        }
        /// `f64::max` lane by lane.
        #[inline(always)]
        pub fn max(self, o: f64) -> Self {
            V(self.0.map(|v| v.max(o)))
        }
        #[inline(always)]
        pub fn sqrt(self) -> Self {
            V(self.0.map(f64::sqrt))
        }
    }

    macro_rules! lane_op {
        ($tr:ident, $f:ident, $op:tt) => {
            impl<const W: usize> std::ops::$tr for V<W> {
                type Output = Self;
                #[inline(always)]
                fn $f(self, o: Self) -> Self {
                    V(std::array::from_fn(|l| self.0[l] $op o.0[l]))
                }
            }
            impl<const W: usize> std::ops::$tr<f64> for V<W> {
                type Output = Self;
                #[inline(always)]
                fn $f(self, o: f64) -> Self {
                    V(std::array::from_fn(|l| self.0[l] $op o))
                }
            }
            impl<const W: usize> std::ops::$tr<V<W>> for f64 {
                type Output = V<W>;
                #[inline(always)]
                fn $f(self, o: V<W>) -> V<W> {
                    V(std::array::from_fn(|l| self $op o.0[l]))
                }
            }
        };
    }
    lane_op!(Add, add, +);
    lane_op!(Sub, sub, -);
    lane_op!(Mul, mul, *);
    lane_op!(Div, div, /);

    impl<const W: usize> std::ops::Neg for V<W> {
        type Output = Self;
        #[inline(always)]
        fn neg(self) -> Self {
            V(self.0.map(|v| -v))
        }
    }
}

struct Kinematics<T: StressForm> {
    d: T,
    spin: T::Spin,
    dt: f64,
    rho_old: f64,
    rho_new: f64,
    q: f64,
}

impl Kinematics<Sym6> {
    #[inline(always)]
    fn of(inp: &PointInput) -> Self {
        Kinematics {
            d: inp.d,
            spin: inp.spin,
            dt: inp.dt,
            rho_old: inp.rho_old,
            rho_new: inp.rho_new,
            q: inp.q,
        }
    }
}

/// The point update on deviator `s` (the state's own `s` is not touched);
/// the sound speed only if `SOUND_SPEED` (0 otherwise).
#[inline(always)]
fn update<T: StressForm, const SOUND_SPEED: bool>(
    pm: &PreparedMaterial,
    st: &mut PointState,
    s: &mut T,
    inp: &Kinematics<T>,
    cache: &mut PointCache,
) -> (PointOutcome, f64) {
    let rho0 = pm.rho0;
    let d_dev = inp.d.deviator();
    let s_old = *s;
    let mut d_eps_p = 0.0;
    let s_new = match &pm.strength {
        Strength::Hydrodynamic => T::zero(),
        Strength::Elastic => {
            let rot = s_old.rotate(&inp.spin, inp.dt);
            rot.add(&d_dev.scale(pm.two_shear * inp.dt))
        }
        Strength::JohnsonCook(jc) => {
            let rot = s_old.rotate(&inp.spin, inp.dt);
            let trial = rot.add(&d_dev.scale(pm.two_shear * inp.dt));
            if cache.temp != st.temp {
                cache.temp = st.temp;
                cache.thermal = jc.thermal_factor(st.temp);
            }
            if cache.eps_p != st.eps_p {
                cache.eps_p = st.eps_p;
                cache.hardening = jc.static_hardening(st.eps_p);
            }
            let q2 = 1.5 * trial.ddot(&trial);
            match return_scale(
                jc,
                pm.shear,
                q2,
                st.eps_p,
                cache.hardening,
                cache.thermal,
                inp.dt,
            ) {
                ReturnScale::Melted => {
                    st.yield_stress = 0.0;
                    T::zero()
                }
                ReturnScale::Elastic { yield_stress } => {
                    st.yield_stress = yield_stress;
                    trial
                }
                ReturnScale::Plastic {
                    scale,
                    d_eps_p: dp,
                    yield_stress,
                } => {
                    d_eps_p = dp;
                    st.yield_stress = yield_stress;
                    trial.scale(scale)
                }
            }
        }
    };
    // Energy per initial volume: work rates are per current volume, so scale by V/V0.
    let v_ratio_mid = rho0 / (0.5 * (inp.rho_old + inp.rho_new));
    let s_mid = s_old.add(&s_new).scale(0.5);
    let w_dev = inp.dt * s_mid.ddot(&d_dev) * v_ratio_mid;
    let dv = rho0 / inp.rho_new - rho0 / inp.rho_old;
    let eos = pm.eos.eval(inp.rho_new);
    let (f1, g1) = (eos.f, eos.g);
    // The denominator is known before the work terms: invert it off the
    // critical path.
    let inv_e = 1.0 / (1.0 + 0.5 * g1 * dv);
    let mut e1 = (st.e_int + w_dev - (0.5 * st.p + 0.5 * f1 + inp.q) * dv) * inv_e;
    let mut p1 = f1 + g1 * e1;
    if p1 < pm.pressure_cutoff {
        // Spalled: the stress that acts (and does work) is the cutoff, so the
        // energy update must use it too, or expansion creates energy.
        p1 = pm.pressure_cutoff;
        e1 = st.e_int + w_dev - (0.5 * st.p + 0.5 * p1 + inp.q) * dv;
    }
    st.e_int = e1;
    st.p = p1;
    *s = s_new;

    st.eps_p += d_eps_p;
    st.eps_dot_p = if d_eps_p > 0.0 && inp.dt > 0.0 {
        d_eps_p / inp.dt
    } else {
        0.0
    };
    let mut melted = false;
    if let Strength::JohnsonCook(jc) = &pm.strength {
        if d_eps_p > 0.0 {
            st.temp += plastic_heating(
                pm.taylor_quinney,
                st.yield_stress,
                d_eps_p,
                inp.rho_new,
                pm.specific_heat,
            );
        }
        // Melt removes strength only where temperature matters to it.
        if jc.thermal_softening && st.temp >= jc.t_melt {
            *s = T::zero();
            melted = true;
        }
        // Damage grows only with plastic flow (the increment is 0 otherwise).
        if d_eps_p > 0.0 {
            if let Some(dmg) = &pm.damage {
                let eta = triaxiality(st.p, (1.5 * s.ddot(s)).sqrt());
                let star = st.eps_dot_p / jc.eps_dot0;
                st.damage += dmg.increment(d_eps_p, eta, star, jc.homologous_temperature(st.temp));
            }
        }
    }
    let c = if SOUND_SPEED {
        // Material::wave_speed, written with the EOS evaluation above.
        let inv_rho = 1.0 / inp.rho_new;
        let k = pm
            .eos
            .tangent_bulk_inv(inp.rho_new, inv_rho, st.e_int, &eos)
            .max(pm.bulk_floor);
        ((k + pm.four_thirds_shear) * inv_rho).sqrt()
    } else {
        0.0
    };
    (
        PointOutcome {
            d_eps_p,
            failed: st.damage >= 1.0,
            melted,
        },
        c,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::library::MaterialLibrary;

    fn lib() -> MaterialLibrary {
        MaterialLibrary::load_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../cases/materials"))
            .unwrap()
    }

    /// Uniaxial strain to large compression: never NaN, stress monotone in strain.
    #[test]
    fn uniaxial_strain_is_monotone_and_finite() {
        let lib = lib();
        for name in [
            "paper.fe",
            "paper.al2024",
            "literature.ofhc_cu",
            "literature.steel_4340",
        ] {
            let mat = lib.get(name).unwrap();
            let mut st = PointState::new(300.0);
            let rate = 1e6;
            let dt = 1e-9;
            let mut rho = mat.density;
            let mut last_sxx = 0.0_f64;
            for _ in 0..400 {
                let rho_new = rho * (1.0 + rate * dt);
                let inp = PointInput {
                    d: [-rate, 0.0, 0.0, 0.0, 0.0, 0.0],
                    spin: [0.0; 3],
                    dt,
                    rho_old: rho,
                    rho_new,
                    q: 0.0,
                };
                update_point(mat, &mut st, &inp);
                rho = rho_new;
                let sxx = st.stress()[0];
                assert!(sxx.is_finite() && st.temp.is_finite() && st.e_int.is_finite());
                assert!(
                    sxx <= last_sxx + 1e-6 * last_sxx.abs(),
                    "{name}: σxx not monotone"
                );
                last_sxx = sxx;
            }
            println!(
                "{name}: σxx at 40% strain = {:.3} GPa, T = {:.1} K",
                last_sxx / 1e9,
                st.temp
            );
        }
    }

    /// Spall: past the cutoff, the energy change equals the work of the
    /// clipped pressure (expansion must not create energy).
    #[test]
    fn spalled_expansion_books_the_work_of_the_cutoff_pressure() {
        let lib = lib();
        let mat = lib
            .get("paper.fe")
            .unwrap()
            .clone()
            .with_strength(Strength::Hydrodynamic);
        let mut st = PointState::new(300.0);
        let (dt, rate) = (1e-9, 1e6);
        let mut rho = mat.density;
        let mut work = 0.0;
        for _ in 0..100 {
            let rho_new = rho / (1.0 + rate * dt);
            let p_old = st.p;
            update_point(
                &mat,
                &mut st,
                &PointInput {
                    d: [rate / 3.0, rate / 3.0, rate / 3.0, 0.0, 0.0, 0.0],
                    spin: [0.0; 3],
                    dt,
                    rho_old: rho,
                    rho_new,
                    q: 0.0,
                },
            );
            work -= 0.5 * (p_old + st.p) * (mat.density / rho_new - mat.density / rho);
            rho = rho_new;
        }
        let err = (st.e_int - work).abs() / work.abs();
        println!(
            "spall: p = {:.3e} (cutoff {:.3e}), E = {:.4e} vs work {:.4e} J/m3, rel err {err:.1e} (tol 1e-9)",
            st.p, mat.pressure_cutoff, st.e_int, work
        );
        assert_eq!(st.p, mat.pressure_cutoff);
        assert!(err < 1e-9);
    }

    /// The cached driver is bitwise the plain one, and its sound speed is
    /// `wave_speed` at the new state to rounding, over a load–unload–reload path
    /// that goes elastic, plastic, elastic again and heats the point.
    #[test]
    fn cached_update_is_bitwise_plain_update() {
        let lib = lib();
        let mut checked = 0;
        let mut worst_c = 0.0_f64;
        for name in ["paper.fe", "paper.al2024", "literature.ofhc_cu"] {
            for strength in [None, Some(Strength::Elastic), Some(Strength::Hydrodynamic)] {
                let mut mat = lib.get(name).unwrap().clone();
                if let Some(s) = strength {
                    mat = mat.with_strength(s);
                }
                let (mut a, mut b) = (PointState::new(500.0), PointState::new(500.0));
                let mut cache = PointCache::default();
                let (dt, mut rho) = (1e-10, mat.density);
                for k in 0..600 {
                    let r = match k / 100 {
                        0 | 1 => 2e7,
                        2 => -2e7,
                        3 => 1e3,
                        _ => 3e7,
                    };
                    let rho_new = rho * (1.0 + 0.3 * r * dt);
                    let inp = PointInput {
                        d: [-r, 0.4 * r, 0.3 * r, 0.2 * r, -0.1 * r, 0.05 * r],
                        spin: [0.1 * r, -0.2 * r, 0.05 * r],
                        dt,
                        rho_old: rho,
                        rho_new,
                        q: 1e6,
                    };
                    let oa = update_point(&mat, &mut a, &inp);
                    let (ob, c) = update_point_cached(&mat, &mut b, &inp, &mut cache);
                    assert_eq!(oa, ob);
                    assert_eq!(a, b, "{name} step {k}");
                    let cw = mat.wave_speed(rho_new, b.e_int);
                    worst_c = worst_c.max((c - cw).abs() / cw);
                    rho = rho_new;
                    checked += 1;
                }
            }
        }
        println!(
            "cached update_point: {checked} steps bitwise equal to update_point (tol 0); \
             sound speed vs wave_speed: worst rel diff {worst_c:.1e} (tol 1e-14)"
        );
        assert!(worst_c < 1e-14);
    }

    /// The axisymmetric entry point is bitwise the full-tensor update with
    /// zero zθ, θr shears and only W_rz, over a path that loads elastically,
    /// flows, unloads, heats to melt (Fe with softening) and spalls.
    #[test]
    fn axi_update_is_bitwise_full_update() {
        let lib = lib();
        let mut checked = 0;
        let mut plastic = 0;
        let mut melted = 0;
        for name in ["paper.fe", "paper.al2024", "literature.ofhc_cu"] {
            for strength in [None, Some(Strength::Elastic), Some(Strength::Hydrodynamic)] {
                let mut mat = lib.get(name).unwrap().clone().with_thermal_softening(true);
                if let Some(s) = strength {
                    mat = mat.with_strength(s);
                }
                let pm = PreparedMaterial::new(&mat);
                // Above melt: no strength, the melted branch.
                let hot = mat.melt_temperature().map_or(500.0, |t| t + 1.0);
                for t0 in [500.0, hot] {
                    let (mut a, mut b) = (PointState::new(t0), PointState::new(t0));
                    let (mut ca, mut cb) = (PointCache::default(), PointCache::default());
                    let (dt, mut rho) = (1e-10, mat.density);
                    for k in 0..900 {
                        let r = match k / 100 {
                            0 | 1 => 2e7,
                            2 => -2e7,
                            3 => 1e3,
                            4 | 5 => -6e7,
                            _ => 2e8,
                        };
                        let rho_new = rho * (1.0 + 0.3 * r * dt);
                        let d = [-r, 0.4 * r, 0.3 * r, 0.2 * r];
                        let w = 0.1 * r;
                        let (oa, c_a) = update_point_cached(
                            &mat,
                            &mut a,
                            &PointInput {
                                d: [d[0], d[1], d[2], d[3], 0.0, 0.0],
                                spin: [w, 0.0, 0.0],
                                dt,
                                rho_old: rho,
                                rho_new,
                                q: 1e6,
                            },
                            &mut ca,
                        );
                        let (ob, c_b) = update_point_axi(
                            &pm,
                            &mut b,
                            &AxiInput {
                                d,
                                w_rz: w,
                                dt,
                                rho_old: rho,
                                rho_new,
                                q: 1e6,
                            },
                            &mut cb,
                        );
                        assert_eq!(oa, ob, "{name} step {k}");
                        assert_eq!(
                            a.to_values().map(f64::to_bits),
                            b.to_values().map(f64::to_bits),
                            "{name} step {k}"
                        );
                        assert_eq!(c_a.to_bits(), c_b.to_bits());
                        plastic += (oa.d_eps_p > 0.0) as usize;
                        melted += oa.melted as usize;
                        rho = rho_new;
                        checked += 1;
                    }
                }
            }
        }
        println!(
            "axi update_point: {checked} steps ({plastic} plastic, {melted} melted) bitwise equal to the full update (tol 0)"
        );
        assert!(plastic > 100 && melted > 0);
    }

    /// The lane update, where it applies, is bitwise the lone-point update
    /// of each lane; lanes in compression and expansion, near spall, some
    /// plastic (the lane update then declines).
    #[test]
    fn elastic_lanes_are_bitwise_lone_updates() {
        let lib = lib();
        let (mut taken, mut declined) = (0, 0);
        for name in ["paper.fe", "paper.al2024", "literature.ofhc_cu"] {
            let mat = lib.get(name).unwrap();
            let pm = PreparedMaterial::new(mat);
            let mut pts = [PointState::new(300.0); 4];
            let mut caches = [PointCache::default(); 4];
            let dt = 1e-10;
            let mut rho = [mat.density; 4];
            for k in 0..400 {
                let r: [f64; 4] = std::array::from_fn(|l| {
                    let base = [3e5, -2e5, 5e4, -8e5][l] * (1.0 + 0.1 * (k % 7) as f64);
                    if (k / 50) % 2 == 0 {
                        base
                    } else {
                        -base * 1.7
                    }
                });
                let rho_new: [f64; 4] = std::array::from_fn(|l| rho[l] * (1.0 + 0.3 * r[l] * dt));
                let inp = AxiLanes {
                    d: [
                        std::array::from_fn(|l| -r[l]),
                        std::array::from_fn(|l| 0.4 * r[l]),
                        std::array::from_fn(|l| 0.3 * r[l]),
                        std::array::from_fn(|l| 0.2 * r[l]),
                    ],
                    w_rz: std::array::from_fn(|l| 0.1 * r[l]),
                    dt,
                    rho_old: rho,
                    rho_new,
                    q: std::array::from_fn(|l| if r[l] > 0.0 { 1e6 } else { 0.0 }),
                };
                let mut lone = pts;
                let mut lone_cache = caches;
                let mut c_lone = [0.0; 4];
                for l in 0..4 {
                    c_lone[l] = update_point_axi(
                        &pm,
                        &mut lone[l],
                        &AxiInput {
                            d: [inp.d[0][l], inp.d[1][l], inp.d[2][l], inp.d[3][l]],
                            w_rz: inp.w_rz[l],
                            dt,
                            rho_old: rho[l],
                            rho_new: rho_new[l],
                            q: inp.q[l],
                        },
                        &mut lone_cache[l],
                    )
                    .1;
                }
                let mut lanes = pts;
                match update_axi_elastic_lanes(&pm, &mut lanes, &caches, &inp) {
                    Some(c) => {
                        taken += 1;
                        for l in 0..4 {
                            assert_eq!(
                                lanes[l].to_values().map(f64::to_bits),
                                lone[l].to_values().map(f64::to_bits),
                                "{name} step {k} lane {l}"
                            );
                            assert_eq!(c[l].to_bits(), c_lone[l].to_bits());
                        }
                        assert_eq!(lone_cache, caches, "a taken lane update keeps the caches");
                    }
                    None => {
                        declined += 1;
                        assert_eq!(lanes, pts, "a declined lane update changes nothing");
                    }
                }
                pts = lone;
                caches = lone_cache;
                rho = rho_new;
            }
        }
        println!(
            "elastic lanes: {taken} blocks bitwise equal to lone updates (tol 0), {declined} declined"
        );
        assert!(taken > 100 && declined > 10);
    }

    /// Energy: a closed elastic cycle returns to zero internal energy.
    #[test]
    fn elastic_cycle_conserves_energy() {
        let lib = lib();
        let mat = lib.get("literature.ofhc_cu").unwrap();
        let mut st = PointState::new(300.0);
        let dt = 1e-9;
        let mut rho = mat.density;
        let rate = 1e3; // small strain: stays elastic
        for k in 0..200 {
            let r = if k < 100 { rate } else { -rate };
            let rho_new = rho * (1.0 + r * dt);
            let inp = PointInput {
                d: [-r, 0.0, 0.0, 0.0, 0.0, 0.0],
                spin: [0.0; 3],
                dt,
                rho_old: rho,
                rho_new,
                q: 0.0,
            };
            update_point(mat, &mut st, &inp);
            rho = rho_new;
        }
        let e_peak = 0.5 * mat.elastic.p_wave_modulus() * (1e-4_f64).powi(2);
        println!(
            "elastic cycle: residual E = {:.3e} J/m3 vs peak {:.3e}",
            st.e_int, e_peak
        );
        assert!(st.e_int.abs() < 1e-3 * e_peak);
    }
}
