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

    /// Reopen a partial history to continue a run, keeping the header and `rows` rows.
    pub fn reopen(dir: &Path, rows: usize) -> std::io::Result<Self> {
        let final_path = dir.join("history.csv");
        let partial = dir.join("history.csv.partial");
        let text = std::fs::read_to_string(&partial)?;
        let lines: Vec<&str> = text.lines().collect();
        if lines.len() < rows + 1 {
            return Err(std::io::Error::other(format!(
                "it holds {} rows, the checkpoint expects {rows}",
                lines.len().saturating_sub(1)
            )));
        }
        let columns = lines[0].split(',').count();
        let kept = lines[..=rows].join("\n") + "\n";
        std::fs::write(&partial, kept)?;
        let out = BufWriter::new(std::fs::OpenOptions::new().append(true).open(&partial)?);
        Ok(History {
            out,
            partial,
            final_path,
            columns,
        })
    }

    pub fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()?;
        self.out.get_ref().sync_all()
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
