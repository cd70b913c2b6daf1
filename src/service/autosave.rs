//! Autosave: every scene written to `[snapshots] dir` every `every_seconds` (and once more at
//! shutdown), each file replaced atomically, so a crash loses at most that interval; at start
//! the daemon can restore the scenes it finds there under their own ids.
//!
//! A file that is refused (damaged, cut short, of a newer format, a state that does not fit
//! its scene) is renamed `….swpsnap.refused` with the reason logged, and the daemon starts
//! without it: it is kept for a person to look at and not tried again. One that could not be
//! restored here and now (over a limit of this config, no GPU) is logged and left in place.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use serde::Deserialize;

use super::error::ServiceError;
use super::registry::Registry;
use super::worker::Command;
use crate::snapshot::file::{write_atomically, EXTENSION};
use crate::snapshot::{Snapshot, SnapshotError};
use crate::solver::BackendChoice;
use crate::world::WorldError;

/// `[snapshots]` in `swpd.toml`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SnapshotSettings {
    /// Folder the scenes are saved in, one `SCENE_ID.swpsnap` each; unset: no autosave.
    pub dir: Option<PathBuf>,
    /// Seconds between autosaves. Default 60.
    pub every_seconds: f64,
    /// Restore the scenes found in `dir` at start. Default false.
    pub restore: bool,
}

impl Default for SnapshotSettings {
    fn default() -> SnapshotSettings {
        SnapshotSettings { dir: None, every_seconds: 60.0, restore: false }
    }
}

impl SnapshotSettings {
    /// Refuses an interval that is not a positive number of seconds, and `restore` without a
    /// folder.
    pub fn check(&self) -> Result<(), String> {
        let s = self.every_seconds;
        if !(s.is_finite() && s > 0.0 && s <= 1e9) {
            return Err(format!("snapshots.every_seconds must be a positive number of seconds up to 1e9, got {s}"));
        }
        if self.restore && self.dir.is_none() {
            return Err("snapshots.restore needs snapshots.dir, the folder to restore from".into());
        }
        Ok(())
    }

    /// The file scene `id` is autosaved to, where autosave is on.
    pub fn path_of(&self, id: &str) -> Option<PathBuf> {
        self.dir.as_ref().map(|d| d.join(format!("{id}.{EXTENSION}")))
    }
}

/// Saves every scene every `every_seconds` until `stopping` turns true. Nothing to do where
/// autosave is off.
pub async fn run(registry: Arc<Registry>, mut stopping: tokio::sync::watch::Receiver<bool>) {
    let settings = registry.config().snapshots.clone();
    if settings.dir.is_none() {
        return;
    }
    let every = Duration::from_secs_f64(settings.every_seconds);
    loop {
        tokio::select! {
            _ = tokio::time::sleep(every) => {}
            _ = stopping.wait_for(|s| *s) => return,
        }
        // A pass under way when the drain starts is given up (each file is whole either way):
        // the drain's own pass saves every scene.
        tokio::select! {
            _ = save_all(&registry) => {}
            _ = stopping.wait_for(|s| *s) => return,
        }
    }
}

/// Saves every scene to its file; returns how many were written. A scene that cannot be saved
/// (deleted meanwhile, its device failed) or a file that cannot be written is logged and the
/// others are saved all the same.
pub async fn save_all(registry: &Registry) -> usize {
    let mut written = 0;
    for summary in registry.list() {
        let Some(path) = registry.config().snapshots.path_of(&summary.id) else { return 0 };
        match save_one(registry, &summary.id, path).await {
            Ok(()) => written += 1,
            Err(e) => tracing::warn!(scene = %summary.id, "autosave failed: {e}"),
        }
    }
    written
}

async fn save_one(registry: &Registry, id: &str, path: PathBuf) -> Result<(), String> {
    let scene = registry.get(id).map_err(|e| e.to_string())?;
    // Held until the file is written: a DeleteScene removes the file only after it.
    let permit = registry.snapshot_permit().await;
    // A scene whose queue is full is asked again for a while rather than left unsaved.
    let mut tries = 0;
    let snapshot = loop {
        match scene.ask(Command::Save).await {
            Err(ServiceError::QueueFull(_)) if tries < 100 => {
                tries += 1;
                tokio::time::sleep(Duration::from_millis(10)).await;
            }
            r => break r.map_err(|e| e.to_string())?,
        }
    };
    let time = snapshot.time;
    let write = move || {
        let _permit = permit;
        let bytes = snapshot.encode().map_err(|e| e.to_string())?;
        write_atomically(&path, &bytes).map_err(|e| e.to_string())
    };
    tokio::task::spawn_blocking(write).await.map_err(|e| e.to_string())??;
    tracing::debug!(scene = %id, time, "autosaved");
    Ok(())
}

/// Removes scene `id`'s autosave file, where autosave is on: a deleted scene must not come back
/// at the next start.
pub fn forget(settings: &SnapshotSettings, id: &str) {
    if let Some(path) = settings.path_of(id) {
        match std::fs::remove_file(&path) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => tracing::warn!(scene = %id, "removing {}: {e}", path.display()),
        }
    }
}

/// What restoring one file came to.
#[derive(Debug)]
pub struct Restored {
    /// The file.
    pub path: PathBuf,
    /// The scene's id, or why the file was not restored.
    pub outcome: Result<String, NotRestored>,
}

/// Restores every `*.swpsnap` in `[snapshots] dir`, in name order, each under its file's stem
/// as its id, in the mode it was saved in. Refused files are renamed `.refused`; none stops the
/// others or the daemon.
pub async fn restore_all(registry: &Arc<Registry>) -> Vec<Restored> {
    let Some(dir) = registry.config().snapshots.dir.clone() else { return Vec::new() };
    let mut paths = match snapshot_files(&dir) {
        Ok(p) => p,
        Err(e) => {
            tracing::error!("restoring from {}: {e}", dir.display());
            return Vec::new();
        }
    };
    paths.sort();
    let mut out = Vec::new();
    for path in paths {
        let outcome = restore_one(registry, &path).await;
        match &outcome {
            Ok(id) => tracing::info!(scene = %id, "restored from {}", path.display()),
            Err(NotRestored::Failed(e)) => {
                tracing::error!("{} not restored, left for the next start: {e}", path.display())
            }
            Err(NotRestored::Refused(e)) => {
                tracing::error!("{} refused and put aside: {e}", path.display());
                let mut aside = path.clone().into_os_string();
                aside.push(".refused");
                if let Err(e) = std::fs::rename(&path, &aside) {
                    tracing::warn!("renaming {} aside: {e}", path.display());
                }
            }
        }
        out.push(Restored { path, outcome });
    }
    out
}

/// What a daemon runs before it serves, where autosave is on: temporary files a crash left
/// mid-write removed, fresh ids moved past every snapshot in the folder (so a new scene never
/// overwrites one), and with `restore = true` [`restore_all`], logged. Returns the scenes
/// restored.
pub async fn restore_at_start(registry: &Arc<Registry>) -> usize {
    let Some(dir) = registry.config().snapshots.dir.clone() else { return 0 };
    if let Ok(entries) = std::fs::read_dir(&dir) {
        for path in entries.flatten().map(|e| e.path()) {
            let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default();
            if name.starts_with('.') && name.ends_with(".tmp") && name.contains(&format!(".{EXTENSION}.")) {
                let _ = std::fs::remove_file(&path);
            } else if let Some(stem) = name.split_once(&format!(".{EXTENSION}")).map(|(s, _)| s) {
                registry.reserve_id(stem);
            }
        }
    }
    if !registry.config().snapshots.restore {
        return 0;
    }
    let restored = restore_all(registry).await;
    let ok = restored.iter().filter(|r| r.outcome.is_ok()).count();
    tracing::info!(restored = ok, refused = restored.len() - ok, "scenes restored from snapshots");
    ok
}

fn snapshot_files(dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir)? {
        let path = entry?.path();
        if path.extension().is_some_and(|e| e == EXTENSION) && path.is_file() {
            out.push(path);
        }
    }
    Ok(out)
}

/// Why a file was not restored.
#[derive(Debug)]
pub enum NotRestored {
    /// The file itself is refused (damaged, of a newer format, a state that does not fit its
    /// scene): it is put aside.
    Refused(String),
    /// The file may be good but could not be restored here and now (a limit, no GPU, the
    /// file could not be read): it is left where it is for the next start.
    Failed(String),
}

impl std::fmt::Display for NotRestored {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            NotRestored::Refused(why) => write!(f, "refused: {why}"),
            NotRestored::Failed(why) => write!(f, "not restored: {why}"),
        }
    }
}

async fn restore_one(registry: &Arc<Registry>, path: &Path) -> Result<String, NotRestored> {
    use NotRestored::{Failed, Refused};
    let id = path.file_stem().and_then(|s| s.to_str()).ok_or(Refused("the file's name is not UTF-8".into()))?;
    let id = id.to_string();
    let limits = registry.snapshot_limits();
    let permit = registry.snapshot_permit().await;
    let read = {
        let path = path.to_path_buf();
        move || {
            let read = || -> Result<Snapshot, NotRestored> {
                let size = std::fs::metadata(&path).map_err(|e| Failed(e.to_string()))?.len();
                // Compressed, a snapshot is never much larger than its payload.
                if size > limits.max_bytes.saturating_add(limits.max_bytes >> 7).saturating_add(1 << 16) {
                    return Err(Failed(format!("{size} bytes is more than a snapshot within this daemon's limits")));
                }
                let bytes = std::fs::read(&path).map_err(|e| Failed(e.to_string()))?;
                Snapshot::decode(&bytes, &limits).map_err(|e| match e {
                    SnapshotError::TooLarge { .. } => Failed(e.to_string()),
                    e => Refused(e.to_string()),
                })
            };
            (read(), permit)
        }
    };
    let (snapshot, permit) = tokio::task::spawn_blocking(read).await.map_err(|e| Failed(e.to_string()))?;
    let created = registry.restore(snapshot?, String::new(), BackendChoice::Auto, None, Some(id), permit).await;
    created.map(|c| c.id).map_err(|e| match e {
        ServiceError::World(WorldError::Snapshot(_) | WorldError::Scene(_)) => Refused(e.to_string()),
        e => Failed(e.to_string()),
    })
}
