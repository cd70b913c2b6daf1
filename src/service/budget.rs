//! What every scene of a daemon holds of one limit (particles, scenes), reserved before it is
//! used: the check and the count are one atomic step, so concurrent requests cannot pass a
//! limit together.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// A request that would pass one of the daemon's configured limits.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LimitError {
    /// A budget (particles, scenes) has too few left.
    #[error("{n} more {unit} would exceed the daemon's {key} = {limit} ({used} in use)")]
    Budget {
        /// What was asked for.
        n: u64,
        /// What is counted, plural.
        unit: &'static str,
        /// The config key that sets the limit.
        key: &'static str,
        /// The limit.
        limit: u64,
        /// In use when asked.
        used: u64,
    },
    /// A `SaveScene` reply larger than a message may be.
    #[error(
        "the snapshot is {bytes} bytes, more than limits.max_message_bytes = {limit}; raise it to save this scene"
    )]
    Snapshot {
        /// The snapshot's size.
        bytes: u64,
        /// `limits.max_message_bytes`.
        limit: u64,
    },
    /// Every stream place is taken.
    #[error("the daemon serves limits.max_streams = {limit} streams already")]
    Streams {
        /// `limits.max_streams`.
        limit: usize,
    },
    /// A polygon with more vertices than `limits.max_shape_vertices`.
    #[error("{field}: {n} vertices, more than limits.max_shape_vertices = {limit}")]
    ShapeVertices {
        /// The shape's field (`water[3].polygon`, `body.polygon`).
        field: String,
        /// Its vertices.
        n: usize,
        /// `limits.max_shape_vertices`.
        limit: usize,
    },
    /// A scene with more water bodies and objects than `limits.max_bodies`.
    #[error("{n} water bodies and objects in one scene would exceed limits.max_bodies = {limit}")]
    Bodies {
        /// Bodies and objects it would have.
        n: usize,
        /// `limits.max_bodies`.
        limit: usize,
    },
    /// Too many points in one `SampleHeights`.
    #[error("points: {n} points, more than limits.max_sample_points = {limit}")]
    SamplePoints {
        /// Points asked for.
        n: usize,
        /// `limits.max_sample_points`.
        limit: usize,
    },
    /// A frame wider than one GPU raster dispatch covers.
    #[error("{field}: {nx} × {ny} cells, more than {max} along a side")]
    FrameSide {
        /// The request field that set the size.
        field: &'static str,
        /// Columns.
        nx: usize,
        /// Rows.
        ny: usize,
        /// Most cells along a side.
        max: usize,
    },
    /// A heightmap with more cells than `limits.max_terrain_cells`.
    #[error("{field}: a heightmap of {nx} × {ny} cells, more than limits.max_terrain_cells = {limit}")]
    TerrainCells {
        /// The request field that set the size.
        field: &'static str,
        /// Columns.
        nx: u64,
        /// Rows.
        ny: u64,
        /// `limits.max_terrain_cells`.
        limit: usize,
    },
    /// A frame with more cells than `limits.max_frame_cells`.
    #[error("{field}: {nx} × {ny} cells, more than limits.max_frame_cells = {limit}")]
    FrameCells {
        /// The request field that set the size.
        field: &'static str,
        /// Columns.
        nx: usize,
        /// Rows.
        ny: usize,
        /// `limits.max_frame_cells`.
        limit: usize,
    },
}

/// One limit shared by every scene of a daemon.
#[derive(Debug)]
pub struct Budget {
    used: AtomicU64,
    limit: u64,
    /// The limit's config key, for errors: `limits.max_particles`.
    key: &'static str,
    /// What is counted, plural: `particles`.
    unit: &'static str,
}

/// Refuses a heightmap of `nx × ny` cells over `limit`, naming `field`.
pub fn check_terrain_cells(field: &'static str, nx: u64, ny: u64, limit: usize) -> Result<(), LimitError> {
    match nx as f64 * ny as f64 > limit as f64 {
        true => Err(LimitError::TerrainCells { field, nx, ny, limit }),
        false => Ok(()),
    }
}

impl Budget {
    /// A budget of `limit` of `unit`, set by the config key `key`.
    pub fn new(limit: u64, key: &'static str, unit: &'static str) -> Budget {
        Budget { used: AtomicU64::new(0), limit, key, unit }
    }

    /// Reserves `n`, or says how many are in use.
    pub fn reserve(&self, n: u64) -> Result<(), LimitError> {
        self.used
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |u| u.checked_add(n).filter(|&t| t <= self.limit))
            .map(|_| ())
            .map_err(|used| LimitError::Budget { n, unit: self.unit, key: self.key, limit: self.limit, used })
    }

    /// Gives `n` back.
    pub fn release(&self, n: u64) {
        self.used.fetch_sub(n, Ordering::AcqRel);
    }

    /// In use now.
    pub fn used(&self) -> u64 {
        self.used.load(Ordering::Acquire)
    }

    /// Reserves `n` until the [`Held`] is dropped or [kept](Held::keep): a request that fails
    /// gives its reservation back. The guard owns its budget, so it can go where the work it
    /// reserved for goes (a blocking thread that outlives a cancelled request).
    pub fn hold(self: &Arc<Self>, n: u64) -> Result<Held, LimitError> {
        self.reserve(n)?;
        Ok(Held { budget: Some(self.clone()), n })
    }
}

/// A reservation of a [`Budget`], given back on drop unless kept.
#[derive(Debug)]
pub struct Held {
    budget: Option<Arc<Budget>>,
    n: u64,
}

impl Held {
    /// Keeps the reservation: whoever now holds the thing reserved gives it back.
    pub fn keep(mut self) {
        self.budget = None;
    }

    /// Holds `n` instead: gives back what an estimate reserved beyond `n`, or reserves what
    /// it fell short by (and fails as [`Budget::reserve`] does, holding what it held).
    pub fn resize(&mut self, n: u64) -> Result<(), LimitError> {
        let Some(b) = &self.budget else { return Ok(()) };
        match n.checked_sub(self.n) {
            Some(more) => b.reserve(more)?,
            None => b.release(self.n - n),
        }
        self.n = n;
        Ok(())
    }
}

impl Drop for Held {
    fn drop(&mut self) {
        if let Some(b) = self.budget.take() {
            b.release(self.n);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_budget_refuses_what_would_pass_it_and_a_dropped_hold_gives_back() {
        let b = Arc::new(Budget::new(10, "limits.max_particles", "particles"));
        b.reserve(6).unwrap();
        let e = b.reserve(5).unwrap_err();
        assert_eq!(e.to_string(), "5 more particles would exceed the daemon's limits.max_particles = 10 (6 in use)");
        {
            let _held = b.hold(4).unwrap();
            assert_eq!(b.used(), 10);
        }
        assert_eq!(b.used(), 6, "a dropped hold gives its reservation back");
        b.hold(4).unwrap().keep();
        assert_eq!(b.used(), 10, "a kept hold stays reserved");
        b.release(10);
        let mut estimate = b.hold(8).unwrap();
        estimate.resize(5).unwrap();
        assert_eq!(b.used(), 5, "an estimate shrinks to what was used");
        b.reserve(4).unwrap();
        assert!(estimate.resize(7).is_err(), "growing past the limit fails");
        assert_eq!(b.used(), 9, "a failed resize holds what it held");
        estimate.resize(6).unwrap();
        drop(estimate);
        assert_eq!(b.used(), 4);
    }
}
