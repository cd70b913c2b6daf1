//! Another solver's runs of the study's cases, read from a CSV so they can be drawn beside
//! ours: `scripts/anuga_dambreak.py` writes one for ANUGA.

use std::path::{Path, PathBuf};

use super::Case;

/// Another solver's runs of the same cases (`scripts/anuga_dambreak.py` writes them): drawn
/// on the same panels as black squares.
#[derive(Debug, Clone, PartialEq)]
pub struct Reference {
    /// The case.
    pub case: Case,
    /// Which solver and resolution.
    pub label: String,
    /// Wall seconds per simulated second.
    pub cost: f64,
    /// Relative L1 height error.
    pub error: f64,
}

/// Why a reference file does not read.
#[derive(Debug, thiserror::Error)]
pub enum ReferenceError {
    /// The file could not be read.
    #[error("reading {path}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The file has no header line.
    #[error("{path}: an empty reference file")]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// The header lacks a column the plot needs.
    #[error("{path}: no column {column}")]
    NoColumn {
        /// The file.
        path: PathBuf,
        /// The column.
        column: &'static str,
    },
    /// A row lacks a field, has a number that does not parse or names no case.
    #[error("{path} line {line}: {text:?}")]
    BadRow {
        /// The file.
        path: PathBuf,
        /// Its line number, from 1.
        line: usize,
        /// The line.
        text: String,
    },
}

/// Reads a reference CSV with the columns `case`, `solver`, `dx`, `wall_per_sim_second`, `l1`
/// (in any order, others ignored; blank lines skipped).
pub fn read_reference(path: &Path) -> Result<Vec<Reference>, ReferenceError> {
    let text =
        std::fs::read_to_string(path).map_err(|source| ReferenceError::Read { path: path.to_path_buf(), source })?;
    let mut lines = text.lines();
    let header: Vec<&str> =
        lines.next().ok_or_else(|| ReferenceError::Empty { path: path.to_path_buf() })?.split(',').collect();
    let col = |column: &'static str| {
        header
            .iter()
            .position(|h| *h == column)
            .ok_or_else(|| ReferenceError::NoColumn { path: path.to_path_buf(), column })
    };
    let (case, solver, dx, cost, l1) =
        (col("case")?, col("solver")?, col("dx")?, col("wall_per_sim_second")?, col("l1")?);
    lines
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, line)| {
            let f: Vec<&str> = line.split(',').collect();
            let bad = || ReferenceError::BadRow { path: path.to_path_buf(), line: i + 2, text: line.to_string() };
            let field = |k: usize| f.get(k).copied().ok_or_else(bad);
            let number = |k: usize| field(k)?.parse::<f64>().map_err(|_| bad());
            Ok(Reference {
                case: Case::from_name(field(case)?).ok_or_else(bad)?,
                label: format!("{} dx={}", field(solver)?, field(dx)?),
                cost: number(cost)?,
                error: number(l1)?,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reference_file_reads_by_column_name_and_a_bad_row_names_its_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ref.csv");
        std::fs::write(&path, "l1,case,dx,solver,wall_per_sim_second\n0.01,ritter,0.02,anuga,2.5\n\n").unwrap();
        let refs = read_reference(&path).unwrap();
        assert_eq!(refs, [Reference { case: Case::Ritter, label: "anuga dx=0.02".into(), cost: 2.5, error: 0.01 }]);
        std::fs::write(&path, "case,solver,dx,wall_per_sim_second,l1\n\nnope,a,1,2,3\n").unwrap();
        assert!(matches!(read_reference(&path), Err(ReferenceError::BadRow { line: 3, .. })));
        std::fs::write(&path, "case,solver,dx,l1\n").unwrap();
        assert!(matches!(read_reference(&path), Err(ReferenceError::NoColumn { column: "wall_per_sim_second", .. })));
    }
}
