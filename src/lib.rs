//! # swp — Shallow Water Particles
//!
//! The shallow water equations solved with 2D SPH particles of constant volume whose
//! "density" is the water height (Lee & Han, *The Visual Computer* 2010), as a library with a
//! reference CPU backend behind the [`solver::Solver`] trait.
//!
//! # Layout
//!
//! - [`scene`]: the scene file format, validation with errors that name the key, seeding,
//!   built-in presets.
//! - [`sph`]: kernels (eqs. 26–27 and Wendland C2), the seeding lattice and volume
//!   calibration, the neighbour grid with its counting sort, particle storage, wall images.
//! - [`solver`]: the `Solver` trait, the effects a step is assembled from, step statistics,
//!   kinematic objects, the typed device error every read of a solver's state can return;
//!   [`solver::cpu`] is the reference backend, [`solver::gpu`] its wgpu twin.
//! - [`field`]: height-field raster by gather, point samples, the SWPZ codec, and `.npy`
//!   output.
//! - [`analytic`]: exact solutions the validation compares against (Ritter, Stoker, seiche).
//! - [`bench`](mod@bench): every `swp bench …` (step, effects, codec, accuracy, load, shm, the per-thread
//!   CPU split), each with checked arguments, a run, and a report that prints its table and
//!   serialises to its `--json` form.
//! - [`simulate`]: `swp simulate`: a scene file or preset run to a time, its outputs written.
//! - [`output`]: what `swp simulate` writes, written all-or-nothing.
//! - [`input`]: whose fault an error is (the input's or the machine's), and the error for an
//!   argument out of range, named by its flag.
//! - [`keywords`]: the names of the scene file's keyword enums.
//! - [`par`]: how parallel passes split into tasks, so a pool thread that is descheduled
//!   holds up little of a pass.
//! - [`terrain`]: the bed elevation under the water, a heightmap and analytic layers with
//!   exact gradients.
//! - [`threads`]: the name of every thread the library starts.
//! - [`world`]: a scene edited while it runs (bodies and objects added and removed by id).
//! - [`snapshot`]: a world's whole state as versioned bytes, restored bit for bit; atomic
//!   snapshot files.
//! - [`service`]: the daemon `swpd`: limits, request checks, the scene registry and workers,
//!   frame streams, the demo scene; [`service::grpc`] is the gRPC edge, the only module that
//!   knows `tonic::Status` and the generated wire types.
//! - [`shm`]: shared-memory height maps for local renderers (iceoryx2): the frame header,
//!   the publisher a scene worker owns, the subscriber renderers use.
//!
//! The physics core (scene, sph, solver, field, terrain, world, snapshot) imports no network or IPC crate: only
//! [`service`] and [`shm`] do.

pub mod analytic;
pub mod bench;
pub mod field;
pub mod input;
pub mod keywords;
pub mod logs;
pub mod output;
pub mod par;
pub mod scene;
pub mod service;
pub mod shm;
pub mod simulate;
pub mod snapshot;
pub mod solver;
pub mod sph;
pub mod terrain;
pub mod threads;
pub mod world;
