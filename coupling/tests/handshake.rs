//! Verification of the handshake coupling with the 1D reference
//! participants (FE bar parent, particle chain child).

use coupling::bar::{BarSpec, FeBar, ParticleChain};
use coupling::{replay_child, Blend, Child, Coupler, HandshakeMap, Parent, Participant, Stencil};

const E: f64 = 200e9;
const RHO: f64 = 7870.0;
const A: f64 = 1e-12;
const H_FE: f64 = 0.1e-6;
/// Particles per FE element.
const R: usize = 4;

/// A verification case file; its fixed geometry must match this file's constants.
fn case(name: &str) -> toml::Table {
    let p = format!(
        "{}/../cases/verification/{name}.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let t: toml::Table = std::fs::read_to_string(&p).unwrap().parse().unwrap();
    assert_eq!(t["element_size"].as_str(), Some("0.1 um"), "{p}");
    assert_eq!(
        t["particles_per_element"].as_integer(),
        Some(R as i64),
        "{p}"
    );
    assert_eq!(t["overlap_elements"].as_integer(), Some(4), "{p}");
    t
}

fn num(t: &toml::Table, k: &str) -> f64 {
    t[k].as_float()
        .or_else(|| t[k].as_integer().map(|i| i as f64))
        .unwrap()
}

fn c0() -> f64 {
    (E / RHO).sqrt()
}

fn spec(x0: f64, cells: usize, cell: f64) -> BarSpec {
    BarSpec {
        x0,
        length: cells as f64 * cell,
        cells,
        young: E,
        density: RHO,
        area: A,
        specific_heat: 450.0,
        temperature: 500.0,
        cfl: 0.5,
    }
}

/// FE on [0, o1], child on [o0, o0 + child_len]; overlap [o0, o1] of
/// `overlap` FE elements.
struct Layout {
    fe_elems: usize,
    overlap: usize,
    child_fe_lengths: usize,
}

impl Layout {
    fn o0(&self) -> f64 {
        (self.fe_elems - self.overlap) as f64 * H_FE
    }
    fn o1(&self) -> f64 {
        self.fe_elems as f64 * H_FE
    }
    fn blend(&self) -> Blend {
        Blend {
            axis: 0,
            start: self.o0(),
            width: self.overlap as f64 * H_FE,
            sign: 1.0,
        }
    }
    fn models(&self) -> (FeBar, ParticleChain) {
        self.models_cfl(0.5)
    }
    fn models_cfl(&self, child_cfl: f64) -> (FeBar, ParticleChain) {
        let fe = FeBar::new(spec(0.0, self.fe_elems, H_FE));
        let mut cs = spec(self.o0(), self.child_fe_lengths * R, H_FE / R as f64);
        cs.cfl = child_cfl;
        (fe, ParticleChain::new(cs))
    }
}

fn child_dt() -> f64 {
    0.5 * H_FE / R as f64 / c0()
}

#[test]
fn mapping_totals_exact() {
    // Random partition-of-unity stencils over 20 nodes.
    let mut s = 12345u64;
    let mut rnd = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let n = 200;
    let pts: Vec<[f64; 3]> = (0..n).map(|i| [i as f64, 0.0, 0.0]).collect();
    let st: Vec<Option<Stencil>> = (0..n)
        .map(|_| {
            let mut w = [0.0; 8];
            let mut nodes = [0u32; 8];
            for k in 0..8 {
                w[k] = rnd();
                nodes[k] = (rnd() * 20.0) as u32 * 8 / 8 + k as u32 * 20;
            }
            let sum: f64 = w.iter().sum();
            w.iter_mut().for_each(|x| *x /= sum);
            Some(Stencil { nodes, weights: w })
        })
        .collect();
    let map = HandshakeMap::new(&st, &pts).unwrap();
    let f: Vec<f64> = (0..3 * n).map(|_| rnd() - 0.5).collect();
    let mut out = Vec::new();
    map.spread(&f, 3, &mut out);
    let mut worst: f64 = 0.0;
    for c in 0..3 {
        let tp: f64 = (0..n).map(|i| f[3 * i + c]).sum();
        let tn: f64 = (0..map.nodes.len()).map(|a| out[3 * a + c]).sum();
        let scale: f64 = (0..n).map(|i| f[3 * i + c].abs()).sum();
        worst = worst.max((tp - tn).abs() / scale);
    }
    // Consistent map reproduces constants and linear fields exactly.
    let ones = vec![1.0; map.nodes.len()];
    let mut interp = Vec::new();
    map.interpolate(&ones, 1, &mut interp);
    let const_err = interp.iter().map(|x| (x - 1.0).abs()).fold(0.0, f64::max);
    println!("conservative map: total force error {worst:.2e} (tol 1e-14 of Σ|f|); constant field error {const_err:.2e} (tol 1e-14)");
    assert!(worst <= 1e-14);
    assert!(const_err <= 1e-14);
    // Outside the parent: named.
    let mut st2 = st.clone();
    st2[7] = None;
    let err = HandshakeMap::new(&st2, &pts).unwrap_err().to_string();
    assert!(err.contains("point 7"), "{err}");
}

#[test]
fn patch_rigid_translation() {
    let lay = Layout {
        fe_elems: 40,
        overlap: 4,
        child_fe_lengths: 20,
    };
    let (mut fe, mut ch) = lay.models();
    let cs = case("handshake_patch");
    let v0 = num(&cs, "translation_velocity");
    let (windows, tol) = (num(&cs, "windows") as usize, num(&cs, "tolerance"));
    fe.set_initial(|_| 0.0, |_| v0);
    ch.set_initial(|_| 0.0, |_| v0);
    let w = num(&cs, "window_child_steps") * child_dt();
    let mut cp = Coupler::new(fe, ch, lay.blend(), w, false).unwrap();
    for _ in 0..windows {
        cp.step().unwrap();
    }
    let dv = cp
        .parent
        .velocity()
        .iter()
        .chain(cp.child.velocity())
        .map(|v| (v - v0).abs())
        .fold(0.0, f64::max);
    println!(
        "patch, rigid translation: max |v − v0|/v0 = {:.2e} (tol {tol:.0e})",
        dv / v0
    );
    assert!(dv / v0 <= tol);
}

#[test]
fn patch_uniform_strain() {
    let lay = Layout {
        fe_elems: 40,
        overlap: 4,
        child_fe_lengths: 20,
    };
    let (mut fe, mut ch) = lay.models();
    let cs = case("handshake_patch");
    let eps = num(&cs, "strain");
    let (windows, tol) = (num(&cs, "windows") as usize, num(&cs, "tolerance"));
    let w = num(&cs, "window_child_steps") * child_dt();
    fe.set_initial(|x| eps * x, |_| 0.0);
    ch.set_initial(|x| eps * x, |_| 0.0);
    // Hold the far ends (the load that keeps the strain).
    fe.hold(0, 0.0);
    let last = ch.particles().len() - 1;
    ch.hold(last, 0.0);
    let mut cp = Coupler::new(fe, ch, lay.blend(), w, false).unwrap();
    // Spurious force at t = 0: FE residual plus mapped child forces.
    let f_child = cp.child.handshake_forces();
    let mut mapped = Vec::new();
    cp.map.spread(&f_child, 3, &mut mapped);
    let mut resid = cp.parent.internal_force().to_vec();
    for (k, &a) in cp.map.nodes.iter().enumerate() {
        resid[a as usize] += mapped[3 * k];
    }
    let scale = E * A * eps;
    let spurious = resid[1..].iter().map(|f| f.abs()).fold(0.0, f64::max) / scale;
    for _ in 0..300 {
        cp.step().unwrap();
    }
    let vscale = eps * c0();
    let dv = cp
        .parent
        .velocity()
        .iter()
        .chain(cp.child.velocity())
        .map(|v| v.abs())
        .fold(0.0, f64::max);
    println!(
        "patch, uniform strain: spurious nodal force / (EAε) = {spurious:.2e} (tol {tol:.0e}); after {windows} windows max |v|/(εc) = {:.2e} (tol {tol:.0e})",
        dv / vscale
    );
    assert!(spurious <= tol);
    assert!(dv / vscale <= tol);
}

/// A right-moving cos² pulse of support `lambda` in the FE part; returns the
/// coupler after the pulse has crossed the overlap plus metrics.
struct WaveResult {
    reflected: f64,
    transmitted: f64,
    energy_err: f64,
    momentum_err: f64,
    peak_v: f64,
}

/// `window` in units of the child's dt at cfl 0.5; `child_cfl` sets the
/// child's own dt, so the sub-cycle ratio is window / child dt.
fn wave(
    lambda_over_h: f64,
    window: f64,
    child_cfl: f64,
    record: bool,
) -> (WaveResult, Option<coupling::Recording>) {
    let overlap = 4;
    let lambda = lambda_over_h * H_FE;
    let lam_e = lambda_over_h.ceil() as usize;
    let fe_elems = 3 * lam_e + overlap + 12;
    let lay = Layout {
        fe_elems,
        overlap,
        child_fe_lengths: overlap + 2 * lam_e + 12,
    };
    let (mut fe, ch) = lay.models_cfl(child_cfl);
    let (o0, o1) = (lay.o0(), lay.o1());
    let xc = o0 - H_FE - 0.5 * lambda;
    let u_amp = 1e-3 * lambda; // peak strain ~π·1e-3
    let c = c0();
    let du = move |x: f64| {
        let s = (x - xc) / lambda;
        if s.abs() < 0.5 {
            -u_amp * std::f64::consts::PI / lambda * (2.0 * std::f64::consts::PI * s).sin()
        } else {
            0.0
        }
    };
    fe.set_initial(
        move |x| {
            let s = (x - xc) / lambda;
            if s.abs() < 0.5 {
                u_amp * (std::f64::consts::PI * s).cos().powi(2)
            } else {
                0.0
            }
        },
        move |x| -c * du(x),
    );
    let e0 = {
        let (k, s) = fe.energy();
        k + s
    };
    let p0 = fe.momentum();
    let pscale: f64 = fe
        .velocity()
        .iter()
        .zip(fe.mass())
        .map(|(v, m)| (v * m).abs())
        .sum();
    let mut cp = Coupler::new(fe, ch, lay.blend(), window * child_dt(), record).unwrap();
    let t_end = (lambda + (o1 - o0) + 3.0 * H_FE) / c;
    let probe = o1 + 0.5 * lambda;
    let ip = cp
        .child
        .particles()
        .iter()
        .position(|&x| x >= probe)
        .unwrap();
    let mut peak_v: f64 = 0.0;
    while cp.parent.time() < t_end {
        cp.step().unwrap();
        peak_v = peak_v.max(cp.child.velocity()[ip].abs());
    }
    // Left-moving energy in the pure FE region: ρA/4 (v̄ + c ε)² per length.
    let xs = cp.parent.nodes();
    let (u, v) = (cp.parent.displacement(), cp.parent.velocity());
    let mut left = 0.0;
    for e in 0..xs.len() - 1 {
        if xs[e + 1] <= o0 + 1e-12 * H_FE {
            let eps = (u[e + 1] - u[e]) / H_FE;
            let vb = 0.5 * (v[e] + v[e + 1]);
            left += H_FE * RHO * A / 4.0 * (vb + c * eps).powi(2);
        }
    }
    // Energy that reached the pure child region.
    let xp = cp.child.particles();
    let (uc, vc, mc, kc) = (
        cp.child.displacement(),
        cp.child.velocity(),
        cp.child.mass(),
        cp.child.bond_stiffness(),
    );
    let mut trans = 0.0;
    for i in 0..xp.len() {
        if xp[i] > o1 {
            trans += 0.5 * mc[i] * vc[i] * vc[i];
            if i > 0 {
                trans += 0.5 * kc[i - 1] * (uc[i] - uc[i - 1]).powi(2);
            }
        }
    }
    let (kf, sf) = cp.parent.energy();
    let (kcc, scc) = cp.child.energy();
    let e1 = kf + sf + kcc + scc;
    let p1 = cp.parent.momentum() + cp.child.momentum();
    (
        WaveResult {
            reflected: left / e0,
            transmitted: trans / e0,
            energy_err: (e1 - e0).abs() / e0,
            momentum_err: (p1 - p0).abs() / pscale,
            peak_v,
        },
        cp.recording.take(),
    )
}

#[test]
fn wave_reflection_table() {
    println!("compression wave FE → particles, overlap 4 h_FE, sub-cycle ratio 4");
    println!(
        "  λ/h_FE   reflected   transmitted   |ΔE|/E0    (tol: reflected ≤ 2 % for λ ≥ 10 h_FE)"
    );
    let cs = case("handshake_wave");
    let lams: Vec<f64> = cs["wavelengths_over_h"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_float().unwrap())
        .collect();
    let (wc, max_r) = (num(&cs, "window_child_steps"), num(&cs, "max_reflected"));
    for &l in &lams {
        let (r, _) = wave(l, wc, 0.5, false);
        println!(
            "  {l:6.0}   {:9.3e}   {:11.4}   {:9.2e}",
            r.reflected, r.transmitted, r.energy_err
        );
        if l >= 10.0 {
            assert!(r.reflected <= max_r, "λ/h = {l}: reflected {}", r.reflected);
        }
    }
}

#[test]
fn momentum_and_energy_conserved() {
    let (r, _) = wave(20.0, 4.0, 0.5, false);
    println!(
        "no external load: momentum error {:.2e} (tol 1e-10 of Σ|mv|), energy error {:.2e} (tol 1e-2)",
        r.momentum_err, r.energy_err
    );
    assert!(r.momentum_err <= 1e-10);
    assert!(r.energy_err <= 1e-2);
}

#[test]
fn subcycle_ratios_agree() {
    // Ratio 1: window = child dt (the FE steps at the window); 4: window =
    // FE dt; 16: window = FE dt with the child at a quarter of its dt.
    let res: Vec<(f64, WaveResult)> = [(1.0, 1.0, 0.5), (4.0, 4.0, 0.5), (16.0, 4.0, 0.125)]
        .iter()
        .map(|&(q, w, cfl)| (q, wave(20.0, w, cfl, false).0))
        .collect();
    let (t_ref, v_ref) = (res[0].1.transmitted, res[0].1.peak_v);
    for (q, r) in &res {
        let dt = (r.transmitted - t_ref).abs() / t_ref;
        let dv = (r.peak_v - v_ref).abs() / v_ref;
        println!(
            "sub-cycle ratio {q:>2}: transmitted energy {:.5} (Δ {dt:.2e}), peak interface-probe velocity {:.5e} m/s (Δ {dv:.2e}); tol 1e-2",
            r.transmitted, r.peak_v
        );
        assert!(dt <= 0.01 && dv <= 0.01);
    }
}

#[test]
fn replay_is_bitwise() {
    let (_, rec) = wave(20.0, 4.0, 0.5, true);
    let rec = rec.unwrap();
    // Rebuild the child exactly as the coupled run built it.
    let lam_e = 20usize;
    let overlap = 4;
    let lay = Layout {
        fe_elems: 3 * lam_e + overlap + 12,
        overlap,
        child_fe_lengths: overlap + 2 * lam_e + 12,
    };
    let (_, mut ch) = lay.models();
    let rep = replay_child(&mut ch, &lay.blend(), &rec).unwrap();
    println!(
        "replay: {} windows, {} mismatched (tol 0), max force difference {:.1e} (tol 0)",
        rep.windows,
        rep.mismatched.len(),
        rep.max_force_rel
    );
    assert!(rep.windows > 10);
    assert!(rep.mismatched.is_empty());
    assert_eq!(rep.max_force_rel, 0.0);
}

#[test]
fn heat_goes_back_conserved() {
    let lay = Layout {
        fe_elems: 40,
        overlap: 4,
        child_fe_lengths: 20,
    };
    let (fe, mut ch) = lay.models();
    // A heat source on every particle (W); the slaved part must reach the FE.
    let o1 = lay.o1();
    for (i, &x) in ch.particles().to_vec().iter().enumerate() {
        ch.heat_source[i] = if x <= o1 + 1e-12 {
            1e-6 * (1.0 + i as f64)
        } else {
            0.0
        };
    }
    let generated: f64 = ch.heat_source.iter().sum();
    let mut cp = Coupler::new(fe, ch, lay.blend(), 4.0 * child_dt(), false).unwrap();
    let fe_cap: Vec<f64> = cp.parent.mass().iter().map(|m| m * 450.0).collect();
    let (_, slave_cap) = cp.child.handshake_inertia();
    let n = 50;
    for _ in 0..n {
        cp.step().unwrap();
    }
    let t = cp.parent.time();
    // Thermal energy gained by FE nodes (own + slaved capacity) = generated.
    let (_, temps) = cp
        .parent
        .sample(&(0..fe_cap.len() as u32).collect::<Vec<_>>());
    let mut slaved = Vec::new();
    cp.map.spread(&slave_cap, 1, &mut slaved);
    let mut cap = fe_cap.clone();
    for (k, &a) in cp.map.nodes.iter().enumerate() {
        cap[a as usize] += slaved[k];
    }
    let gained: f64 = temps.iter().zip(&cap).map(|(tk, c)| (tk - 500.0) * c).sum();
    let err = (gained - generated * t).abs() / (generated * t);
    println!("heat back to the FE: gained {gained:.6e} J vs generated {:.6e} J, rel error {err:.2e} (tol 1e-10)", generated * t);
    assert!(err <= 1e-10);
}

#[test]
fn window_beyond_parent_dt_refused() {
    let lay = Layout {
        fe_elems: 40,
        overlap: 4,
        child_fe_lengths: 20,
    };
    let (fe, ch) = lay.models();
    let mut cp = Coupler::new(fe, ch, lay.blend(), 8.0 * child_dt(), false).unwrap();
    let err = cp.step().unwrap_err().to_string();
    println!("window 2× the FE dt: {err}");
    assert!(err.contains("exceeds the parent's stable dt"));
}
