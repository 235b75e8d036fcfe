//! The handshake map: consistent interpolation parent → points through the
//! FE shape functions, and its transpose (conservative) points → parent.

use crate::participant::{CouplingError, Stencil};

/// Compressed stencils of all handshake points over a compact node list.
#[derive(Debug, Clone, PartialEq)]
pub struct HandshakeMap {
    /// Parent nodes touched by any stencil, increasing.
    pub nodes: Vec<u32>,
    /// Per point: (index into `nodes`, weight), non-zero weights only.
    pub entries: Vec<Vec<(u32, f64)>>,
}

impl HandshakeMap {
    /// Build from parent stencils; fails naming the first point outside.
    pub fn new(stencils: &[Option<Stencil>], points: &[[f64; 3]]) -> Result<Self, CouplingError> {
        let mut nodes: Vec<u32> = Vec::new();
        for (i, s) in stencils.iter().enumerate() {
            let s = s.ok_or(CouplingError::Outside {
                point: i,
                position: points[i],
            })?;
            for k in 0..8 {
                if s.weights[k] != 0.0 {
                    nodes.push(s.nodes[k]);
                }
            }
        }
        nodes.sort_unstable();
        nodes.dedup();
        let entries = stencils
            .iter()
            .map(|s| {
                let s = s.unwrap();
                let mut e: Vec<(u32, f64)> = (0..8)
                    .filter(|&k| s.weights[k] != 0.0)
                    .map(|k| {
                        (
                            nodes.binary_search(&s.nodes[k]).unwrap() as u32,
                            s.weights[k],
                        )
                    })
                    .collect();
                // Renormalise so Σ N = 1 to round-off (totals of the transpose).
                let sum: f64 = e.iter().map(|p| p.1).sum();
                for p in &mut e {
                    p.1 /= sum;
                }
                e
            })
            .collect();
        Ok(HandshakeMap { nodes, entries })
    }

    pub fn points(&self) -> usize {
        self.entries.len()
    }

    /// Consistent map: `out[i] = Σ_a N_a(X_i) node[a]`, `dim` values per entry.
    pub fn interpolate(&self, node_values: &[f64], dim: usize, out: &mut Vec<f64>) {
        out.clear();
        out.resize(self.points() * dim, 0.0);
        for (i, e) in self.entries.iter().enumerate() {
            for &(a, w) in e {
                for c in 0..dim {
                    out[i * dim + c] += w * node_values[a as usize * dim + c];
                }
            }
        }
    }

    /// Conservative (transpose) map: `out[a] = Σ_i N_a(X_i) point[i]`. In
    /// fixed point order, so the result does not depend on threads. The
    /// total over nodes equals the total over points to round-off because
    /// every stencil is a partition of unity.
    pub fn spread(&self, point_values: &[f64], dim: usize, out: &mut Vec<f64>) {
        out.clear();
        out.resize(self.nodes.len() * dim, 0.0);
        for (i, e) in self.entries.iter().enumerate() {
            for &(a, w) in e {
                for c in 0..dim {
                    out[a as usize * dim + c] += w * point_values[i * dim + c];
                }
            }
        }
    }
}
