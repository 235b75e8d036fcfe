//! One stepping contract for the CLI over both scales: FE models
//! (`micro::FeModel`) and SPH models (`nano::SphModel`).

use micro::{EnergyAccount, FeModel, Fields, StateBlob};
use nano::ParticleFields;

/// A snapshot for output and metrics.
pub enum Snapshot {
    Fe(Fields),
    Sph(ParticleFields),
}

impl Snapshot {
    pub fn time(&self) -> f64 {
        match self {
            Snapshot::Fe(f) => f.time,
            Snapshot::Sph(p) => p.time,
        }
    }

    pub fn step(&self) -> u64 {
        match self {
            Snapshot::Fe(f) => f.step,
            Snapshot::Sph(p) => p.step,
        }
    }

    pub fn fe(&self) -> Option<&Fields> {
        match self {
            Snapshot::Fe(f) => Some(f),
            Snapshot::Sph(_) => None,
        }
    }
}

/// Work per second of simulated time of a [`Simulation`], for the run-time
/// estimate: FE element-steps and SPH particle-steps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorkRate {
    pub element_steps: f64,
    pub particle_steps: f64,
}

pub trait Simulation: Send {
    fn time(&self) -> f64;
    fn steps(&self) -> u64;
    fn stable_dt(&self) -> f64;
    /// One step; on error the state stays at the last good step.
    fn step(&mut self) -> Result<(), String>;
    /// The energy account. For SPH the `hourglass` slot holds the work of the
    /// artificial stress, the analogous numerical stabilisation term.
    fn energy(&self) -> EnergyAccount;
    /// Live elements or particles.
    fn live(&self) -> usize;
    fn snapshot(&self) -> Snapshot;
    fn save_state(&self) -> Result<StateBlob, String>;
    fn restore_state(&mut self, s: &StateBlob) -> Result<(), String>;
    /// "element" or "particle", for cost figures.
    fn unit(&self) -> &'static str;
    /// Mean neighbour count (SPH); 0 for FE.
    fn neighbours_mean(&self) -> f64 {
        0.0
    }
    /// The FE elements and SPH particles the model holds now (the memory
    /// estimate): `live` of the `unit` unless the model holds both.
    fn zones(&self) -> (usize, usize) {
        match self.unit() {
            "particle" => (0, self.live()),
            _ => (self.live(), 0),
        }
    }
    /// The FE substrate beside an SPH snapshot (state 2 on the FE block),
    /// written with each frame of fields.h5.
    fn substrate_fields(&self) -> Option<Fields> {
        None
    }
    /// The element- and particle-steps a second of simulated time costs
    /// at the stable step: `live` of the `unit` per step unless the model
    /// sub-cycles.
    fn work_rate(&self) -> WorkRate {
        let n = self.live() as f64 / self.stable_dt();
        match self.unit() {
            "particle" => WorkRate {
                element_steps: 0.0,
                particle_steps: n,
            },
            _ => WorkRate {
                element_steps: n,
                particle_steps: 0.0,
            },
        }
    }
    /// The run's output folder, before the first step of a fresh run
    /// (`resumed` false) or after a restore (true): models that write
    /// output of their own as they go (the coupled handshake recording).
    fn attach_output(&mut self, _out: &std::path::Path, _resumed: bool) -> Result<(), String> {
        Ok(())
    }
    /// After the loop, with the run's status: finish that output; returns
    /// metrics to add to summary.json.
    fn finish_output(
        &mut self,
        _out: &std::path::Path,
        _status: &str,
    ) -> Result<std::collections::BTreeMap<String, f64>, String> {
        Ok(Default::default())
    }
}

/// Wrap an FE model as a [`Simulation`].
pub fn fe<M: FeModel + 'static>(m: M) -> Box<dyn Simulation> {
    Box::new(Box::new(m) as Box<dyn FeModel>)
}

impl Simulation for Box<dyn FeModel> {
    fn time(&self) -> f64 {
        self.as_ref().time()
    }
    fn steps(&self) -> u64 {
        self.as_ref().steps()
    }
    fn stable_dt(&self) -> f64 {
        self.as_ref().stable_dt()
    }
    fn step(&mut self) -> Result<(), String> {
        self.as_mut().step().map_err(|e| e.to_string())
    }
    fn energy(&self) -> EnergyAccount {
        self.as_ref().energy()
    }
    fn live(&self) -> usize {
        self.as_ref().live_elements()
    }
    fn snapshot(&self) -> Snapshot {
        Snapshot::Fe(self.as_ref().fields())
    }
    fn save_state(&self) -> Result<StateBlob, String> {
        self.as_ref().save_state()
    }
    fn restore_state(&mut self, s: &StateBlob) -> Result<(), String> {
        self.as_mut().restore_state(s)
    }
    fn unit(&self) -> &'static str {
        "element"
    }
}

/// An SPH model as a [`Simulation`].
pub struct Sph(pub nano::SphModel);

impl Simulation for Sph {
    fn time(&self) -> f64 {
        self.0.time()
    }
    fn steps(&self) -> u64 {
        self.0.steps()
    }
    fn stable_dt(&self) -> f64 {
        self.0.stable_dt()
    }
    fn step(&mut self) -> Result<(), String> {
        self.0.step().map_err(|e| e.to_string())
    }
    fn energy(&self) -> EnergyAccount {
        let e = self.0.energy();
        EnergyAccount {
            kinetic: e.kinetic,
            internal: e.internal,
            hourglass: e.artificial,
            contact: e.contact,
            boundary: e.boundary,
            eroded: e.eroded,
            initial: e.initial,
            ..Default::default()
        }
    }
    fn live(&self) -> usize {
        self.0.live()
    }
    fn snapshot(&self) -> Snapshot {
        Snapshot::Sph(self.0.fields())
    }
    fn save_state(&self) -> Result<StateBlob, String> {
        let s = self.0.save_state();
        Ok(StateBlob {
            f64s: s.f64s,
            u64s: s.u64s,
        })
    }
    fn restore_state(&mut self, s: &StateBlob) -> Result<(), String> {
        self.0.restore_state(&nano::SphState {
            f64s: s.f64s.clone(),
            u64s: s.u64s.clone(),
        })
    }
    fn unit(&self) -> &'static str {
        "particle"
    }
    fn neighbours_mean(&self) -> f64 {
        self.0.neighbours_mean()
    }
}
