//! The name of every thread the library starts, in one place: logs, profilers and the load
//! benchmark's per-thread CPU split (`swp bench load`) tell the threads apart by these names,
//! so a thread started under a name not listed here would be counted as "other".
//!
//! Linux keeps 15 bytes of a thread's name (`/proc/…/comm`); [`comm`] is that prefix.

/// What the solver pool's thread names start with (then the thread's index).
pub const POOL_PREFIX: &str = "swp-solver-";

/// The gRPC runtime's threads.
pub const NETWORK: &str = "swpd-net";

/// The load generator's runtime in `swp bench load`.
pub const LOAD_GENERATOR: &str = "swp-load";

/// The solver pool's thread number `index`.
pub fn pool(index: usize) -> String {
    format!("{POOL_PREFIX}{index}")
}

/// The worker thread of the scene `scene_id`: the id itself, so a thread listing reads as the
/// scene list.
pub fn scene(scene_id: &str) -> String {
    scene_id.to_string()
}

/// The frame encoder thread of the scene `scene_id`.
pub fn encoder(scene_id: &str) -> String {
    format!("{scene_id}-frames")
}

/// The part of `name` the kernel keeps as a thread's name.
pub fn comm(name: &str) -> String {
    let mut end = name.len().min(15);
    while !name.is_char_boundary(end) {
        end -= 1;
    }
    name[..end].to_string()
}

#[cfg(test)]
mod tests {
    #[test]
    fn names_fit_what_the_kernel_keeps_or_are_cut_where_it_cuts() {
        assert_eq!(super::comm("scene-1-frames"), "scene-1-frames");
        assert_eq!(super::comm("scene-12345-frames"), "scene-12345-fra");
        assert_eq!(super::encoder("scene-7"), "scene-7-frames");
        assert!(super::pool(3).starts_with(super::POOL_PREFIX));
    }
}
