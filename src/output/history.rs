//! history.csv: energies, metrics and probe histories, one row per sample.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

pub struct History {
    out: BufWriter<std::fs::File>,
    partial: PathBuf,
    final_path: PathBuf,
    columns: usize,
}

impl History {
    pub fn create(dir: &Path, columns: &[String]) -> std::io::Result<Self> {
        let final_path = dir.join("history.csv");
        let partial = dir.join("history.csv.partial");
        let mut out = BufWriter::new(std::fs::File::create(&partial)?);
        writeln!(out, "{}", columns.join(","))?;
        Ok(History {
            out,
            partial,
            final_path,
            columns: columns.len(),
        })
    }

    pub fn row(&mut self, values: &[f64]) -> std::io::Result<()> {
        debug_assert_eq!(values.len(), self.columns);
        let line: Vec<String> = values.iter().map(|v| format!("{v:.9e}")).collect();
        writeln!(self.out, "{}", line.join(","))
    }

    pub fn finish(mut self) -> std::io::Result<()> {
        self.out.flush()?;
        self.out.get_ref().sync_all()?;
        std::fs::rename(&self.partial, &self.final_path)
    }
}
