//! The keyword enums of the scene file (`kernel`, `lattice`, `integrator`, `smoothing`,
//! `bed_slope`): each
//! one's name is its serde name, and [`keyword_names!`](crate::keyword_names) writes the
//! `name()` and `Display` that statistics, flags and help texts print it with.

/// Implements `name()` (the scene file's spelling, which must equal the serde name; the test
/// below checks every keyword enum) and `Display` for a keyword enum.
#[macro_export]
macro_rules! keyword_names {
    ($ty:ident { $($variant:ident => $name:literal),+ $(,)? }) => {
        impl $ty {
            /// The name used in scene files, statistics and flags (the serde name).
            pub fn name(self) -> &'static str {
                match self {
                    $($ty::$variant => $name),+
                }
            }
        }

        impl std::fmt::Display for $ty {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.name())
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use crate::scene::Integrator;
    use crate::sph::{KernelChoice, LatticeKind, Smoothing};

    fn check<T: serde::Serialize + std::fmt::Display + Copy>(all: &[T], name: impl Fn(T) -> &'static str) {
        for &k in all {
            assert_eq!(serde_json::to_value(k).unwrap(), name(k));
            assert_eq!(k.to_string(), name(k));
        }
    }

    #[test]
    fn every_keyword_name_is_its_serde_name() {
        check(&KernelChoice::ALL, KernelChoice::name);
        check(&LatticeKind::ALL, LatticeKind::name);
        check(&Integrator::ALL, Integrator::name);
        check(&Smoothing::ALL, Smoothing::name);
        check(&crate::terrain::BedSlope::ALL, crate::terrain::BedSlope::name);
    }
}
