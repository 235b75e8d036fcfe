//! Coupled micro/nano scenes: an FE parent (the `[particle]`/`[substrate]`
//! impact, 3D) with SPH sub-domains exchanging data through handshake
//! regions (the `coupling` crate).
//!
//! The `[coupling]` table is parsed strictly and checked (each failure
//! names its field). [`parts`] assembles the coupled impact: the 3D hex FE
//! impact (particle + substrate) is the parent; each sub-domain is an SPH
//! box on the particle's contact surface (see [`boxes`] for the placement
//! and `coupling::subdomain` for the shell/core split). The model is full
//! 3D: the SPH side cannot honour symmetry planes (no mirror particles; a
//! frictionless wall is not a symmetry plane for the kernel sums), so the
//! quarter and half models are refused.

use serde::Deserialize;

use crate::case::{Case, CaseError, Geometry, Kind, LoadedCase};
use crate::units::Length;
use crate::validate::num;
use coupling::hex::HexParent;
use coupling::sph::SphChild;
use coupling::subdomain::{build_child, fill, BoxRegion, ChildSpec, Region};
use coupling::surface::FaceGeometry;
use micro::hex::mesh::{graded_block, hex_sphere, HexMesh, Part};
use micro::hex::solver::{BodySpec as HexBody, HexModel, HexModelSpec};

/// Rough memory per SPH particle (state, trial buffers, ~55 neighbours), bytes.
pub const BYTES_PER_PARTICLE: f64 = 1200.0;

/// `[coupling]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CouplingInput {
    /// Window length in FE steps. The SPH forces reach the FE as a load held
    /// over the window (explicit), so only 1 is stable.
    #[serde(default = "one")]
    pub window_fe_steps: usize,
    /// Record every window's handshake data into the run's HDF5.
    #[serde(default = "yes")]
    pub record: bool,
    /// The recording goes to disk whenever this much of it is in memory, MiB.
    #[serde(default = "default_segment")]
    pub record_segment_mib: f64,
    /// Memory budget of one sub-domain, MiB.
    #[serde(default = "default_budget")]
    pub subdomain_memory_mib: f64,
    /// SPH sub-steps per window, all equal (the sub-cycle ratio). 0, the
    /// default: each child takes its own stable steps, the last clipped to
    /// the window's end.
    #[serde(default)]
    pub subcycles: u32,
    pub subdomains: Vec<SubdomainInput>,
}

/// Largest `coupling.subcycles`: beyond it the SPH step is so far below its
/// stable limit that the run only costs more.
pub const MAX_SUBCYCLES: u32 = 1024;

/// `[[coupling.subdomains]]`: an SPH box on the contact interface.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SubdomainInput {
    pub name: String,
    /// Position on the interface: angle off the impact axis (0 = pole).
    pub angle_deg: f64,
    /// Edge of the cubic box.
    pub size: Length,
    /// SPH lattice spacing.
    pub spacing: Length,
    /// Width of the handshake (overlap) shell inside the box.
    pub handshake_width: Length,
}

fn one() -> usize {
    1
}
fn yes() -> bool {
    true
}
fn default_segment() -> f64 {
    64.0
}
fn default_budget() -> f64 {
    2048.0
}

/// Parse `[coupling]` strictly.
pub fn parse(lc: &LoadedCase) -> Result<CouplingInput, CaseError> {
    let file = lc.file();
    let table = lc.case.coupling.clone().ok_or_else(|| {
        CaseError::new(
            &file,
            "coupling",
            "a coupled case needs a [coupling] table with [[coupling.subdomains]]",
        )
    })?;
    CouplingInput::deserialize(toml::Value::Table(table)).map_err(|e| {
        // serde names the offending key in its message.
        let msg = e.to_string();
        let field = msg
            .split('`')
            .nth(1)
            .map(|k| format!("coupling.{k}"))
            .unwrap_or_else(|| "coupling".into());
        CaseError::new(
            &file,
            field,
            format!("{msg}; allowed: window_fe_steps, record, record_segment_mib, subdomain_memory_mib, subcycles, subdomains (name, angle_deg, size, spacing, handshake_width)"),
        )
    })
}

/// Particles of a cubic sub-domain.
fn particles(s: &SubdomainInput) -> f64 {
    (s.size.0 / s.spacing.0).powi(3)
}

/// Check the `[coupling]` tables of a coupled case.
pub fn validate(lc: &LoadedCase) -> Result<(), CaseError> {
    let file = lc.file();
    let case = &lc.case;
    let bad = |field: String, msg: String| Err(CaseError::new(&file, field, msg));
    if case.geometry == Geometry::Axisymmetric {
        return bad(
            "geometry".into(),
            "sub-domains are 3D boxes; allowed: quarter, half, full".into(),
        );
    }
    let (Some(p), Some(s)) = (&case.particle, &case.substrate) else {
        return bad(
            "particle".into(),
            "the FE parent needs [particle] and [substrate]".into(),
        );
    };
    lc.material(&p.material, "particle.material")?;
    lc.material(&s.material, "substrate.material")?;
    let c = parse(lc)?;
    if c.window_fe_steps != 1 {
        return bad(
            "coupling.window_fe_steps".into(),
            format!(
                "{}: the handshake load is explicit and a window longer than the FE step is unstable; allowed: 1",
                c.window_fe_steps
            ),
        );
    }
    if c.subcycles > MAX_SUBCYCLES {
        return bad(
            "coupling.subcycles".into(),
            format!(
                "{}; allowed: 0 (each sub-domain's own stable steps) to {MAX_SUBCYCLES}",
                c.subcycles
            ),
        );
    }
    if !(c.subdomain_memory_mib.is_finite() && c.subdomain_memory_mib > 0.0) {
        return bad(
            "coupling.subdomain_memory_mib".into(),
            format!("{}; allowed: > 0", c.subdomain_memory_mib),
        );
    }
    if !(c.record_segment_mib.is_finite() && c.record_segment_mib > 0.0) {
        return bad(
            "coupling.record_segment_mib".into(),
            format!("{}; allowed: > 0", c.record_segment_mib),
        );
    }
    if c.subdomains.is_empty() {
        return bad(
            "coupling.subdomains".into(),
            "no sub-domain; allowed: one or more [[coupling.subdomains]]".into(),
        );
    }
    let r = 0.5 * p.diameter.0;
    let h_fe = p.diameter.0 / p.elements_across.max(1) as f64;
    for (k, sd) in c.subdomains.iter().enumerate() {
        let f = |name: &str| format!("coupling.subdomains[{k}].{name}");
        if !(0.0..=60.0).contains(&sd.angle_deg) {
            return bad(
                f("angle_deg"),
                format!(
                    "{}°: the sub-domain must sit on the contact interface; allowed: 0–60°",
                    sd.angle_deg
                ),
            );
        }
        for (name, v) in [
            ("size", sd.size.0),
            ("spacing", sd.spacing.0),
            ("handshake_width", sd.handshake_width.0),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(f(name), format!("{}; allowed: > 0 m", num(v)));
            }
        }
        // The box hangs from the interface point into the particle: it must
        // stay inside the body (edge ≤ radius keeps it below the centre).
        if sd.size.0 > r {
            return bad(
                f("size"),
                format!(
                    "sub-domain outside the body: edge {} m exceeds the particle radius {} m; allowed: ≤ {} m",
                    num(sd.size.0),
                    num(r),
                    num(r)
                ),
            );
        }
        if 2.0 * sd.handshake_width.0 >= sd.size.0 {
            return bad(
                f("handshake_width"),
                format!(
                    "handshake wider than its sub-domain: 2 × {} m ≥ edge {} m; allowed: < {} m",
                    num(sd.handshake_width.0),
                    num(sd.size.0),
                    num(0.5 * sd.size.0)
                ),
            );
        }
        if sd.handshake_width.0 < h_fe {
            return bad(
                f("handshake_width"),
                format!(
                    "{} m is thinner than one FE element ({} m): FE nodes in it would get no handshake particle; allowed: ≥ {} m",
                    num(sd.handshake_width.0),
                    num(h_fe),
                    num(h_fe)
                ),
            );
        }
        // Every shell element needs lattice points of its own (their mass
        // is its nodes' mass; a node left without any is refused when the
        // parent is built), so the spacing may not exceed the elements.
        if sd.spacing.0 > h_fe {
            return bad(
                f("spacing"),
                format!(
                    "{} m is coarser than the FE elements ({} m); allowed: ≤ {} m",
                    num(sd.spacing.0),
                    num(h_fe),
                    num(h_fe)
                ),
            );
        }
        let need = particles(sd) * BYTES_PER_PARTICLE / 1048576.0;
        if need > c.subdomain_memory_mib {
            return bad(
                f("spacing"),
                format!(
                    "sub-domain finer than its memory budget: {:.0} particles need {:.0} MiB > coupling.subdomain_memory_mib = {} MiB; allowed: spacing ≥ {} m",
                    particles(sd),
                    need,
                    c.subdomain_memory_mib,
                    num(sd.size.0 * (BYTES_PER_PARTICLE / (c.subdomain_memory_mib * 1048576.0)).cbrt())
                ),
            );
        }
    }
    // Sub-domains must not overlap (each FE element is in at most one).
    let bx = boxes(&c, r, r + p.gap.0);
    for i in 0..bx.len() {
        for j in 0..i {
            let apart = (0..2).any(|a| bx[i].lo[a] >= bx[j].hi[a] || bx[j].lo[a] >= bx[i].hi[a]);
            if !apart {
                return bad(
                    format!("coupling.subdomains[{i}].angle_deg"),
                    format!(
                        "sub-domain '{}' overlaps sub-domain '{}'; allowed: boxes that do not overlap",
                        c.subdomains[i].name, c.subdomains[j].name
                    ),
                );
            }
        }
    }
    Ok(())
}

/// The sub-domain boxes. Box k is axis-aligned with edge `size` in x and
/// y, centred over the interface point P = (r sin θ, 0, z_c − r cos θ) of
/// the particle (centre z_c); its top lies `size` above the lowest point of
/// the particle over the box's footprint, and its bottom is open (the
/// particle's surface closes it), so the whole contact surface under the
/// box is SPH.
pub fn boxes(c: &CouplingInput, r: f64, zc: f64) -> Vec<BoxRegion> {
    c.subdomains
        .iter()
        .map(|sd| {
            let l = sd.size.0;
            let t = sd.angle_deg.to_radians();
            let px = r * t.sin();
            let d = (px.abs() - 0.5 * l).max(0.0);
            let z_lo = zc - (r * r - d * d).max(0.0).sqrt();
            BoxRegion {
                lo: [px - 0.5 * l, -0.5 * l, z_lo - l],
                hi: [px + 0.5 * l, 0.5 * l, z_lo + l],
                width: sd.handshake_width.0,
            }
        })
        .collect()
}

/// Hex element count along the O-grid cube edge for about `across`
/// elements over the diameter (as the hex impact scene).
fn sphere_cube_edge(across: usize) -> usize {
    ((across as f64 * 0.42).round() as usize).max(2)
}

/// The coupled impact before it is wrapped for the run loop.
pub struct Parts {
    pub parent: HexParent,
    pub children: Vec<SphChild>,
    pub input: CouplingInput,
    pub boxes: Vec<BoxRegion>,
    pub plan: BTreeMap<String, String>,
}

/// The FE parent (weights set) and every child, with the SPH spacing
/// divided by `refine` (1 for a run; > 1 for refined replays).
pub fn parts(lc: &LoadedCase, refine: usize) -> Result<Parts, CaseError> {
    validate(lc)?;
    let file = lc.file();
    let case = &lc.case;
    let bad = |field: &str, msg: String| CaseError::new(&file, field, msg);
    if case.geometry != Geometry::Full {
        return Err(bad(
            "geometry",
            "a coupled impact is full 3D: the SPH sub-domains cannot honour symmetry planes (no mirror particles); allowed: full".into(),
        ));
    }
    if case.second_particle.is_some() {
        return Err(bad(
            "second_particle",
            "the coupled impact has one particle; allowed: no [second_particle]".into(),
        ));
    }
    let (p, s) = (
        case.particle.as_ref().unwrap(),
        case.substrate.as_ref().unwrap(),
    );
    let pm = lc.material(&p.material, "particle.material")?;
    let sm = lc.material(&s.material, "substrate.material")?;
    let input = parse(lc)?;
    let r = 0.5 * p.diameter.0;
    let zc = r + p.gap.0;
    let bx = boxes(&input, r, zc);
    let mut sphere = hex_sphere(
        [0.0, 0.0, zc],
        r,
        sphere_cube_edge(p.elements_across),
        Part::Full,
    );
    // SPH particles of each box, from the uncut sphere.
    let points: Vec<Vec<([f64; 3], bool)>> = bx
        .iter()
        .zip(&input.subdomains)
        .map(|(b, sd)| {
            fill(
                &sphere.nodes,
                &sphere.elems,
                b,
                sd.spacing.0 / refine as f64,
            )
        })
        .collect();
    for (k, pts) in points.iter().enumerate() {
        if !pts.iter().any(|q| !q.1) || !pts.iter().any(|q| q.1) {
            return Err(bad(
                &format!("coupling.subdomains[{k}].size"),
                format!(
                    "the box holds {} SPH particles, {} of them in the handshake shell: it needs both a core and a shell of FE elements (box larger than 2 handshake widths + 1 FE element)",
                    pts.len(),
                    pts.iter().filter(|q| q.1).count()
                ),
            ));
        }
    }
    let core = |c: [f64; 3]| bx.iter().any(|b| b.region(c) == Region::Core);
    // The shell must separate the core from the FE-only elements, or the
    // hole the core leaves would have FE contact faces.
    let regions: Vec<Region> = (0..sphere.elems.len())
        .map(|e| {
            let c = sphere.centroid(e);
            bx.iter()
                .map(|b| b.region(c))
                .find(|r| *r != Region::Outside)
                .unwrap_or(Region::Outside)
        })
        .collect();
    let nb = micro::hex::mesh::face_neighbours(&sphere.elems);
    for (e, re) in regions.iter().enumerate() {
        if *re != Region::Core {
            continue;
        }
        if let Some(&o) = nb[e]
            .iter()
            .find(|&&o| o != u32::MAX && regions[o as usize] == Region::Outside)
        {
            let k = bx
                .iter()
                .position(|b| b.region(sphere.centroid(e)) == Region::Core)
                .unwrap_or(0);
            return Err(bad(
                &format!("coupling.subdomains[{k}].handshake_width"),
                format!(
                    "handshake shell thinner than the FE elements: core element {e} touches FE-only element {o}; allowed: a width of at least one particle surface element (≈ {} m here)",
                    num(std::f64::consts::FRAC_PI_2 * r / sphere_cube_edge(p.elements_across) as f64)
                ),
            ));
        }
    }
    sphere.select(|c| !core(c));
    let w = s.half_width.0;
    let block = graded_block(
        [-w, w],
        [-w, w],
        [-s.depth.0, 0.0],
        s.fine_size.0,
        s.fine_extent.0,
        s.growth,
        Part::Full,
    );
    let (np, nb) = (sphere.elems.len(), block.elems.len());
    let sub_off = sphere.nodes.len();
    let (mesh, mut elem_body) = HexMesh::merge(&[&sphere, &block]);
    // Shell elements: body 2, in no contact pair (see coupling::subdomain).
    let shell = |c: [f64; 3]| bx.iter().any(|b| b.region(c) == Region::Shell);
    let mut n_shell = 0;
    for (e, b) in elem_body.iter_mut().enumerate().take(np) {
        if shell(mesh.centroid(e)) {
            *b = 2;
            n_shell += 1;
        }
    }
    let mut spec = HexModelSpec::new(
        mesh,
        elem_body,
        vec![
            HexBody {
                name: "particle".into(),
                material: pm.clone(),
                velocity: [0.0, 0.0, -p.velocity.0],
                temperature: p.temperature.0,
            },
            HexBody {
                name: "substrate".into(),
                material: sm.clone(),
                velocity: [0.0; 3],
                temperature: s.temperature.0,
            },
            HexBody {
                name: "handshake".into(),
                material: pm.clone(),
                velocity: [0.0, 0.0, -p.velocity.0],
                temperature: p.temperature.0,
            },
        ],
    );
    // Within each FE body; the handshake shell is a body of its own, so
    // no heat crosses the FE–SPH interface but what the exchange maps.
    spec.conduction = crate::scene::conduction(lc);
    let tol = 1e-9 * w;
    let depth = s.depth.0;
    let side = |x: [f64; 3]| {
        (x[0] - w).abs() < tol
            || (x[1] - w).abs() < tol
            || (x[1] + w).abs() < tol
            || (x[0] + w).abs() < tol
            || (x[2] + depth).abs() < tol
    };
    let is_sub = |f: &[u32; 4]| f.iter().all(|&v| v as usize >= sub_off);
    let faces: Vec<[u32; 4]> = spec
        .mesh
        .faces_where(side)
        .into_iter()
        .filter(is_sub)
        .collect();
    if s.non_reflecting {
        spec.non_reflecting = faces;
    } else {
        let mut fixed: Vec<u32> = faces.iter().flatten().copied().collect();
        fixed.sort_unstable();
        fixed.dedup();
        spec.fixed = fixed;
    }
    spec.contact = vec![(0, 1)];
    spec.params = crate::scene::params(case);
    // Substrate top faces under each box (and one box edge around it).
    let tops: Vec<Vec<[u32; 4]>> = bx
        .iter()
        .zip(&input.subdomains)
        .map(|(b, sd)| {
            let m = sd.size.0;
            let nodes = &spec.mesh.nodes;
            spec.mesh
                .faces_where(|x| x[2].abs() < tol)
                .into_iter()
                .filter(is_sub)
                .filter(|f| {
                    let c = f.iter().fold([0.0; 2], |a, &n| {
                        let x = nodes[n as usize];
                        [a[0] + 0.25 * x[0], a[1] + 0.25 * x[1]]
                    });
                    (0..2).all(|k| c[k] >= b.lo[k] - m && c[k] <= b.hi[k] + m)
                })
                .collect()
        })
        .collect();
    let model = HexModel::new(spec).map_err(|e| bad("mesh", e))?;
    let x0 = model.initial_positions().to_vec();
    let body = model.element_body().to_vec();
    let weights: Vec<f64> = model
        .elements()
        .iter()
        .enumerate()
        .map(|(e, el)| {
            let mut c = [0.0; 3];
            for &n in el {
                for a in 0..3 {
                    c[a] += 0.125 * x0[n as usize][a];
                }
            }
            debug_assert_eq!(body[e] == 2, body[e] != 1 && shell(c));
            if body[e] == 2 {
                0.0
            } else {
                1.0
            }
        })
        .collect();
    let mut parent = HexParent::new(model);
    parent.set_weights(weights);
    let el = &sm.elastic;
    let sub_compliance = nano::contact::compliance(el.youngs(), el.poisson());
    let mut children = Vec::new();
    let mut plan = crate::scene::plan_base(
        "full 3D hex FE impact with SPH sub-domains",
        "SPH boxes on the contact interface cannot honour symmetry planes",
    );
    plan.insert("elements_particle".into(), (np - n_shell).to_string());
    plan.insert("elements_handshake".into(), n_shell.to_string());
    plan.insert("elements_substrate".into(), nb.to_string());
    for (k, sd) in input.subdomains.iter().enumerate() {
        let dx = sd.spacing.0 / refine as f64;
        let geo = FaceGeometry::from_quads(
            &tops[k],
            |n| x0[n as usize],
            [0.0, 0.0, 1.0],
            sub_compliance,
            0.5 * s.fine_size.0,
        );
        let spec = ChildSpec {
            material: pm.clone(),
            velocity: [0.0, 0.0, -p.velocity.0],
            temperature: p.temperature.0,
            spacing: dx,
            params: nano::Params::default(),
        };
        let child = build_child(&points[k], &spec, geo)
            .map_err(|e| bad(&format!("coupling.subdomains[{k}]"), e))?;
        plan.insert(
            format!("subdomain.{}", sd.name),
            format!(
                "box x [{:.3e}, {:.3e}] y [{:.3e}, {:.3e}] z ≤ {:.3e} m: {} SPH particles ({} handshake), {} substrate faces",
                bx[k].lo[0],
                bx[k].hi[0],
                bx[k].lo[1],
                bx[k].hi[1],
                bx[k].hi[2],
                points[k].len(),
                child.slaves().len(),
                tops[k].len()
            ),
        );
        children.push(child);
    }
    Ok(Parts {
        parent,
        children,
        input,
        boxes: bx,
        plan,
    })
}

/// Build a coupled scene (for `splat check`; `splat run` uses
/// [`crate::coupled::build_scene`], which keeps a handle on the state).
pub fn build(lc: &LoadedCase) -> Result<Assembled, CaseError> {
    crate::coupled::assemble(lc).map(|(a, _)| a)
}

use crate::scene::Assembled;
use std::collections::BTreeMap;

/// Element + particle count estimate (memory check).
/// The `[coupling]` table parsed without validation, or `None` when it is
/// absent or does not parse (estimates and studies before `validate`).
pub(crate) fn lenient_input(case: &Case) -> Option<CouplingInput> {
    case.coupling
        .clone()
        .and_then(|t| CouplingInput::deserialize(toml::Value::Table(t)).ok())
}

pub fn estimate_size(case: &Case) -> usize {
    let mut fe = case.clone();
    fe.kind = Kind::Impact;
    let n_fe = crate::scene::estimate_elements(&fe);
    let n_sph: f64 = lenient_input(case).map_or(0.0, |c| c.subdomains.iter().map(particles).sum());
    n_fe + (n_sph * BYTES_PER_PARTICLE / crate::validate::BYTES_PER_ELEMENT) as usize
}

/// The reference for the coupled impact: the whole particle as SPH (the
/// lattice of spacing `[[coupling.subdomains]][k].spacing` over the same
/// sphere) on the same FE substrate, meeting it through the same contact
/// surface, with no FE particle and no handshake. Returns the model
/// (one child, no handshake points) and, per SPH insertion id, where the
/// particle starts relative to sub-domain `k`'s box (its shell and core
/// are the part the coupled run resolves).
pub fn full_sph(
    lc: &LoadedCase,
    k: usize,
) -> Result<(coupling::Hierarchy<HexParent, SphChild>, Vec<Region>), CaseError> {
    validate(lc)?;
    let file = lc.file();
    let case = &lc.case;
    let bad = |field: &str, msg: String| CaseError::new(&file, field, msg);
    let (p, s) = (
        case.particle.as_ref().unwrap(),
        case.substrate.as_ref().unwrap(),
    );
    let pm = lc.material(&p.material, "particle.material")?;
    let input = parse(lc)?;
    let sd = input
        .subdomains
        .get(k)
        .ok_or_else(|| bad("coupling.subdomains", format!("no sub-domain {k}")))?;
    let r = 0.5 * p.diameter.0;
    let zc = r + p.gap.0;
    let bx = boxes(&input, r, zc)[k];
    let sphere = hex_sphere(
        [0.0, 0.0, zc],
        r,
        sphere_cube_edge(p.elements_across),
        Part::Full,
    );
    let dx = sd.spacing.0;
    // The box's particles exactly as the coupled run has them (the same
    // lattice points of the same shell and core elements, bit for bit),
    // then the rest of the sphere on the continuation of that lattice.
    let boxed = fill(&sphere.nodes, &sphere.elems, &bx, dx);
    let key = |p: &[f64; 3]| {
        [
            ((p[0] - bx.lo[0]) / dx - 0.5).round() as i64,
            ((p[1] - bx.lo[1]) / dx - 0.5).round() as i64,
            ((bx.hi[2] - p[2]) / dx - 0.5).round() as i64,
        ]
    };
    let in_box: std::collections::BTreeSet<[i64; 3]> = boxed.iter().map(|(p, _)| key(p)).collect();
    let n = (2.0 * r / dx).ceil() + 2.0;
    let all = BoxRegion {
        lo: [bx.lo[0] - n * dx, bx.lo[1] - n * dx, -1.0],
        hi: [bx.hi[0] + n * dx, bx.hi[1] + n * dx, bx.hi[2] + n * dx],
        width: 0.0,
    };
    let mut points: Vec<([f64; 3], bool)> = Vec::new();
    let mut inside: Vec<Region> = Vec::new();
    for &(p, shell) in &boxed {
        points.push((p, false));
        inside.push(if shell { Region::Shell } else { Region::Core });
    }
    for (p, _) in fill(&sphere.nodes, &sphere.elems, &all, dx) {
        if !in_box.contains(&key(&p)) {
            points.push((p, false));
            inside.push(Region::Outside);
        }
    }
    let (model, geo) = substrate_block(lc, s, 2.0 * r)?;
    let parent = HexParent::new(model);
    let spec = ChildSpec {
        material: pm.clone(),
        velocity: [0.0, 0.0, -p.velocity.0],
        temperature: p.temperature.0,
        spacing: dx,
        params: nano::Params::default(),
    };
    let child = build_child(&points, &spec, geo)
        .map_err(|e| bad(&format!("coupling.subdomains[{k}]"), e))?;
    let h = coupling::Hierarchy::new(parent, vec![child], 0, false)
        .map_err(|e| bad("coupling", e.to_string()))?;
    Ok((h, inside))
}

/// The FE substrate of `[substrate]` on its own (seed state 2 and the
/// full-SPH reference): the graded hex block under z = 0, non-reflecting or
/// fixed sides and base, the case's FE solver parameters; and its top faces
/// whose centre lies within `reach` of the impact axis in x and y, as a
/// frictionless Hertz penalty surface for SPH particles (normal +z, the
/// substrate's compliance, catching particles up to half a fine element
/// below it).
pub fn substrate_block(
    lc: &LoadedCase,
    s: &crate::case::SubstrateInput,
    reach: f64,
) -> Result<(HexModel, FaceGeometry), CaseError> {
    let bad = |field: &str, msg: String| CaseError::new(lc.file(), field, msg);
    let sm = lc.material(&s.material, "substrate.material")?;
    let w = s.half_width.0;
    let block = graded_block(
        [-w, w],
        [-w, w],
        [-s.depth.0, 0.0],
        s.fine_size.0,
        s.fine_extent.0,
        s.growth,
        Part::Full,
    );
    let (mesh, elem_body) = HexMesh::merge(&[&block]);
    let mut spec = HexModelSpec::new(
        mesh,
        elem_body,
        vec![HexBody {
            name: "substrate".into(),
            material: sm.clone(),
            velocity: [0.0; 3],
            temperature: s.temperature.0,
        }],
    );
    spec.conduction = crate::scene::conduction(lc);
    let tol = 1e-9 * w;
    let depth = s.depth.0;
    let side = |x: [f64; 3]| {
        (x[0] - w).abs() < tol
            || (x[1] - w).abs() < tol
            || (x[1] + w).abs() < tol
            || (x[0] + w).abs() < tol
            || (x[2] + depth).abs() < tol
    };
    let faces = spec.mesh.faces_where(side);
    if s.non_reflecting {
        spec.non_reflecting = faces;
    } else {
        let mut fixed: Vec<u32> = faces.iter().flatten().copied().collect();
        fixed.sort_unstable();
        fixed.dedup();
        spec.fixed = fixed;
    }
    spec.params = crate::scene::params(&lc.case);
    let tops: Vec<[u32; 4]> = {
        let nodes = &spec.mesh.nodes;
        spec.mesh
            .faces_where(|x| x[2].abs() < tol)
            .into_iter()
            .filter(|f| {
                let c = f.iter().fold([0.0; 2], |a, &n| {
                    let x = nodes[n as usize];
                    [a[0] + 0.25 * x[0], a[1] + 0.25 * x[1]]
                });
                (0..2).all(|q| c[q].abs() <= reach)
            })
            .collect()
    };
    let model = HexModel::new(spec).map_err(|e| bad("mesh", e))?;
    let x0 = model.initial_positions();
    let el = &sm.elastic;
    let geo = FaceGeometry::from_quads(
        &tops,
        |n| x0[n as usize],
        [0.0, 0.0, 1.0],
        nano::contact::compliance(el.youngs(), el.poisson()),
        0.5 * s.fine_size.0,
    );
    Ok((model, geo))
}
