//! The `swp.v1.Simulation` service: checks each request, names the field that is wrong, and
//! hands the work to the scene's worker.

use std::pin::Pin;
use std::sync::Arc;

use futures_util::Stream;
use glam::DVec2;
use tokio::sync::oneshot;
use tonic::{Request, Response, Status, Streaming};

use super::convert::{invalid, object_spec, point, pose, scene_error, scene_spec, water_body};
use super::frames::{frames, Encoding, FrameSpec};
use super::proto as pb;
use super::registry::Registry;
use super::worker::{summary_message, Amount, Command, Mode, MAX_STEP_SECONDS, MAX_STEP_STEPS};
use crate::field::RasterSpec;
use crate::scene::{RasterMode, Scene};
use crate::solver::BackendChoice;

/// The gRPC service over a registry.
#[derive(Debug, Clone)]
pub struct SimulationService {
    registry: Arc<Registry>,
}

impl SimulationService {
    /// A service for the scenes of `registry`.
    pub fn new(registry: Arc<Registry>) -> SimulationService {
        SimulationService { registry }
    }
}

fn run_mode(m: i32, field: &str) -> Result<Option<Mode>, Status> {
    match pb::RunMode::try_from(m) {
        Ok(pb::RunMode::Unspecified) => Ok(None),
        Ok(pb::RunMode::Paused) => Ok(Some(Mode::Paused)),
        Ok(pb::RunMode::RealTime) => Ok(Some(Mode::RealTime)),
        Ok(pb::RunMode::LockStep) => Ok(Some(Mode::LockStep)),
        Err(_) => Err(invalid(field, format!("unknown run mode {m}"))),
    }
}

/// The domain's corners.
fn domain(scene: &Scene) -> (DVec2, DVec2) {
    (scene.domain.min.into(), scene.domain.max.into())
}

type FrameStream = Pin<Box<dyn Stream<Item = Result<pb::HeightFrame, Status>> + Send>>;

#[tonic::async_trait]
impl pb::simulation_server::Simulation for SimulationService {
    #[tracing::instrument(skip_all, fields(name = %request.get_ref().name))]
    async fn create_scene(
        &self,
        request: Request<pb::CreateSceneRequest>,
    ) -> Result<Response<pb::CreateSceneResponse>, Status> {
        let r = request.into_inner();
        let scene = match &r.source {
            Some(pb::create_scene_request::Source::Spec(s)) => scene_spec(s)?,
            Some(pb::create_scene_request::Source::Toml(t)) => Scene::from_toml(t).map_err(scene_error)?,
            None => return Err(invalid("source", "give a spec or toml")),
        };
        let mode = run_mode(r.start, "start")?.unwrap_or(Mode::Paused);
        let backend = match r.backend.as_str() {
            "" => BackendChoice::Auto,
            name => name.parse().map_err(|e: crate::solver::UnknownBackend| Status::invalid_argument(e.to_string()))?,
        };
        let c = self.registry.create(scene, r.name, backend, mode).await?;
        Ok(Response::new(pb::CreateSceneResponse {
            scene_id: c.id,
            particles: c.particles,
            backend: c.backend,
            shared_memory_service: c.shm_service,
        }))
    }

    #[tracing::instrument(skip_all, fields(scene = %request.get_ref().scene_id))]
    async fn delete_scene(
        &self,
        request: Request<pb::DeleteSceneRequest>,
    ) -> Result<Response<pb::DeleteSceneResponse>, Status> {
        self.registry.delete(&request.get_ref().scene_id).await?;
        Ok(Response::new(pb::DeleteSceneResponse {}))
    }

    async fn list_scenes(
        &self,
        _request: Request<pb::ListScenesRequest>,
    ) -> Result<Response<pb::ListScenesResponse>, Status> {
        let scenes = self.registry.list().iter().map(summary_message).collect();
        Ok(Response::new(pb::ListScenesResponse { scenes }))
    }

    async fn get_scene(&self, request: Request<pb::GetSceneRequest>) -> Result<Response<pb::SceneInfo>, Status> {
        let scene = self.registry.get(&request.get_ref().scene_id)?;
        Ok(Response::new(scene.ask(Command::Info).await?))
    }

    #[tracing::instrument(skip_all, fields(scene = %request.get_ref().scene_id))]
    async fn spawn_water_body(
        &self,
        request: Request<pb::SpawnWaterBodyRequest>,
    ) -> Result<Response<pb::SpawnWaterBodyResponse>, Status> {
        let r = request.into_inner();
        let scene = self.registry.get(&r.scene_id)?;
        let body = water_body(&r.body)?;
        let (body_id, particles) = scene.ask(|reply| Command::Spawn(body, reply)).await?;
        Ok(Response::new(pb::SpawnWaterBodyResponse { body_id, particles }))
    }

    #[tracing::instrument(skip_all, fields(scene = %request.get_ref().scene_id))]
    async fn remove_water_body(
        &self,
        request: Request<pb::RemoveWaterBodyRequest>,
    ) -> Result<Response<pb::RemoveWaterBodyResponse>, Status> {
        let r = request.into_inner();
        let scene = self.registry.get(&r.scene_id)?;
        let particles = scene.ask(|reply| Command::RemoveBody(r.body_id, reply)).await?;
        Ok(Response::new(pb::RemoveWaterBodyResponse { particles }))
    }

    #[tracing::instrument(skip_all, fields(scene = %request.get_ref().scene_id))]
    async fn add_object(
        &self,
        request: Request<pb::AddObjectRequest>,
    ) -> Result<Response<pb::AddObjectResponse>, Status> {
        let r = request.into_inner();
        let scene = self.registry.get(&r.scene_id)?;
        let spec = object_spec(&r.spec)?;
        let object_id = scene.ask(|reply| Command::AddObject(spec, reply)).await?;
        Ok(Response::new(pb::AddObjectResponse { object_id }))
    }

    #[tracing::instrument(skip_all, fields(scene = %request.get_ref().scene_id))]
    async fn remove_object(
        &self,
        request: Request<pb::RemoveObjectRequest>,
    ) -> Result<Response<pb::RemoveObjectResponse>, Status> {
        let r = request.into_inner();
        let scene = self.registry.get(&r.scene_id)?;
        scene.ask(|reply| Command::RemoveObject(r.object_id, reply)).await?;
        Ok(Response::new(pb::RemoveObjectResponse {}))
    }

    async fn move_object(
        &self,
        request: Request<pb::MoveObjectRequest>,
    ) -> Result<Response<pb::MoveObjectResponse>, Status> {
        let r = request.into_inner();
        let scene = self.registry.get(&r.scene_id)?;
        let motion = pose(&r.pose)?;
        let time = scene.ask(|reply| Command::Move(r.object_id, motion, reply)).await?;
        Ok(Response::new(pb::MoveObjectResponse { time }))
    }

    /// Poses are queued without waiting for the worker, so a 60 Hz loop is never held up;
    /// their outcomes are collected as they come and summed up when the stream ends.
    async fn stream_object_poses(
        &self,
        request: Request<Streaming<pb::MoveObjectRequest>>,
    ) -> Result<Response<pb::StreamObjectPosesResponse>, Status> {
        let mut stream = request.into_inner();
        // Outcomes in flight, with the index of their message in the stream.
        let mut pending: Vec<(u64, oneshot::Receiver<Result<f64, Status>>)> = Vec::new();
        let mut out = pb::StreamObjectPosesResponse::default();
        // The first rejected message in stream order, whichever outcome arrives first.
        let mut first: Option<(u64, String)> = None;
        let mut tally = |k: u64, r: Result<f64, Status>, out: &mut pb::StreamObjectPosesResponse| match r {
            Ok(_) => out.applied += 1,
            Err(s) => {
                out.rejected += 1;
                if first.as_ref().is_none_or(|(j, _)| k < *j) {
                    first = Some((k, s.message().to_string()));
                }
            }
        };
        let gone = || Status::internal("the scene stopped before applying the pose");
        let mut scene: Option<(String, super::registry::SceneRef)> = None;
        let mut k = 0u64;
        while let Some(m) = stream.message().await? {
            // A bad pose is counted as rejected; the stream goes on.
            let queued = (|| {
                if scene.as_ref().is_none_or(|(id, _)| *id != m.scene_id) {
                    scene = Some((m.scene_id.clone(), self.registry.get(&m.scene_id)?));
                }
                let motion = pose(&m.pose)?;
                let (tx, rx) = oneshot::channel();
                scene.as_ref().expect("set above").1.send(Command::Move(m.object_id, motion, tx))?;
                Ok::<_, Status>(rx)
            })();
            match queued {
                Ok(rx) => pending.push((k, rx)),
                Err(s) => tally(k, Err(s), &mut out),
            }
            k += 1;
            // Collect finished outcomes so a long stream holds only the ones in flight.
            if pending.len() >= 64 {
                let mut still = Vec::with_capacity(pending.len());
                for (j, mut rx) in pending.drain(..) {
                    match rx.try_recv() {
                        Err(oneshot::error::TryRecvError::Empty) => still.push((j, rx)),
                        Ok(r) => tally(j, r, &mut out),
                        Err(oneshot::error::TryRecvError::Closed) => tally(j, Err(gone()), &mut out),
                    }
                }
                pending = still;
            }
        }
        for (j, rx) in pending {
            tally(j, rx.await.unwrap_or_else(|_| Err(gone())), &mut out);
        }
        out.first_error = first.map(|(_, m)| m).unwrap_or_default();
        Ok(Response::new(out))
    }

    #[tracing::instrument(skip_all, fields(scene = %request.get_ref().scene_id))]
    async fn control(&self, request: Request<pb::ControlRequest>) -> Result<Response<pb::ControlResponse>, Status> {
        let r = request.into_inner();
        let scene = self.registry.get(&r.scene_id)?;
        let mode = run_mode(r.mode, "mode")?;
        if let Some(f) = r.real_time_factor {
            if !(f.is_finite() && f > 0.0 && f <= 1e6) {
                return Err(invalid("real_time_factor", format!("must be in (0, 1e6], got {f}")));
            }
        }
        let (mode, factor, time) = scene.ask(|reply| Command::Control(mode, r.real_time_factor, reply)).await?;
        Ok(Response::new(pb::ControlResponse { mode: mode.message() as i32, real_time_factor: factor, time }))
    }

    async fn step(&self, request: Request<pb::StepRequest>) -> Result<Response<pb::StepResponse>, Status> {
        let r = request.into_inner();
        let scene = self.registry.get(&r.scene_id)?;
        let amount = match r.amount {
            Some(pb::step_request::Amount::Steps(n)) if (1..=MAX_STEP_STEPS).contains(&n) => Amount::Steps(n),
            Some(pb::step_request::Amount::Steps(n)) => {
                return Err(invalid("steps", format!("must be in 1..={MAX_STEP_STEPS}, got {n}")))
            }
            Some(pb::step_request::Amount::Seconds(s)) if s > 0.0 && s <= MAX_STEP_SECONDS => Amount::Seconds(s),
            Some(pb::step_request::Amount::Seconds(s)) => {
                return Err(invalid("seconds", format!("must be in (0, {MAX_STEP_SECONDS}], got {s}")))
            }
            None => return Err(invalid("amount", "give steps or seconds")),
        };
        Ok(Response::new(scene.ask(|reply| Command::Step(amount, reply)).await?))
    }

    type StreamHeightFieldStream = FrameStream;

    #[tracing::instrument(skip_all, fields(scene = %request.get_ref().scene_id))]
    async fn stream_height_field(
        &self,
        request: Request<pb::StreamHeightFieldRequest>,
    ) -> Result<Response<FrameStream>, Status> {
        let r = request.into_inner();
        let scene_ref = self.registry.get(&r.scene_id)?;
        let spec = self.frame_spec(&r, &scene_ref.scene)?;
        let limit = self.registry.config().limits.max_streams;
        let permit = self.registry.streams.acquire(limit).ok_or_else(|| {
            Status::resource_exhausted(format!("the daemon serves limits.max_streams = {limit} streams already"))
        })?;
        let slot = scene_ref.ask(|reply| Command::Subscribe(spec, reply)).await?;
        Ok(Response::new(Box::pin(frames(slot, permit))))
    }

    async fn sample_heights(
        &self,
        request: Request<pb::SampleHeightsRequest>,
    ) -> Result<Response<pb::SampleHeightsResponse>, Status> {
        let r = request.into_inner();
        let scene = self.registry.get(&r.scene_id)?;
        let limit = self.registry.config().limits.max_sample_points;
        if r.points.len() > limit {
            return Err(Status::resource_exhausted(format!(
                "points: {} points, more than limits.max_sample_points = {limit}",
                r.points.len()
            )));
        }
        let (lo, hi) = domain(&scene.scene);
        let inside = |(i, p): (usize, &pb::Vec2)| {
            let field = format!("points[{i}]");
            let x = point(p, &field)?;
            if x.cmplt(lo).any() || x.cmpgt(hi).any() {
                return Err(invalid(&field, format!("({}, {}) is outside the domain {lo}..{hi}", x.x, x.y)));
            }
            Ok(x)
        };
        let points: Vec<DVec2> = r.points.iter().enumerate().map(inside).collect::<Result<_, _>>()?;
        let (time, samples) = scene.ask(|reply| Command::Sample(points, reply)).await?;
        let samples = samples
            .into_iter()
            .map(|s| pb::PointSample {
                height: s.height as f64,
                velocity: Some(pb::Vec2 { x: s.velocity.x as f64, y: s.velocity.y as f64 }),
            })
            .collect();
        Ok(Response::new(pb::SampleHeightsResponse { time, samples }))
    }

    async fn get_stats(&self, request: Request<pb::GetStatsRequest>) -> Result<Response<pb::SceneStats>, Status> {
        let scene = self.registry.get(&request.get_ref().scene_id)?;
        Ok(Response::new(scene.ask(Command::Stats).await?))
    }

    #[tracing::instrument(skip_all, fields(scene = %request.get_ref().scene_id))]
    async fn enable_shared_memory(
        &self,
        request: Request<pb::EnableSharedMemoryRequest>,
    ) -> Result<Response<pb::EnableSharedMemoryResponse>, Status> {
        let r = request.into_inner();
        let scene = self.registry.get(&r.scene_id)?;
        self.registry.check_shm_enabled("")?;
        let rate = positive_rate(r.rate)?;
        let spec = self.raster_spec(r.region.as_ref(), r.cell, r.raster, &scene.scene)?;
        Ok(Response::new(scene.ask(|reply| Command::EnableShm(spec, rate, reply)).await?))
    }

    #[tracing::instrument(skip_all, fields(scene = %request.get_ref().scene_id))]
    async fn disable_shared_memory(
        &self,
        request: Request<pb::DisableSharedMemoryRequest>,
    ) -> Result<Response<pb::DisableSharedMemoryResponse>, Status> {
        let scene = self.registry.get(&request.get_ref().scene_id)?;
        let was_enabled = scene.ask(Command::DisableShm).await?;
        Ok(Response::new(pb::DisableSharedMemoryResponse { was_enabled }))
    }
}

impl SimulationService {
    /// Checks a stream request against the scene and the limits.
    fn frame_spec(&self, r: &pb::StreamHeightFieldRequest, scene: &Scene) -> Result<FrameSpec, Status> {
        let rate = positive_rate(r.rate)?;
        let raster = self.raster_spec(r.region.as_ref(), r.cell, r.raster, scene)?;
        let encoding = match pb::Codec::try_from(r.codec) {
            Ok(pb::Codec::RawF32) => Encoding::Raw,
            Ok(pb::Codec::Unspecified | pb::Codec::Swpz) => {
                if !(r.max_error.is_finite() && r.max_error > 0.0) {
                    return Err(invalid("max_error", format!("must be positive for CODEC_SWPZ, got {}", r.max_error)));
                }
                Encoding::Swpz(r.max_error)
            }
            Err(_) => return Err(invalid("codec", format!("unknown codec {}", r.codec))),
        };
        Ok(FrameSpec { raster, encoding, rate })
    }

    /// The cells a stream or the shared-memory path asks for: `region` (the domain if unset)
    /// in cells of `cell` (the scene's output cell if 0), within the frame limits.
    fn raster_spec(
        &self,
        region: Option<&pb::Rect>,
        cell: f64,
        raster: i32,
        scene: &Scene,
    ) -> Result<RasterSpec, Status> {
        let requested = cell;
        let cell = if cell == 0.0 { scene.output_cell() } else { cell };
        if !(cell.is_finite() && cell > 0.0) {
            return Err(invalid("cell", format!("must be positive, got {requested}")));
        }
        let (lo, hi) = match region {
            Some(region) => {
                let lo = point(region.min.as_ref().ok_or_else(|| invalid("region.min", "is required"))?, "region.min")?;
                let hi = point(region.max.as_ref().ok_or_else(|| invalid("region.max", "is required"))?, "region.max")?;
                let (dmin, dmax) = domain(scene);
                if !(lo.cmplt(hi).all() && lo.cmpge(dmin).all() && hi.cmple(dmax).all()) {
                    return Err(invalid(
                        "region",
                        format!("must be a non-empty rectangle inside the domain {dmin}..{dmax}, got {lo}..{hi}"),
                    ));
                }
                (lo, hi)
            }
            None => domain(scene),
        };
        let mode = match pb::RasterMode::try_from(raster) {
            Ok(pb::RasterMode::Unspecified | pb::RasterMode::Sum) => RasterMode::Sum,
            Ok(pb::RasterMode::Normalized) => RasterMode::Normalized,
            Err(_) => return Err(invalid("raster", format!("unknown raster mode {raster}"))),
        };
        let spec = RasterSpec::covering(lo, hi, cell, mode);
        self.registry.check_frame(&spec, "cell")?;
        Ok(spec)
    }
}

/// A frame rate, checked.
fn positive_rate(rate: f64) -> Result<f64, Status> {
    if rate.is_finite() && rate > 0.0 {
        Ok(rate)
    } else {
        Err(invalid("rate", format!("must be a positive number of frames per simulated second, got {rate}")))
    }
}
