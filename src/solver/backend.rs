//! Choosing a backend: `auto` takes a hardware GPU when there is one and the CPU otherwise
//! (a software Vulkan device such as lavapipe is slower than the CPU backend, so `auto` never
//! picks one); `gpu` takes any adapter, software included, and says so in the logs.

use super::gpu::{AdapterChoice, GpuContext, GpuError};
use super::{CpuSolver, GpuSolver, Solver};
use crate::scene::{Scene, SceneError};

/// Which backend to run a scene on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BackendChoice {
    /// A hardware GPU if there is one (and it runs the scene), else the CPU.
    Auto,
    /// The reference CPU backend.
    Cpu,
    /// The wgpu backend on any adapter.
    Gpu,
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

/// A solver for `scene` on the chosen backend.
pub fn make_solver(choice: BackendChoice, scene: &Scene) -> Result<Box<dyn Solver>, BackendError> {
    match choice {
        BackendChoice::Cpu => Ok(Box::new(CpuSolver::new(scene)?)),
        BackendChoice::Gpu => {
            let ctx = GpuContext::new(AdapterChoice::Any)?;
            Ok(Box::new(GpuSolver::new(ctx, scene).map_err(|e| match e {
                GpuError::Scene(s) => BackendError::Scene(s),
                e => BackendError::Gpu(e),
            })?))
        }
        BackendChoice::Auto => match GpuContext::new(AdapterChoice::Hardware) {
            Ok(ctx) => match GpuSolver::new(ctx, scene) {
                Ok(gpu) => Ok(Box::new(gpu)),
                Err(GpuError::Scene(e)) => Err(e.into()),
                Err(e) => {
                    tracing::info!(%e, "the GPU cannot run this scene; using the CPU backend");
                    Ok(Box::new(CpuSolver::new(scene)?))
                }
            },
            Err(e) => {
                tracing::info!(%e, "no hardware GPU; using the CPU backend");
                Ok(Box::new(CpuSolver::new(scene)?))
            }
        },
    }
}
