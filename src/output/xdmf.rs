//! fields.xdmf: a temporal collection that points into fields.h5, so
//! ParaView opens a run directly.

pub fn render(
    frames: &[(String, f64)],
    nodes: usize,
    cells: usize,
    nodes_per_cell: usize,
) -> String {
    if nodes_per_cell == 1 {
        return render_particles(frames, nodes);
    }
    let topo = if nodes_per_cell == 8 {
        "Hexahedron"
    } else {
        "Quadrilateral"
    };
    let mut s = String::from(
        "<?xml version=\"1.0\" ?>\n<Xdmf Version=\"3.0\">\n<Domain>\n<Grid Name=\"run\" GridType=\"Collection\" CollectionType=\"Temporal\">\n",
    );
    let cell_fields = ["eps_p", "temperature", "damage", "pressure", "von_mises"];
    for (name, time) in frames {
        s += &format!(
            "<Grid Name=\"frame{name}\" GridType=\"Uniform\">\n<Time Value=\"{time:e}\"/>\n"
        );
        s += &format!(
            "<Topology TopologyType=\"{topo}\" NumberOfElements=\"{cells}\">\n<DataItem Dimensions=\"{cells} {nodes_per_cell}\" NumberType=\"UInt\" Precision=\"4\" Format=\"HDF\">fields.h5:/mesh/cells</DataItem>\n</Topology>\n"
        );
        s += &format!(
            "<Geometry GeometryType=\"XYZ\">\n<DataItem Dimensions=\"{nodes} 3\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">fields.h5:/frames/{name}/coords</DataItem>\n</Geometry>\n"
        );
        for v in ["displacement", "velocity"] {
            s += &format!(
                "<Attribute Name=\"{v}\" AttributeType=\"Vector\" Center=\"Node\">\n<DataItem Dimensions=\"{nodes} 3\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">fields.h5:/frames/{name}/{v}</DataItem>\n</Attribute>\n"
            );
        }
        for v in cell_fields {
            s += &format!(
                "<Attribute Name=\"{v}\" AttributeType=\"Scalar\" Center=\"Cell\">\n<DataItem Dimensions=\"{cells}\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">fields.h5:/frames/{name}/{v}</DataItem>\n</Attribute>\n"
            );
        }
        for v in ["eroded", "retired"] {
            s += &format!(
                "<Attribute Name=\"{v}\" AttributeType=\"Scalar\" Center=\"Cell\">\n<DataItem Dimensions=\"{cells}\" NumberType=\"UChar\" Precision=\"1\" Format=\"HDF\">fields.h5:/frames/{name}/{v}</DataItem>\n</Attribute>\n"
            );
        }
        s += "</Grid>\n";
    }
    s += "</Grid>\n</Domain>\n</Xdmf>\n";
    s
}

/// SPH particles: a polyvertex set per frame with point data.
fn render_particles(frames: &[(String, f64)], n: usize) -> String {
    let mut s = String::from(
        "<?xml version=\"1.0\" ?>\n<Xdmf Version=\"3.0\">\n<Domain>\n<Grid Name=\"run\" GridType=\"Collection\" CollectionType=\"Temporal\">\n",
    );
    for (name, time) in frames {
        s += &format!(
            "<Grid Name=\"frame{name}\" GridType=\"Uniform\">\n<Time Value=\"{time:e}\"/>\n"
        );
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
    }
    s += "</Grid>\n</Domain>\n</Xdmf>\n";
    s
}
