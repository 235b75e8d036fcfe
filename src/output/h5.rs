//! fields.h5: the mesh once, then one group per output frame.
//!
//! Layout (all SI):
//! - `/` attributes: `splat_version`, `case`, `cell_kind`, `units`, `status`
//! - `/mesh/coords0` (N×3), `/mesh/cells` (E×k, k = 8 hex or 4 quad),
//!   `/mesh/cell_body` (E), `/mesh/node_body` (N)
//! - `/frames/NNNNNN` attributes `time`, `step`; datasets `coords`,
//!   `displacement`, `velocity` (N×3), `node_contact` (N, u8), `eps_p`,
//!   `temperature`, `damage`, `pressure`, `von_mises`, `eroded` (E; u8),
//!   `retired` (E; u8: handshake elements a coupled run retired, whose
//!   material the SPH child carries; all 0 in other runs)

use crate::sim::Snapshot;
use micro::{CellKind, Fields};
use nano::ParticleFields;
use std::path::{Path, PathBuf};

pub type H5Result<T> = Result<T, hdf5::Error>;

pub struct FieldWriter {
    file: hdf5::File,
    partial: PathBuf,
    final_path: PathBuf,
    frames: Vec<(String, f64)>,
    nodes: usize,
    cells: usize,
    nodes_per_cell: usize,
    /// The FE substrate under SPH particles (state 2): its nodes and hex
    /// cells, kept under `/substrate` and `frames/N/substrate`.
    substrate: Option<(usize, usize)>,
}

fn str_attr(loc: &hdf5::Location, name: &str, value: &str) -> H5Result<()> {
    let v: hdf5::types::VarLenUnicode = value
        .parse()
        .map_err(|_| hdf5::Error::from("bad string attribute"))?;
    loc.new_attr::<hdf5::types::VarLenUnicode>()
        .create(name)?
        .write_scalar(&v)
}

/// Read a whole dataset or attribute, refusing one whose shape claims more
/// data than its file holds: on a corrupt header the plain read would try to
/// allocate without bound and abort (found by `fuzz/run`). splat writes no
/// compressed data, so none of its arrays can be larger than its file.
pub fn read_all<T: hdf5::H5Type>(c: &hdf5::Container, file_bytes: u64) -> H5Result<Vec<T>> {
    let space = c.space()?;
    // HDF5 converts through a buffer sized by the file's element type, which
    // a corrupt header can make huge even when the shape is small or empty
    // (a 5 KB checkpoint whose f64 claimed 1 GB elements made each read
    // allocate 1 GB, found by fuzz/run's checkpoint_guarded). splat writes
    // numbers of at most 8 bytes (flags as u8 are read as f64, so smaller
    // is allowed), so a wider element is damage.
    let file_element = c.dtype()?.size();
    let widest = std::mem::size_of::<T>().max(8);
    if file_element > widest {
        return Err(hdf5::Error::from(
            format!(
                "'{}' has {file_element}-byte elements; splat writes at most {widest}",
                c.name()
            )
            .as_str(),
        ));
    }
    let element = std::mem::size_of::<T>().max(file_element);
    let bytes = space
        .shape()
        .iter()
        .try_fold(element as u128, |n, &d| n.checked_mul(d as u128));
    match bytes {
        Some(b) if b <= file_bytes as u128 => c.read_raw::<T>(),
        _ => Err(hdf5::Error::from(
            format!(
                "'{}' has shape {:?}, more data than its {file_bytes}-byte file holds",
                c.name(),
                space.shape()
            )
            .as_str(),
        )),
    }
}

/// The length of a file, for `read_all`.
pub fn file_len(path: &Path) -> H5Result<u64> {
    std::fs::metadata(path)
        .map(|m| m.len())
        .map_err(|e| hdf5::Error::from(format!("{}: {e}", path.display()).as_str()))
}

fn f64_attr(loc: &hdf5::Location, name: &str, value: f64) -> H5Result<()> {
    loc.new_attr::<f64>().create(name)?.write_scalar(&value)
}

fn write_vec3(g: &hdf5::Group, name: &str, v: &[[f64; 3]]) -> H5Result<()> {
    let flat: Vec<f64> = v.iter().flatten().copied().collect();
    g.new_dataset::<f64>()
        .shape((v.len(), 3))
        .create(name)?
        .write_raw(&flat[..])
}

fn write_f64(g: &hdf5::Group, name: &str, v: &[f64]) -> H5Result<()> {
    g.new_dataset::<f64>()
        .shape(v.len())
        .create(name)?
        .write_raw(v)
}

fn write_u8(g: &hdf5::Group, name: &str, v: impl Iterator<Item = bool>) -> H5Result<()> {
    let b: Vec<u8> = v.map(u8::from).collect();
    g.new_dataset::<u8>()
        .shape(b.len())
        .create(name)?
        .write_raw(&b[..])
}

impl FieldWriter {
    /// Create `dir/fields.h5.partial` and write the mesh (or the particles' fixed data).
    pub fn create(dir: &Path, case: &str, snap: &Snapshot) -> H5Result<Self> {
        let final_path = dir.join("fields.h5");
        let partial = dir.join("fields.h5.partial");
        let file = hdf5::File::create(&partial)?;
        str_attr(&file, "splat_version", env!("CARGO_PKG_VERSION"))?;
        str_attr(&file, "case", case)?;
        str_attr(&file, "units", "SI (m, s, kg, K, Pa)")?;
        str_attr(&file, "status", "running")?;
        let (nodes, cells, k) = match snap {
            Snapshot::Fe(f) => write_mesh(&file, f)?,
            Snapshot::Sph(p) => {
                // The primaries for LAMMPS `pair granular` (validation/).
                super::lammps::write(dir, case, p)
                    .map_err(|e| hdf5::Error::from(e.to_string().as_str()))?;
                write_particles(&file, p)?
            }
        };
        file.create_group("frames")?;
        Ok(FieldWriter {
            file,
            partial,
            final_path,
            frames: Vec::new(),
            nodes,
            cells,
            nodes_per_cell: k,
            substrate: None,
        })
    }

    /// Add the FE substrate the particles land on (state 2): its mesh under
    /// `/substrate/mesh`, as `/mesh` is written for an FE run. Call before
    /// the first frame; every frame then needs `write_substrate_frame`.
    pub fn add_substrate(&mut self, f: &Fields) -> H5Result<()> {
        let g = self.file.create_group("substrate")?;
        let (nodes, cells, _) = write_mesh(&g, f)?;
        self.substrate = Some((nodes, cells));
        Ok(())
    }

    /// `reopen` for a resume: the reopen is first tried on a copy in a child
    /// process (crate::isolate), so a crafted file cannot crash the run.
    pub fn reopen_checked(dir: &Path, keep: usize) -> Result<Self, String> {
        let partial = dir.join("fields.h5.partial");
        let trial_dir = dir.join(".reopen-trial");
        let named = |e: String| format!("{}: {e}", partial.display());
        let trial =
            crate::isolate::trial_read(&partial, crate::isolate::untrusted(&partial), || {
                std::fs::create_dir_all(&trial_dir).map_err(|e| named(e.to_string()))?;
                std::fs::copy(&partial, trial_dir.join("fields.h5.partial"))
                    .map_err(|e| named(e.to_string()))?;
                Self::reopen(&trial_dir, keep)
                    .map(|_| ())
                    .map_err(|e| named(e.to_string()))
            });
        let _ = std::fs::remove_dir_all(&trial_dir);
        trial?;
        Self::reopen(dir, keep).map_err(|e| named(e.to_string()))
    }

    /// Reopen a partial file to continue a run: frames from `keep` on (written
    /// after the checkpoint) are removed.
    pub fn reopen(dir: &Path, keep: usize) -> H5Result<Self> {
        let final_path = dir.join("fields.h5");
        let partial = dir.join("fields.h5.partial");
        let file = hdf5::File::open_rw(&partial)?;
        let frames_g = file.group("frames")?;
        let mut names = frames_g.member_names()?;
        names.sort();
        if names.len() < keep {
            return Err(hdf5::Error::from(
                format!(
                    "it holds {} frames, the checkpoint expects {keep}",
                    names.len()
                )
                .as_str(),
            ));
        }
        for extra in &names[keep..] {
            frames_g.unlink(extra)?;
        }
        let mut frames = Vec::new();
        for n in &names[..keep] {
            let t: f64 = frames_g.group(n)?.attr("time")?.read_scalar()?;
            frames.push((n.clone(), t));
        }
        // FE: the mesh; SPH: the particles, one vertex each (as `create` wrote them).
        let (nodes, cells, nodes_per_cell) = if file.link_exists("mesh") {
            mesh_shape(&file, "mesh")?
        } else {
            let mass = file.group("particles")?.dataset("mass")?.shape();
            match mass.as_slice() {
                &[n] => (n, n, 1),
                _ => return Err(bad_shape("particles/mass", &mass)),
            }
        };
        let substrate = if file.link_exists("substrate") {
            match mesh_shape(&file, "substrate/mesh")? {
                (n, e, 8) => Some((n, e)),
                (_, e, k) => return Err(bad_shape("substrate/mesh/cells", &[e, k])),
            }
        } else {
            None
        };
        Ok(FieldWriter {
            file,
            partial,
            final_path,
            frames,
            nodes,
            cells,
            nodes_per_cell,
            substrate,
        })
    }

    /// Push everything written so far to disk (before a checkpoint).
    pub fn flush(&self) -> H5Result<()> {
        self.file.flush()
    }

    pub fn write_frame(&mut self, snap: &Snapshot) -> H5Result<()> {
        let name = format!("{:06}", self.frames.len());
        let g = self.file.group("frames")?.create_group(&name)?;
        f64_attr(&g, "time", snap.time())?;
        g.new_attr::<u64>()
            .create("step")?
            .write_scalar(&snap.step())?;
        match snap {
            Snapshot::Fe(f) => write_fe_frame(&g, f)?,
            Snapshot::Sph(p) => write_sph_frame(&g, p)?,
        }
        self.frames.push((name, snap.time()));
        Ok(())
    }

    /// The substrate's fields in the frame just written.
    pub fn write_substrate_frame(&mut self, f: &Fields) -> H5Result<()> {
        let (Some((nodes, cells)), Some((name, _))) = (self.substrate, self.frames.last()) else {
            return Err(hdf5::Error::from("no substrate or no frame to add it to"));
        };
        if f.coords.len() != nodes || f.eps_p.len() != cells {
            return Err(hdf5::Error::from("the substrate changed its mesh"));
        }
        let g = self
            .file
            .group("frames")?
            .group(name)?
            .create_group("substrate")?;
        write_fe_frame(&g, f)
    }

    /// Close the file, mark its status, rename it into place and write the XDMF index.
    pub fn finish(self, status: &str) -> H5Result<PathBuf> {
        let file = self.file;
        file.attr("status")?.write_scalar(
            &status
                .parse::<hdf5::types::VarLenUnicode>()
                .map_err(|_| hdf5::Error::from("bad status"))?,
        )?;
        file.flush()?;
        file.close()?;
        std::fs::rename(&self.partial, &self.final_path)
            .map_err(|e| hdf5::Error::from(e.to_string().as_str()))?;
        let xdmf = super::xdmf::render(
            &self.frames,
            self.nodes,
            self.cells,
            self.nodes_per_cell,
            self.substrate,
        );
        let xdmf_path = self.final_path.with_extension("xdmf");
        super::write_atomic(&xdmf_path, xdmf.as_bytes())
            .map_err(|e| hdf5::Error::from(e.to_string().as_str()))?;
        Ok(self.final_path)
    }
}

fn bad_shape(name: &str, shape: &[usize]) -> hdf5::Error {
    hdf5::Error::from(format!("'{name}' has shape {shape:?}").as_str())
}

/// (nodes, cells, nodes per cell) of the mesh group at `path`, as
/// [`write_mesh`] wrote it.
fn mesh_shape(file: &hdf5::File, path: &str) -> H5Result<(usize, usize, usize)> {
    let mesh = file.group(path)?;
    let cells = mesh.dataset("cells")?.shape();
    let coords = mesh.dataset("coords0")?.shape();
    match (cells.as_slice(), coords.as_slice()) {
        (&[e, k], &[n, 3]) => Ok((n, e, k)),
        (&[_, _], _) => Err(bad_shape(&format!("{path}/coords0"), &coords)),
        _ => Err(bad_shape(&format!("{path}/cells"), &cells)),
    }
}

/// The FE mesh in `file` (the file or the substrate's group): returns
/// (nodes, cells, nodes per cell).
fn write_mesh(file: &hdf5::Group, f: &Fields) -> H5Result<(usize, usize, usize)> {
    let kind = f.kind.unwrap_or(CellKind::Hex8);
    let k = if kind == CellKind::Hex8 { 8 } else { 4 };
    str_attr(
        file,
        "cell_kind",
        if k == 8 {
            "hex8"
        } else {
            "axisymmetric_quad4 (r, z)"
        },
    )?;
    let mesh = file.create_group("mesh")?;
    write_vec3(&mesh, "coords0", &f.coords0)?;
    let cells: Vec<u32> = f.cells.iter().flat_map(|c| c[..k].to_vec()).collect();
    mesh.new_dataset::<u32>()
        .shape((f.cells.len(), k))
        .create("cells")?
        .write_raw(&cells[..])?;
    mesh.new_dataset::<u32>()
        .shape(f.cell_body.len())
        .create("cell_body")?
        .write_raw(&f.cell_body[..])?;
    mesh.new_dataset::<u32>()
        .shape(f.node_body.len())
        .create("node_body")?
        .write_raw(&f.node_body[..])?;
    Ok((f.coords0.len(), f.cells.len(), k))
}

/// SPH particles: `/particles/{mass, body, primary, material, radius, coords0}`;
/// returns (particles, particles, 1) so XDMF shows them as a polyvertex set.
fn write_particles(file: &hdf5::File, p: &ParticleFields) -> H5Result<(usize, usize, usize)> {
    str_attr(file, "cell_kind", "sph_particles")?;
    let g = file.create_group("particles")?;
    write_f64(&g, "mass", &p.mass)?;
    write_f64(&g, "radius", &p.radius)?;
    write_f64(&g, "spacing", &p.spacing)?;
    write_vec3(&g, "coords0", &p.positions)?;
    for (name, v) in [
        ("body", &p.body),
        ("primary", &p.primary),
        ("material", &p.material),
    ] {
        g.new_dataset::<u32>()
            .shape(v.len())
            .create(name)?
            .write_raw(&v[..])?;
    }
    let n = p.positions.len();
    Ok((n, n, 1))
}

fn write_fe_frame(g: &hdf5::Group, f: &Fields) -> H5Result<()> {
    write_vec3(g, "coords", &f.coords)?;
    let disp: Vec<[f64; 3]> = f
        .coords
        .iter()
        .zip(&f.coords0)
        .map(|(x, x0)| [x[0] - x0[0], x[1] - x0[1], x[2] - x0[2]])
        .collect();
    write_vec3(g, "displacement", &disp)?;
    write_vec3(g, "velocity", &f.velocity)?;
    write_u8(g, "node_contact", f.node_contact.iter().copied())?;
    write_f64(g, "eps_p", &f.eps_p)?;
    write_f64(g, "temperature", &f.temperature)?;
    write_f64(g, "damage", &f.damage)?;
    write_f64(g, "pressure", &f.pressure)?;
    write_f64(g, "von_mises", &f.von_mises)?;
    write_u8(g, "eroded", f.eroded.iter().copied())?;
    let retired = (0..f.eroded.len()).map(|e| f.retired.get(e).copied().unwrap_or(false));
    write_u8(g, "retired", retired)
}

fn write_sph_frame(g: &hdf5::Group, p: &ParticleFields) -> H5Result<()> {
    write_vec3(g, "coords", &p.positions)?;
    write_vec3(g, "velocity", &p.velocity)?;
    write_f64(g, "density", &p.density)?;
    write_f64(g, "eps_p", &p.eps_p)?;
    write_f64(g, "temperature", &p.temperature)?;
    write_f64(g, "damage", &p.damage)?;
    write_f64(g, "pressure", &p.pressure)?;
    write_f64(g, "von_mises", &p.von_mises)?;
    // Particles taken out by erode_on_failure, as `eroded` is for elements.
    write_u8(g, "eroded", p.active.iter().map(|&a| !a))
}

/// Read the named frame datasets back (for tests, replay and comparisons).
pub fn read_frame_f64(path: &Path, frame: usize, name: &str) -> H5Result<Vec<f64>> {
    let file = hdf5::File::open(path)?;
    let d = file
        .group("frames")?
        .group(&format!("{frame:06}"))?
        .dataset(name)?;
    read_all::<f64>(&d, file_len(path)?)
}

/// Number of frames in a fields.h5.
pub fn frame_count(path: &Path) -> H5Result<usize> {
    let file = hdf5::File::open(path)?;
    Ok(file.group("frames")?.member_names()?.len())
}
