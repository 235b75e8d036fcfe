//! Contact between SPH particles of different primaries, and against walls.
//!
//! Inside a primary the particles interact through the SPH continuum. Between
//! primaries there is no SPH stress coupling; instead each pair of particles
//! closer than the sum of their contact radii feels a normal force
//!
//! ```text
//!   δ  = a_i + a_j − r                     overlap
//!   R* = a_i a_j / (a_i + a_j)            effective radius
//!   E* = 1 / ((1 − ν_i²)/E_i + (1 − ν_j²)/E_j)
//!   m* = m_i m_j / (m_i + m_j)
//!   k  = 4/3 E*,  a = √(R* δ)              contact radius
//!   F_el   = k a δ                          Hertz
//!   F_damp = −η √(m* k a) v_n,  η = −√(3/2)·2√(5/6)·ln e / √(π² + ln² e)
//!   F_coh  = 4 π γ R*                       DMT pull-off (γ surface energy, J/m²)
//!   F      = F_el + F_damp − F_coh          along n = (x_i − x_j)/r
//! ```
//!
//! with v_n = (v_i − v_j)·n (negative when approaching). Friction is zero (the
//! seed assumes a lubricous interface).
//!
//! In the one-particle-per-primary limit (a_i = primary radius) and with
//! γ = 0 this is exactly LAMMPS
//! `pair_style granular` / `pair_coeff * * hertz/material E e ν damping coeff_restitution tangential linear_nohistory 0 0`
//! (LAMMPS `gran_sub_mod_normal.cpp` k = 4/3·Emix; `gran_sub_mod_damping.cpp`
//! coeff_restitution prefactor η √(m* F_n/δ) with F_n/δ = k a). With γ > 0
//! the elastic and cohesive terms equal LAMMPS `dmt E η ν γ` (F = k a δ − 4πγR*);
//! LAMMPS refuses coeff_restitution damping with cohesion, so for that
//! comparison use γ = 0, or note that here the damping uses the elastic part
//! k a only. For γ = 0 the realised head-on restitution equals the input e
//! (the `granular` test integrates the contact ODE: agreement better than 1e-4).

use std::f64::consts::PI;

/// Normal contact law with its derived damping prefactor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactLaw {
    /// Input restitution coefficient e (LAMMPS `damping coeff_restitution`).
    pub restitution: f64,
    /// Surface energy γ, J/m² (DMT cohesion 4πγR*).
    pub surface_energy: f64,
    /// Dimensionless damping prefactor η.
    pub damp: f64,
}

/// Result of one contact evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NormalForce {
    /// Force along n, N (positive pushes the bodies apart).
    pub force: f64,
    /// Tangent stiffness dF_el/dδ, N/m (for the time step).
    pub stiffness: f64,
}

impl ContactLaw {
    pub fn new(restitution: f64, surface_energy: f64) -> Self {
        let e = restitution.clamp(1e-12, 1.0);
        let damp = if e >= 1.0 {
            0.0
        } else {
            let l = e.ln();
            -(1.5_f64).sqrt() * 2.0 * (5.0_f64 / 6.0).sqrt() * l / (PI * PI + l * l).sqrt()
        };
        ContactLaw {
            restitution,
            surface_energy,
            damp,
        }
    }

    /// The damping coefficient c of the contact at overlap δ: the damping
    /// force is −c v_n, and the power it takes out c v_n² ≥ 0.
    #[inline]
    pub fn damping(&self, delta: f64, r_eff: f64, e_eff: f64, m_eff: f64) -> f64 {
        let ka = 4.0 / 3.0 * e_eff * (r_eff * delta).sqrt();
        self.damp * (m_eff * ka).sqrt()
    }

    /// Normal force for overlap δ > 0; symmetric in the two bodies.
    #[inline]
    pub fn normal(&self, delta: f64, r_eff: f64, e_eff: f64, m_eff: f64, vn: f64) -> NormalForce {
        let k = 4.0 / 3.0 * e_eff;
        let a = (r_eff * delta).sqrt();
        let ka = k * a;
        let f_el = ka * delta;
        let f_damp = -self.damp * (m_eff * ka).sqrt() * vn;
        let f_coh = 4.0 * PI * self.surface_energy * r_eff;
        NormalForce {
            force: f_el + f_damp - f_coh,
            stiffness: 1.5 * ka,
        }
    }
}

/// `(1 − ν²)/E`, the per-body compliance entering E*.
pub fn compliance(youngs: f64, poisson: f64) -> f64 {
    (1.0 - poisson * poisson) / youngs
}

/// A contact particle as a surface sees it.
#[derive(Debug, Clone, Copy)]
pub struct Probe {
    pub x: [f64; 3],
    pub v: [f64; 3],
    pub radius: f64,
    pub mass: f64,
    /// (1 − ν²)/E of the particle's material.
    pub compliance: f64,
}

/// Something particles can hit: a plane now, FE surface segments later.
pub trait ContactSurface: Send + Sync + std::fmt::Debug {
    /// Force on the particle (N, vector) and the contact stiffness, if touching.
    fn contact(&self, law: &ContactLaw, p: &Probe) -> Option<([f64; 3], f64)>;
}

/// A fixed plane `(x − point)·normal ≥ 0` on the particle side, elastic
/// (Hertz with the wall's E, ν; use a large E for a rigid wall).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wall {
    pub point: [f64; 3],
    /// Unit normal pointing towards the particles.
    pub normal: [f64; 3],
    pub youngs: f64,
    pub poisson: f64,
    /// Restitution of this wall's contacts; `None` uses the model's.
    /// A continuum body on a rigid frictionless wall wants `Some(1.0)`.
    pub restitution: Option<f64>,
}

impl Wall {
    /// Plane z = z0 with particles above it.
    pub fn floor(z0: f64, youngs: f64, poisson: f64) -> Self {
        Wall {
            point: [0.0, 0.0, z0],
            normal: [0.0, 0.0, 1.0],
            youngs,
            poisson,
            restitution: None,
        }
    }

    pub fn with_restitution(mut self, e: f64) -> Self {
        self.restitution = Some(e);
        self
    }
}

impl ContactSurface for Wall {
    fn contact(&self, law: &ContactLaw, p: &Probe) -> Option<([f64; 3], f64)> {
        let n = self.normal;
        let gap = (p.x[0] - self.point[0]) * n[0]
            + (p.x[1] - self.point[1]) * n[1]
            + (p.x[2] - self.point[2]) * n[2];
        let delta = p.radius - gap;
        if delta <= 0.0 {
            return None;
        }
        let e_eff = 1.0 / (p.compliance + compliance(self.youngs, self.poisson));
        let vn = p.v[0] * n[0] + p.v[1] * n[1] + p.v[2] * n[2];
        let own;
        let law = match self.restitution {
            Some(e) => {
                own = ContactLaw::new(e, law.surface_energy);
                &own
            }
            None => law,
        };
        let f = law.normal(delta, p.radius, e_eff, p.mass, vn);
        Some((
            [f.force * n[0], f.force * n[1], f.force * n[2]],
            f.stiffness,
        ))
    }
}
