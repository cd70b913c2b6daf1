//! What a daemon's configuration lets it hold at most: every limit priced in bytes, so an
//! operator can size a machine from the config (`swpd` logs the total at start), and a test can
//! drive every limit at once and hold the daemon's resident memory to it.
//!
//! The prices are upper bounds, some measured and rounded up (a CPU scene's particles took
//! 76–88 bytes each at `H/s = 2`, `docs/daemon.md` "Memory budget"), the others from the limits' own
//! definitions.

use super::config::Config;
use super::grpc::CONNECTION_WINDOW;

/// Host bytes one particle (water or virtual) costs a scene at most: its state, the sort's
/// scratch copy and its share of the neighbour search (76–88 B measured on the CPU backend at
/// `H/s = 2`).
pub const PARTICLE_BYTES: u64 = 128;
/// What a scene costs before its particles: threads, encoder, solver, small buffers (about
/// 3.6 MiB measured).
pub const SCENE_BYTES: u64 = 8 << 20;
/// A scene's neighbour grid at the largest domain validation allows (2²⁴ cells, two u32 arrays
/// and one scratch copy).
pub const GRID_BYTES: u64 = (3 * 4) << 24;
/// Copies of a snapshot's payload held at once while it is saved or restored: the payload,
/// the particle arrays decoded from it (or copied out of the solver) and the compressed bytes.
pub const SNAPSHOT_COPIES: u64 = 3;
/// Bytes parsing a snapshot's description may take per byte of it (serde_json's and toml's
/// values and their strings).
pub const DESCRIPTION_PARSE: u64 = 8;
/// A health `Watch` stream.
pub const WATCH_BYTES: u64 = 64 << 10;
/// Host bytes per heightmap cell a scene holds at most: the map (shared by the scene and its
/// solver), the copy an edit builds before it replaces it, and the GPU backend's upload.
pub const TERRAIN_CELL_BYTES: u64 = 3 * 4;

/// The most each kind of thing can hold, bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MemoryBudget {
    /// `max_scenes` scenes, each with its neighbour grid at the largest.
    pub scenes: u64,
    /// `max_scenes` heightmaps of `max_terrain_cells` at [`TERRAIN_CELL_BYTES`].
    pub terrain: u64,
    /// `max_particles`, water and virtual, at [`PARTICLE_BYTES`].
    pub particles: u64,
    /// `max_stream_bytes`.
    pub streams: u64,
    /// Shared memory (not the daemon's heap, but memory the machine needs): per scene, what a
    /// publisher of frames of `max_frame_cells` holds ([`crate::shm::ShmSettings::frame_segments_bytes`]:
    /// the heights and the ground segments); 0 when `shm.enabled` is off.
    pub shared_memory: u64,
    /// `max_requests` requests, each holding a decoded message and its encoded bytes.
    pub requests: u64,
    /// One snapshot being encoded or decoded at a time (the registry's snapshot permit): its
    /// payload at the largest scene [`SNAPSHOT_COPIES`] times, and the parse of the largest
    /// description.
    pub snapshot: u64,
    /// `max_connections` connections, each buffering up to its HTTP/2 window of unread
    /// requests.
    pub connections: u64,
    /// `max_health_watches` health watches.
    pub health_watches: u64,
}

impl MemoryBudget {
    /// The budget of `config`.
    pub fn of(config: &Config) -> MemoryBudget {
        let l = &config.limits;
        let shm = &config.shm;
        MemoryBudget {
            scenes: l.max_scenes as u64 * (SCENE_BYTES + GRID_BYTES),
            terrain: l.max_scenes as u64 * l.max_terrain_cells as u64 * TERRAIN_CELL_BYTES,
            particles: l.max_particles * PARTICLE_BYTES,
            streams: l.max_stream_bytes,
            shared_memory: if shm.enabled {
                l.max_scenes as u64 * shm.frame_segments_bytes(l.max_frame_cells)
            } else {
                0
            },
            requests: l.max_requests as u64 * 2 * l.max_message_bytes as u64,
            snapshot: SNAPSHOT_COPIES
                .saturating_mul(
                    crate::snapshot::Limits::for_counts(l.max_particles_per_scene, l.max_terrain_cells as u64)
                        .max_bytes,
                )
                .saturating_add(DESCRIPTION_PARSE * crate::snapshot::MAX_DESCRIPTION_BYTES as u64),
            connections: l.max_connections as u64 * CONNECTION_WINDOW as u64,
            health_watches: l.max_health_watches as u64 * WATCH_BYTES,
        }
    }

    /// The daemon's heap at most: everything but shared memory.
    pub fn heap(&self) -> u64 {
        self.scenes
            + self.terrain
            + self.particles
            + self.streams
            + self.requests
            + self.snapshot
            + self.connections
            + self.health_watches
    }

    /// Everything, shared memory included.
    pub fn total(&self) -> u64 {
        self.heap() + self.shared_memory
    }
}

impl std::fmt::Display for MemoryBudget {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mib = |b: u64| b as f64 / (1u64 << 20) as f64;
        write!(
            f,
            "{:.0} MiB: scenes {:.0}, terrain {:.0}, particles {:.0}, streams {:.0}, requests {:.0}, \
             snapshot {:.0}, connections {:.0}, health watches {:.0}, and {:.0} MiB of shared memory",
            mib(self.heap()),
            mib(self.scenes),
            mib(self.terrain),
            mib(self.particles),
            mib(self.streams),
            mib(self.requests),
            mib(self.snapshot),
            mib(self.connections),
            mib(self.health_watches),
            mib(self.shared_memory)
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_budget_adds_up() {
        let b = MemoryBudget::of(&Config::default());
        assert_eq!(b.particles, 16_000_000 * 128);
        assert_eq!(b.streams, 1 << 30);
        assert_eq!(b.heap() + b.shared_memory, b.total());
        let off = Config { shm: crate::shm::ShmSettings { enabled: false, ..Default::default() }, ..Config::default() };
        assert_eq!(MemoryBudget::of(&off).shared_memory, 0);
        println!("default budget: {b}");
    }
}
