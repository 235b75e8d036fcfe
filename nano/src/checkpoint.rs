//! Checkpoint and restart of an [`SphModel`].
//!
//! A checkpoint holds every piece of committed state bit for bit: positions,
//! velocities, accelerations, XSPH velocities, density, smoothing length,
//! the constitutive state, the active flags, the clock and the energy
//! account. Derived state — neighbour lists and cell grid, sound speeds,
//! σ/ρ², the artificial stress — is rebuilt on restore, never stored. Since
//! every pair sum runs over neighbours in ascending index order and skips
//! pairs outside the support, the rebuilt lists give the same sums as the
//! lists of the uninterrupted run, so the restored run continues bitwise
//! identically. Constant data (masses, materials, surfaces) comes from the
//! scene the model is rebuilt from; the insertion ids and masses are stored
//! to check that it is the same scene.

use crate::model::SphModel;
use materials::PointState;

/// Named arrays of solver state (the same shape as `micro::StateBlob`, so
/// the CLI can move the vectors across without copying).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SphState {
    pub f64s: Vec<(String, Vec<f64>)>,
    pub u64s: Vec<(String, Vec<u64>)>,
}

/// Values stored per particle for the constitutive state.
const POINT_LEN: usize = materials::point::POINT_VALUES;
/// Scalars: time, dt_next, dt0, e_contact, e_boundary, e_artificial,
/// e_viscous, e_initial, e_eroded.
const SCALARS: usize = 9;

fn get<'a, T>(v: &'a [(String, Vec<T>)], name: &str, len: usize) -> Result<&'a [T], String> {
    let a = v
        .iter()
        .find(|(n, _)| n == name)
        .map(|(_, a)| a)
        .ok_or(format!("checkpoint has no '{name}'"))?;
    if a.len() != len {
        return Err(format!(
            "checkpoint '{name}' has {} values, the model needs {len}",
            a.len()
        ));
    }
    Ok(a)
}

impl SphState {
    pub fn put_f64(&mut self, name: &str, v: Vec<f64>) {
        self.f64s.push((name.to_string(), v));
    }

    pub fn put_u64(&mut self, name: &str, v: Vec<u64>) {
        self.u64s.push((name.to_string(), v));
    }

    /// The named float array, checked for its expected length.
    pub fn f64(&self, name: &str, len: usize) -> Result<&[f64], String> {
        get(&self.f64s, name, len)
    }

    pub fn u64(&self, name: &str, len: usize) -> Result<&[u64], String> {
        get(&self.u64s, name, len)
    }
}

fn flat3(v: &[[f64; 3]]) -> Vec<f64> {
    v.iter().flatten().copied().collect()
}

fn unflat3(v: &[f64], out: &mut [[f64; 3]]) {
    for (o, c) in out.iter_mut().zip(v.chunks_exact(3)) {
        *o = [c[0], c[1], c[2]];
    }
}

impl SphModel {
    /// Every piece of committed state, bitwise (see the module doc).
    pub fn save_state(&self) -> SphState {
        let mut b = SphState::default();
        b.put_f64("sph.x", flat3(&self.x));
        b.put_f64("sph.v", flat3(&self.v));
        b.put_f64("sph.a", flat3(&self.a));
        // Without XSPH the corrections are zeros (the format is kept).
        if self.xsph.is_empty() {
            b.put_f64("sph.xsph", vec![0.0; 3 * self.len()]);
        } else {
            b.put_f64("sph.xsph", flat3(&self.xsph));
        }
        b.put_f64("sph.rho", self.rho.clone());
        b.put_f64("sph.h", self.h.clone());
        b.put_f64("sph.mass", self.mass.clone());
        let mut pts = Vec::with_capacity(POINT_LEN * self.len());
        for p in &self.state {
            pts.extend_from_slice(&p.to_values());
        }
        b.put_f64("sph.point", pts);
        b.put_f64(
            "sph.scalars",
            vec![
                self.time,
                self.dt_next,
                self.dt0,
                self.e_contact,
                self.e_boundary,
                self.e_artificial,
                self.e_viscous,
                self.e_initial,
                self.e_eroded,
            ],
        );
        b.put_u64("sph.steps", vec![self.steps, self.dt_at as u64]);
        b.put_u64("sph.id", self.id.iter().map(|&i| i as u64).collect());
        b.put_u64(
            "sph.active",
            self.active.iter().map(|&a| a as u64).collect(),
        );
        b
    }

    /// Restore state saved by [`save_state`](Self::save_state) into a model
    /// built from the same scene; rebuilds the derived state. On error the
    /// model is unchanged.
    pub fn restore_state(&mut self, b: &SphState) -> Result<(), String> {
        let n = self.len();
        let id = b.u64("sph.id", n)?;
        if id.iter().zip(&self.id).any(|(&a, &b)| a != b as u64) {
            return Err(
                "checkpoint particle ids differ from the scene's (a different case?)".into(),
            );
        }
        let mass = b.f64("sph.mass", n)?;
        if mass
            .iter()
            .zip(&self.mass)
            .any(|(a, b)| a.to_bits() != b.to_bits())
        {
            return Err(
                "checkpoint particle masses differ from the scene's (a different case?)".into(),
            );
        }
        let x = b.f64("sph.x", 3 * n)?;
        let v = b.f64("sph.v", 3 * n)?;
        let a = b.f64("sph.a", 3 * n)?;
        let xs = b.f64("sph.xsph", 3 * n)?;
        let rho = b.f64("sph.rho", n)?;
        let h = b.f64("sph.h", n)?;
        let pts = b.f64("sph.point", POINT_LEN * n)?;
        let sc = b.f64("sph.scalars", SCALARS)?;
        let steps = b.u64("sph.steps", 2)?;
        let active = b.u64("sph.active", n)?;
        if let Some(i) = (0..n).find(|&i| {
            !(x[3 * i..3 * i + 3].iter().all(|c| c.is_finite())
                && rho[i].is_finite()
                && rho[i] > 0.0
                && h[i].is_finite()
                && h[i] > 0.0)
        }) {
            return Err(format!(
                "checkpoint particle {} has a non-finite or non-positive position, density or smoothing length",
                self.id[i]
            ));
        }
        unflat3(x, &mut self.x);
        unflat3(v, &mut self.v);
        unflat3(a, &mut self.a);
        unflat3(xs, &mut self.xsph);
        self.rho.copy_from_slice(rho);
        self.h.copy_from_slice(h);
        for (s, c) in self.state.iter_mut().zip(pts.chunks_exact(POINT_LEN)) {
            *s = PointState::from_values(c);
        }
        for (s, &f) in self.active.iter_mut().zip(active) {
            *s = f != 0;
        }
        self.time = sc[0];
        self.dt_next = sc[1];
        self.dt0 = sc[2];
        self.e_contact = sc[3];
        self.e_boundary = sc[4];
        self.e_artificial = sc[5];
        self.e_viscous = sc[6];
        self.e_initial = sc[7];
        self.e_eroded = sc[8];
        self.steps = steps[0];
        self.dt_at = steps[1] as usize;
        // Derived state: fresh neighbour lists and cell grid at the restored
        // positions, then c, σ/ρ², R from the restored state.
        self.rebuild_derived();
        Ok(())
    }
}
