//! Built-in scenes: `swp presets` lists them, `swp simulate --preset NAME` runs them. They are
//! ordinary scene files, compiled in, so they double as examples of the format.

use super::{Scene, SceneError};

/// A named built-in scene.
#[derive(Debug, Clone, Copy)]
pub struct Preset {
    /// Name on the command line.
    pub name: &'static str,
    /// One line for `swp presets`.
    pub summary: &'static str,
    /// Simulated seconds `swp simulate --preset` runs when `--until` is not given.
    pub until: f64,
    /// The scene file.
    pub toml: &'static str,
}

impl Preset {
    /// The parsed scene.
    pub fn scene(&self) -> Result<Scene, SceneError> {
        Scene::from_toml(self.toml)
    }
}

/// Every built-in scene.
pub const PRESETS: &[Preset] = &[
    Preset {
        name: "dam-break-dry",
        summary: "1 m of water released onto a dry channel (Ritter's problem)",
        until: 0.6,
        toml: include_str!("presets/dam-break-dry.toml"),
    },
    Preset {
        name: "dam-break-wet",
        summary: "1 m of water released onto 0.1 m (Stoker's problem: a bore and a rarefaction)",
        until: 0.6,
        toml: include_str!("presets/dam-break-wet.toml"),
    },
    Preset {
        name: "pond-boat",
        summary: "a boat crossing a 4 m pond at 1 m/s",
        until: 2.0,
        toml: include_str!("presets/pond-boat.toml"),
    },
    Preset {
        name: "lake-at-rest",
        summary: "still water in a walled basin: nothing should move",
        until: 2.0,
        toml: include_str!("presets/lake-at-rest.toml"),
    },
    Preset {
        name: "terrain",
        summary: "a valley floods: a reservoir runs down a slope past a hill into a lake where a boat crosses",
        until: 2.0,
        toml: include_str!("presets/terrain.toml"),
    },
    Preset {
        name: "barrels",
        summary: "a current carries five floating barrels (dynamic objects) past a moored boat",
        until: 6.0,
        toml: include_str!("presets/barrels.toml"),
    },
    Preset {
        name: "circular-dam-break",
        summary: "a round column of water spreading on a dry floor",
        until: 0.3,
        toml: include_str!("presets/circular-dam-break.toml"),
    },
];

/// The preset called `name`.
pub fn preset(name: &str) -> Option<&'static Preset> {
    PRESETS.iter().find(|p| p.name == name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_preset_parses_and_seeds() {
        for p in PRESETS {
            let scene = p.scene().unwrap_or_else(|e| panic!("{}: {e}", p.name));
            assert!(!scene.seed().unwrap().particles.is_empty(), "{}", p.name);
        }
    }
}
