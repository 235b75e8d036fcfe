//! Checkpoint and restart of the hex model. Stored: everything the step
//! reads that is not a function of the rest (positions, velocities, masses,
//! element states and forces, the clock and the energy account, and the
//! contact data fixed at its last rebuilds and its pairs' penetration
//! offsets, the element mask and what was
//! retired, the conduction clock). Rebuilt: live counts, the live total, contact surfaces and
//! candidate lists, scratch buffers.

use super::{HexModel, MASK_PASSIVE, MASK_RETIRED, MASK_RETIRED_FAILED};
use crate::hex::contact::ContactState;
use crate::hex::element::Status;
use crate::model::{EnergyAccount, StateBlob};
use materials::PointState;

/// Floats per element: deviator (6), p, εp, ε̇p, T, D, E, σy, V, c, q, dt,
/// hourglass work.
const ELEM_LEN: usize = 18;
const SCALARS: usize = 15;

fn status_code(s: Status) -> u64 {
    match s {
        Status::Ok => 0,
        Status::Failed => 1,
        Status::Inverted => 2,
        Status::NonFinite => 3,
        Status::Eroded => 4,
    }
}

fn status_from(c: u64) -> Result<Status, String> {
    Ok(match c {
        0 => Status::Ok,
        1 => Status::Failed,
        2 => Status::Inverted,
        3 => Status::NonFinite,
        4 => Status::Eroded,
        _ => return Err(format!("checkpoint element status {c} is not 0..=4")),
    })
}

fn flat3(v: &[[f64; 3]]) -> Vec<f64> {
    v.iter().flatten().copied().collect()
}

fn unflat3(v: &[f64]) -> Vec<[f64; 3]> {
    v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

/// A named array of any length (contact face lists vary with erosion).
fn f64_any<'a>(b: &'a StateBlob, name: &str) -> Result<&'a [f64], String> {
    b.f64s
        .iter()
        .find(|(n, _)| n == name)
        .map(|(_, v)| v.as_slice())
        .ok_or(format!("checkpoint has no '{name}'"))
}

fn u64_any<'a>(b: &'a StateBlob, name: &str) -> Result<&'a [u64], String> {
    b.u64s
        .iter()
        .find(|(n, _)| n == name)
        .map(|(_, v)| v.as_slice())
        .ok_or(format!("checkpoint has no '{name}'"))
}

impl HexModel {
    pub(super) fn save_blob(&self) -> StateBlob {
        let mut b = StateBlob::default();
        b.put_f64("hex.x", flat3(&self.x));
        b.put_f64("hex.v", flat3(&self.v));
        b.put_f64("hex.mass", self.mass.clone());
        b.put_u64(
            "hex.node_contact",
            self.node_contact.iter().map(|&c| c as u64).collect(),
        );
        let mut el = Vec::with_capacity(ELEM_LEN * self.elems.len());
        for s in &self.elems {
            el.extend_from_slice(&s.pt.to_values());
            el.extend_from_slice(&[s.vol, s.c, s.q, s.dt, s.hg_work]);
        }
        b.put_f64("hex.elements", el);
        b.put_u64(
            "hex.status",
            self.elems.iter().map(|s| status_code(s.status)).collect(),
        );
        b.put_f64(
            "hex.forces",
            self.forces
                .iter()
                .flat_map(|f| f.iter().flatten())
                .copied()
                .collect(),
        );
        let a = &self.energy;
        b.put_f64(
            "hex.scalars",
            vec![
                self.time,
                self.dt_next,
                self.dt_prev,
                self.dt0,
                self.eroded_mass,
                self.internal_full,
                self.hourglass_full,
                a.kinetic,
                a.internal,
                a.hourglass,
                a.contact,
                a.eroded,
                a.boundary,
                a.external_work,
                a.initial,
            ],
        );
        b.put_u64("hex.counters", vec![self.steps, self.dt_elem as u64]);
        b.put_u64("hex.mask", self.mask.iter().map(|&m| m as u64).collect());
        b.put_f64(
            "hex.retired",
            vec![self.retired as f64, self.retired_energy],
        );
        if let Some(c) = &self.conduction {
            let (since, elapsed) = c.clock();
            b.put_u64("hex.conduction_steps", vec![since as u64]);
            b.put_f64("hex.conduction_time", vec![elapsed]);
        }
        if self.contact.is_active() {
            let c = self.contact.save();
            b.put_u64("hex.contact.face_nodes", c.face_nodes);
            b.put_f64("hex.contact.face_data", c.face_data);
            b.put_f64("hex.contact.x_cand", flat3(&c.x_cand));
            b.put_f64("hex.contact.travel", vec![c.travel]);
            b.put_u64("hex.contact.rebuilds", vec![c.rebuilds]);
            b.put_u64("hex.contact.track_ids", c.track_ids);
            b.put_f64("hex.contact.track_offsets", c.track_offsets);
            b.put_u64("hex.contact.fresh_faces", c.fresh_faces);
            b.put_u64("hex.contact.fresh_nodes", c.fresh_nodes);
            b.put_f64("hex.contact.ignore", c.ignore_data.to_vec());
            b.put_u64("hex.contact.initial_pairs", vec![c.initial_pairs]);
        }
        b
    }

    /// Restore into a model built from the same case. On error the model
    /// is unchanged only up to the first failing array; rebuild it then.
    pub(super) fn restore_blob(&mut self, b: &StateBlob) -> Result<(), String> {
        let (nn, ne) = (self.x.len(), self.conn.len());
        let x = unflat3(b.f64("hex.x", 3 * nn)?);
        let v = unflat3(b.f64("hex.v", 3 * nn)?);
        let mass = b.f64("hex.mass", nn)?.to_vec();
        let node_contact: Vec<bool> = b
            .u64("hex.node_contact", nn)?
            .iter()
            .map(|&c| c != 0)
            .collect();
        let el = b.f64("hex.elements", ELEM_LEN * ne)?;
        let status = b.u64("hex.status", ne)?;
        let forces = b.f64("hex.forces", 24 * ne)?;
        let sc = b.f64("hex.scalars", SCALARS)?;
        let counters = b.u64("hex.counters", 2)?;
        if counters[1] as usize >= ne.max(1) {
            return Err(format!(
                "checkpoint dt element {} but the model has {ne} elements",
                counters[1]
            ));
        }
        // The mask (absent from checkpoints written before it existed: the
        // mask the model was built with stands, with nothing retired).
        let mask: Option<Vec<u8>> = match b.u64s.iter().any(|(n, _)| n == "hex.mask") {
            false => None,
            true => {
                let m = b.u64("hex.mask", ne)?;
                let all = (MASK_PASSIVE | MASK_RETIRED | MASK_RETIRED_FAILED) as u64;
                if let Some(&c) = m.iter().find(|&&c| c & !all != 0) {
                    return Err(format!("checkpoint element mask {c} is not 0..={all}"));
                }
                Some(m.iter().map(|&c| c as u8).collect())
            }
        };
        let retired = match &mask {
            None => (0, 0.0),
            Some(m) => {
                let r = b.f64("hex.retired", 2)?;
                let n = m.iter().filter(|&&c| c & MASK_RETIRED != 0).count();
                if r[0] != n as f64 {
                    return Err(format!(
                        "checkpoint counts {} retired elements but its mask {n}",
                        r[0]
                    ));
                }
                (n, r[1])
            }
        };
        let mut elems = self.elems.clone();
        for ((s, c), &code) in elems.iter_mut().zip(el.chunks_exact(ELEM_LEN)).zip(status) {
            s.pt = PointState::from_values(c);
            s.vol = c[13];
            s.c = c[14];
            s.q = c[15];
            s.dt = c[16];
            s.hg_work = c[17];
            s.status = status_from(code)?;
            s.cache = Default::default();
        }
        let contact = if self.contact.is_active() {
            // The initial-penetration state (absent from checkpoints written
            // before it existed: no pair carries an offset).
            let ignore = match b.f64s.iter().any(|(n, _)| n == "hex.contact.ignore") {
                false => None,
                true => Some((
                    u64_any(b, "hex.contact.track_ids")?.to_vec(),
                    f64_any(b, "hex.contact.track_offsets")?.to_vec(),
                    u64_any(b, "hex.contact.fresh_faces")?.to_vec(),
                    u64_any(b, "hex.contact.fresh_nodes")?.to_vec(),
                    b.f64("hex.contact.ignore", 2)?,
                    b.u64("hex.contact.initial_pairs", 1)?[0],
                )),
            };
            let mut st = ContactState {
                face_nodes: u64_any(b, "hex.contact.face_nodes")?.to_vec(),
                face_data: f64_any(b, "hex.contact.face_data")?.to_vec(),
                x_cand: unflat3(f64_any(b, "hex.contact.x_cand")?),
                travel: b.f64("hex.contact.travel", 1)?[0],
                rebuilds: b.u64("hex.contact.rebuilds", 1)?[0],
                ..Default::default()
            };
            if let Some((ids, offsets, faces, nodes, data, count)) = ignore {
                st.track_ids = ids;
                st.track_offsets = offsets;
                st.fresh_faces = faces;
                st.fresh_nodes = nodes;
                st.ignore_data = [data[0], data[1]];
                st.initial_pairs = count;
            }
            Some(st)
        } else {
            None
        };
        let conduction_clock = match self.conduction {
            Some(_) => Some((
                b.u64("hex.conduction_steps", 1)?[0] as u32,
                b.f64("hex.conduction_time", 1)?[0],
            )),
            None => None,
        };
        // Everything read and checked: commit.
        self.x = x;
        self.v = v;
        self.mass = mass;
        self.refresh_inv_mass();
        self.node_contact = node_contact;
        self.elems = elems;
        for (f, c) in self.forces.iter_mut().zip(forces.chunks_exact(24)) {
            for i in 0..8 {
                f[i] = [c[3 * i], c[3 * i + 1], c[3 * i + 2]];
            }
        }
        self.time = sc[0];
        self.dt_next = sc[1];
        self.dt_prev = sc[2];
        self.dt0 = sc[3];
        self.eroded_mass = sc[4];
        self.internal_full = sc[5];
        self.hourglass_full = sc[6];
        self.energy = EnergyAccount {
            kinetic: sc[7],
            internal: sc[8],
            hourglass: sc[9],
            contact: sc[10],
            eroded: sc[11],
            boundary: sc[12],
            external_work: sc[13],
            initial: sc[14],
        };
        self.steps = counters[0];
        self.dt_elem = counters[1] as usize;
        match mask {
            Some(m) => self.mask = m,
            None => self.mask.iter_mut().for_each(|m| *m &= MASK_PASSIVE),
        }
        (self.retired, self.retired_energy) = retired;
        if let (Some(c), Some((since, elapsed))) = (self.conduction.as_mut(), conduction_clock) {
            c.set_clock(since, elapsed);
        }
        // Derived: live counts and the live total from the element status.
        self.live_count.iter_mut().for_each(|c| *c = 0);
        self.live = 0;
        for (e, s) in self.elems.iter().enumerate() {
            if s.status != Status::Eroded {
                self.live += 1;
                for &n in &self.conn[e] {
                    self.live_count[n as usize] += 1;
                }
            }
        }
        // Scratch: the next step overwrites these, but start clean.
        self.x_next.copy_from_slice(&self.x);
        self.v_next.copy_from_slice(&self.v);
        self.elems_next.copy_from_slice(&self.elems);
        self.forces_next.copy_from_slice(&self.forces);
        self.f_ext.iter_mut().for_each(|f| *f = [0.0; 3]);
        self.contact_clear_all = true;
        self.contact_surfaces(contact.as_ref())
    }
}
