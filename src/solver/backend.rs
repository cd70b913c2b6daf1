//! Choosing a backend: `auto` takes a hardware GPU when there is one and the CPU otherwise
//! (a software Vulkan device such as lavapipe is slower than the CPU backend, so `auto` never
//! picks one); `gpu` takes any adapter, software included, and says so in the logs.

use std::sync::Arc;

use super::gpu::{AdapterChoice, GpuContext, GpuError};
use super::{CpuSolver, GpuSolver, Solver};
use crate::scene::{Scene, SceneError, Seeding};

/// Which backend to run a scene on: the one type the CLI's `--backend`, swpd's `backend`
/// config key and flag, and a gRPC request's `backend` field are all read into. The names
/// (`auto`, `cpu`, `gpu`) are a contract.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum BackendChoice {
    /// A hardware GPU if there is one (and it runs the scene), else the CPU.
    #[default]
    Auto,
    /// The reference CPU backend.
    Cpu,
    /// The wgpu backend on any adapter.
    Gpu,
}

impl BackendChoice {
    /// Every choice, in the order help texts list them.
    pub const ALL: [BackendChoice; 3] = [BackendChoice::Auto, BackendChoice::Cpu, BackendChoice::Gpu];

    /// The name scene requests, flags and config files spell it with.
    pub fn name(self) -> &'static str {
        match self {
            BackendChoice::Auto => "auto",
            BackendChoice::Cpu => "cpu",
            BackendChoice::Gpu => "gpu",
        }
    }
}

impl std::fmt::Display for BackendChoice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A backend name that is not `auto`, `cpu` or `gpu`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("expected \"auto\", \"cpu\" or \"gpu\", got {0:?}")]
pub struct UnknownBackend(pub String);

impl std::str::FromStr for BackendChoice {
    type Err = UnknownBackend;

    fn from_str(s: &str) -> Result<BackendChoice, UnknownBackend> {
        BackendChoice::ALL.into_iter().find(|c| c.name() == s).ok_or_else(|| UnknownBackend(s.to_string()))
    }
}

/// Why no solver could be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BackendError {
    /// The scene is not acceptable.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// The GPU backend was asked for and could not run the scene.
    #[error(transparent)]
    Gpu(#[from] GpuError),
}

/// Where solvers run: the CPU, or one GPU whose compiled pipelines every scene on it shares.
#[derive(Debug, Clone)]
pub enum Device {
    /// The reference CPU backend.
    Cpu,
    /// A wgpu adapter.
    Gpu(Arc<GpuContext>),
}

impl Device {
    /// The device `choice` names: `auto` takes a hardware GPU when there is one and the CPU
    /// otherwise; `gpu` takes any adapter, a software one included (with a warning).
    pub fn choose(choice: BackendChoice) -> Result<Device, BackendError> {
        match choice {
            BackendChoice::Cpu => Ok(Device::Cpu),
            BackendChoice::Gpu => Ok(Device::Gpu(GpuContext::new(AdapterChoice::Any)?)),
            BackendChoice::Auto => match GpuContext::new(AdapterChoice::Hardware) {
                Ok(ctx) => Ok(Device::Gpu(ctx)),
                Err(e) => {
                    tracing::info!(%e, "no hardware GPU; using the CPU backend");
                    Ok(Device::Cpu)
                }
            },
        }
    }

    /// A solver for `scene` starting from `seeding`. With `fallback`, a GPU that cannot run
    /// the scene (too large for one dispatch, an unsupported boundary) hands it to the CPU.
    pub fn solver(&self, scene: &Scene, seeding: Seeding, fallback: bool) -> Result<Box<dyn Solver>, BackendError> {
        match self {
            Device::Cpu => Ok(Box::new(CpuSolver::from_seeding(scene, seeding))),
            Device::Gpu(ctx) => {
                let spare = fallback.then(|| seeding.clone());
                match GpuSolver::from_seeding(ctx.clone(), scene, seeding) {
                    Ok(gpu) => Ok(Box::new(gpu)),
                    Err(GpuError::Scene(e)) => Err(e.into()),
                    Err(e) => match spare {
                        Some(seeding) => {
                            tracing::info!(%e, "the GPU cannot run this scene; using the CPU backend");
                            Ok(Box::new(CpuSolver::from_seeding(scene, seeding)))
                        }
                        None => Err(e.into()),
                    },
                }
            }
        }
    }
}

/// A solver for `scene` on the chosen backend (`auto` falls back to the CPU when the GPU
/// cannot run the scene).
pub fn make_solver(choice: BackendChoice, scene: &Scene) -> Result<Box<dyn Solver>, BackendError> {
    let seeding = scene.seed()?;
    Device::choose(choice)?.solver(scene, seeding, choice == BackendChoice::Auto)
}
