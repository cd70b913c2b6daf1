//! What `swp simulate` writes: `heights.npy`, `particles.npy`, `objects.json`, `meta.json`
//! and, for a scene with terrain, `terrain.npy` (the bed at the same cells), all or nothing.
//!
//! Files are written into a fresh sibling folder and moved into place only when all of them
//! are complete, so a failed or interrupted run never leaves a half-written output behind.

use std::fs;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::field::{write_npy_f32, HeightField, NpyError};
use crate::solver::objects::ObjectState;
use crate::solver::{Diagnostics, ParticleRecord, PassStat};

/// Output could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The output path exists and is not a folder.
    #[error("output path {0} exists and is not a directory")]
    NotADirectory(PathBuf),
    /// A file system operation failed.
    #[error("writing {path}")]
    Io {
        /// What was being written.
        path: PathBuf,
        /// Why it failed.
        source: std::io::Error,
    },
    /// An array did not encode.
    #[error(transparent)]
    Npy(#[from] NpyError),
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> OutputError + '_ {
    move |source| OutputError::Io { path: path.to_path_buf(), source }
}

/// `meta.json`: how to read the arrays and what the run did.
#[derive(Debug, Clone, Serialize)]
pub struct Meta {
    /// World position of the height field's lower-left corner, m.
    pub origin: [f64; 2],
    /// Height-field cell size, m; cell centres at `origin + (i + ½)·cell`.
    pub cell: f64,
    /// Columns of `heights.npy`.
    pub nx: usize,
    /// Rows of `heights.npy`.
    pub ny: usize,
    /// Simulated time, s.
    pub time: f64,
    /// Steps taken.
    pub steps: u64,
    /// Water particles (rows of `particles.npy`).
    pub particles: usize,
    /// `Σ V_j` of the water still in the domain, m³.
    pub total_volume: f64,
    /// Volume that left through open boundaries, m³.
    pub outflow_volume: f64,
    /// Wall time of the simulation, s.
    pub wall_seconds: f64,
    /// Per-pass run counts and times.
    pub passes: Vec<PassStat>,
    /// Whether the passes' times are measured: always on the CPU; on the GPU with
    /// `--pass-times` where the adapter has timestamps (otherwise their seconds are 0).
    pub pass_times: bool,
    /// `"cpu"` or `"gpu"`.
    pub backend: &'static str,
    /// Device.
    pub adapter: String,
    /// Kind of device ([`crate::solver::BackendInfo::adapter_type`]).
    pub adapter_type: &'static str,
    /// Smallest step taken, s.
    pub dt_min: f64,
    /// Largest step taken, s.
    pub dt_max: f64,
    /// Columns of `particles.npy`.
    pub particle_columns: [&'static str; 5],
    /// Whether `terrain.npy` holds the bed at the height field's cells (the scene has terrain);
    /// the free surface is `heights + terrain` where there is water.
    pub terrain: bool,
    /// Conservation totals at the end.
    pub diagnostics: Diagnostics,
}

/// Fails early (before any simulation) if `dir` cannot become the output folder.
pub fn check_out_dir(dir: &Path) -> Result<(), OutputError> {
    if dir.exists() && !dir.is_dir() {
        return Err(OutputError::NotADirectory(dir.to_path_buf()));
    }
    Ok(())
}

/// The files [`write_outputs`] writes.
const OUTPUTS: [&str; 5] = ["heights.npy", "particles.npy", "objects.json", "meta.json", "terrain.npy"];

/// What a run writes.
#[derive(Debug, Clone, Copy)]
pub struct Outputs<'a> {
    /// The height field (`heights.npy`).
    pub heights: &'a HeightField,
    /// The bed at the same cells, where the scene has terrain (`terrain.npy`).
    pub terrain: Option<&'a HeightField>,
    /// The particles (`particles.npy`).
    pub particles: &'a [ParticleRecord],
    /// Every object's state, in scene order (`objects.json`, a list: empty without objects).
    pub objects: &'a [ObjectState],
    /// `meta.json`.
    pub meta: &'a Meta,
}

/// Writes `out` into `dir` (created if missing) all at once. A `terrain.npy` of an earlier run
/// is removed when this one has none, so the folder never pairs a run with another's ground.
pub fn write_outputs(dir: &Path, out: &Outputs) -> Result<(), OutputError> {
    check_out_dir(dir)?;
    let parent = match dir.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    fs::create_dir_all(&parent).map_err(io(&parent))?;
    let name = dir.file_name().map_or("out".into(), |n| n.to_string_lossy().into_owned());
    let staging = parent.join(format!(".{name}.partial-{}", std::process::id()));
    let result = write_into(&staging, out).and_then(|()| move_into_place(&staging, dir));
    if staging.exists() {
        let _ = fs::remove_dir_all(&staging);
    }
    result
}

fn write_into(staging: &Path, out: &Outputs) -> Result<(), OutputError> {
    fs::create_dir_all(staging).map_err(io(staging))?;
    let file = |name: &str| -> Result<(PathBuf, BufWriter<fs::File>), OutputError> {
        let path = staging.join(name);
        let f = fs::File::create(&path).map_err(io(&path))?;
        Ok((path, BufWriter::new(f)))
    };
    for (name, field) in [("heights.npy", Some(out.heights)), ("terrain.npy", out.terrain)] {
        if let Some(field) = field {
            let (path, mut w) = file(name)?;
            write_npy_f32(&mut w, &[field.ny, field.nx], &field.data)?;
            w.flush().map_err(io(&path))?;
        }
    }
    let (path, mut w) = file("particles.npy")?;
    let flat: Vec<f32> = out.particles.iter().flatten().copied().collect();
    write_npy_f32(&mut w, &[out.particles.len(), 5], &flat)?;
    w.flush().map_err(io(&path))?;
    let json = |name: &str, value: &dyn erased::Json| -> Result<(), OutputError> {
        let (path, mut w) = file(name)?;
        value.write(&mut w).map_err(|e| OutputError::Io { path: path.clone(), source: e.into() })?;
        writeln!(w).and_then(|()| w.flush()).map_err(io(&path))
    };
    json("objects.json", &out.objects)?;
    json("meta.json", out.meta)?;
    Ok(())
}

/// Pretty JSON of any serialisable value behind one `dyn` (so one closure writes both files).
mod erased {
    pub trait Json {
        fn write(&self, w: &mut dyn std::io::Write) -> serde_json::Result<()>;
    }

    impl<T: serde::Serialize + ?Sized> Json for T {
        fn write(&self, w: &mut dyn std::io::Write) -> serde_json::Result<()> {
            serde_json::to_writer_pretty(w, self)
        }
    }
}

fn move_into_place(staging: &Path, dir: &Path) -> Result<(), OutputError> {
    if !dir.exists() {
        return fs::rename(staging, dir).map_err(io(dir));
    }
    for name in OUTPUTS {
        let (from, to) = (staging.join(name), dir.join(name));
        match from.exists() {
            true => fs::rename(from, &to).map_err(io(&to))?,
            false if to.exists() => fs::remove_file(&to).map_err(io(&to))?,
            false => {}
        }
    }
    Ok(())
}
