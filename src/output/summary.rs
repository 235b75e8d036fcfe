//! summary.json: the shape other issues and checks read.

use serde::Serialize;
use std::collections::BTreeMap;

#[derive(Debug, Clone, Serialize, Default)]
pub struct Cost {
    pub wall_s: f64,
    pub steps: u64,
    pub threads: usize,
    pub elements: usize,
    pub ns_per_element_cycle: f64,
    pub peak_rss_bytes: u64,
}

#[derive(Debug, Clone, Serialize, Default)]
pub struct EnergySummary {
    pub error_rel: f64,
    pub hourglass_over_internal: f64,
    pub account: micro::EnergyAccount,
}

#[derive(Debug, Clone, Serialize, Default)]
pub struct Summary {
    pub case: String,
    /// `running` while the run is alive, then `complete` or `failed`.
    pub status: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    pub metrics: BTreeMap<String, f64>,
    pub cost: Cost,
    pub energy: EnergySummary,
    /// The model plan (geometry, element counts, dt) the run used.
    pub plan: BTreeMap<String, String>,
}

impl Summary {
    pub fn write(&self, dir: &std::path::Path) -> std::io::Result<()> {
        let json = serde_json::to_string_pretty(self).map_err(std::io::Error::other)?;
        super::write_atomic(&dir.join("summary.json"), json.as_bytes())
    }
}

/// Peak resident memory of this process (VmHWM), bytes.
pub fn peak_rss_bytes() -> u64 {
    nano::bench::proc_status_bytes("VmHWM")
}
