//! fields.xdmf: a temporal collection that points into fields.h5, so
//! ParaView opens a run directly.

const HEAD: &str = "<?xml version=\"1.0\" ?>\n<Xdmf Version=\"3.0\">\n<Domain>\n<Grid Name=\"run\" GridType=\"Collection\" CollectionType=\"Temporal\">\n";
const TAIL: &str = "</Grid>\n</Domain>\n</Xdmf>\n";

/// The index of `frames` (name, time): an FE mesh of `nodes` and `cells`
/// of `nodes_per_cell`, or (1) particles; `substrate` (nodes, hex cells)
/// the FE block under the particles, shown beside them in each frame.
pub fn render(
    frames: &[(String, f64)],
    nodes: usize,
    cells: usize,
    nodes_per_cell: usize,
    substrate: Option<(usize, usize)>,
) -> String {
    let mut s = String::from(HEAD);
    for (name, time) in frames {
        let main = if nodes_per_cell == 1 {
            particle_grid(name, nodes)
        } else {
            let mesh = MeshRef {
                cells_path: "/mesh/cells",
                frame_path: format!("/frames/{name}"),
                nodes,
                cells,
                nodes_per_cell,
            };
            fe_grid(&format!("frame{name}"), &mesh)
        };
        let time = format!("<Time Value=\"{time:e}\"/>\n");
        match substrate {
            None => s += &main.replacen('\n', &format!("\n{time}"), 1),
            Some((nodes, cells)) => {
                let sub = MeshRef {
                    cells_path: "/substrate/mesh/cells",
                    frame_path: format!("/frames/{name}/substrate"),
                    nodes,
                    cells,
                    nodes_per_cell: 8,
                };
                s += &format!(
                    "<Grid Name=\"frame{name}\" GridType=\"Collection\" CollectionType=\"Spatial\">\n{time}"
                );
                s += &main;
                s += &fe_grid(&format!("substrate{name}"), &sub);
                s += "</Grid>\n";
            }
        }
    }
    s += TAIL;
    s
}

/// Where one frame of an FE mesh lives in fields.h5.
struct MeshRef<'a> {
    cells_path: &'a str,
    frame_path: String,
    nodes: usize,
    cells: usize,
    nodes_per_cell: usize,
}

fn fe_grid(grid: &str, m: &MeshRef) -> String {
    let (nodes, cells, k, frame) = (m.nodes, m.cells, m.nodes_per_cell, &m.frame_path);
    let topo = if k == 8 {
        "Hexahedron"
    } else {
        "Quadrilateral"
    };
    let mut s = format!("<Grid Name=\"{grid}\" GridType=\"Uniform\">\n");
    s += &format!(
        "<Topology TopologyType=\"{topo}\" NumberOfElements=\"{cells}\">\n<DataItem Dimensions=\"{cells} {k}\" NumberType=\"UInt\" Precision=\"4\" Format=\"HDF\">fields.h5:{}</DataItem>\n</Topology>\n",
        m.cells_path
    );
    s += &format!(
        "<Geometry GeometryType=\"XYZ\">\n<DataItem Dimensions=\"{nodes} 3\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">fields.h5:{frame}/coords</DataItem>\n</Geometry>\n"
    );
    for v in ["displacement", "velocity"] {
        s += &format!(
            "<Attribute Name=\"{v}\" AttributeType=\"Vector\" Center=\"Node\">\n<DataItem Dimensions=\"{nodes} 3\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">fields.h5:{frame}/{v}</DataItem>\n</Attribute>\n"
        );
    }
    for v in ["eps_p", "temperature", "damage", "pressure", "von_mises"] {
        s += &format!(
            "<Attribute Name=\"{v}\" AttributeType=\"Scalar\" Center=\"Cell\">\n<DataItem Dimensions=\"{cells}\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">fields.h5:{frame}/{v}</DataItem>\n</Attribute>\n"
        );
    }
    for v in ["eroded", "retired"] {
        s += &format!(
            "<Attribute Name=\"{v}\" AttributeType=\"Scalar\" Center=\"Cell\">\n<DataItem Dimensions=\"{cells}\" NumberType=\"UChar\" Precision=\"1\" Format=\"HDF\">fields.h5:{frame}/{v}</DataItem>\n</Attribute>\n"
        );
    }
    s += "</Grid>\n";
    s
}

/// SPH particles: a polyvertex set with point data.
fn particle_grid(name: &str, n: usize) -> String {
    let mut s = format!("<Grid Name=\"frame{name}\" GridType=\"Uniform\">\n");
    s += &format!("<Topology TopologyType=\"Polyvertex\" NumberOfElements=\"{n}\"/>\n");
    s += &format!(
        "<Geometry GeometryType=\"XYZ\">\n<DataItem Dimensions=\"{n} 3\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">fields.h5:/frames/{name}/coords</DataItem>\n</Geometry>\n"
    );
    s += &format!(
        "<Attribute Name=\"velocity\" AttributeType=\"Vector\" Center=\"Node\">\n<DataItem Dimensions=\"{n} 3\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">fields.h5:/frames/{name}/velocity</DataItem>\n</Attribute>\n"
    );
    for v in [
        "density",
        "eps_p",
        "temperature",
        "damage",
        "pressure",
        "von_mises",
    ] {
        s += &format!(
            "<Attribute Name=\"{v}\" AttributeType=\"Scalar\" Center=\"Node\">\n<DataItem Dimensions=\"{n}\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">fields.h5:/frames/{name}/{v}</DataItem>\n</Attribute>\n"
        );
    }
    s += "</Grid>\n";
    s
}
