//! SPH building blocks: kernels, the seeding lattice, the neighbour grid and particle storage.

pub mod grid;
pub mod kernel;
pub mod lattice;
pub mod neighbours;
pub mod particles;
pub mod real;
pub mod smoothing;

pub use grid::{AxisWrap, CellSort, GridGeometry};
pub use kernel::{KernelChoice, KernelSet, PairKernel, PaperKernels, WendlandKernels};
pub use lattice::{lattice_sum, Ends, Lattice, LatticeKind};
pub use neighbours::{Neighbourhood, Walls};
pub use particles::{ParticleScratch, Particles};
pub use real::{F32x4, F32x8, Real};
pub use smoothing::{AdaptiveSmoothing, Smoothing};
