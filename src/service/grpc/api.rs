//! The `swp.v1.Simulation` service: decodes each request, has it checked
//! ([`crate::service::request`]), hands the work to the scene's worker and encodes the answer.
//! Errors are domain errors until the last line of each handler, where `?` turns them into
//! statuses (see [`super::status`]).

use std::pin::Pin;
use std::sync::Arc;

use futures_util::Stream;
use glam::DVec2;
use tokio::sync::oneshot;
use tonic::{Request, Response, Status, Streaming};

use super::convert::{self, object_spec, point, pose, pose_message, run_mode, scene_spec, water_body};
use super::proto as pb;
use crate::scene::Scene;
use crate::service::budget::LimitError;
use crate::service::error::{quoted, ServiceError};
use crate::service::frames::{Counted, ObjectFrame, Slot, StreamPermit};
use crate::service::registry::{Registry, SceneRef};
use crate::service::request::{self, Amount};
use crate::service::worker::{Command, Mode};
use crate::snapshot::Snapshot;
use crate::solver::BackendChoice;

/// A created scene for the wire.
fn created_message(c: crate::service::registry::Created) -> pb::CreateSceneResponse {
    pb::CreateSceneResponse {
        scene_id: c.id,
        particles: c.particles,
        backend: c.backend,
        shared_memory_service: c.shm_service,
    }
}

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

type FrameStream = Pin<Box<dyn Stream<Item = Result<pb::HeightFrame, Status>> + Send>>;
type ObjectFrameStream = Pin<Box<dyn Stream<Item = Result<pb::ObjectStatesFrame, Status>> + Send>>;

#[tonic::async_trait]
impl pb::simulation_server::Simulation for SimulationService {
    #[tracing::instrument(skip_all, fields(name = %request.get_ref().name))]
    async fn create_scene(
        &self,
        request: Request<pb::CreateSceneRequest>,
    ) -> Result<Response<pb::CreateSceneResponse>, Status> {
        let mut r = request.into_inner();
        let backend = match r.backend.as_str() {
            "" => BackendChoice::Auto,
            name => name.parse().map_err(|_: crate::solver::UnknownBackend| {
                ServiceError::bad("backend", format!("expected \"auto\", \"cpu\" or \"gpu\", got {}", quoted(name)))
            })?,
        };
        let mode = run_mode(r.start, "start")?;
        let name = request::name(std::mem::take(&mut r.name))?;
        let scene = match r.source.take() {
            Some(pb::create_scene_request::Source::Snapshot(bytes)) => {
                // The permit goes with the decoding (which runs on should this request go) and
                // then with the world's building.
                let permit = self.registry.snapshot_permit().await;
                if self.registry.draining() {
                    return Err(ServiceError::Draining.into());
                }
                let limits = self.registry.snapshot_limits();
                let (snapshot, permit) =
                    tokio::task::spawn_blocking(move || (Snapshot::decode(&bytes, &limits), permit))
                        .await
                        .map_err(|e| ServiceError::Internal { what: "decoding the snapshot", reason: e.to_string() })?;
                let snapshot = snapshot.map_err(ServiceError::from)?;
                let c = self.registry.restore(snapshot, name, backend, mode, None, permit).await?;
                return Ok(Response::new(created_message(c)));
            }
            Some(pb::create_scene_request::Source::Spec(s)) => {
                let mut scene = scene_spec(&s)?;
                let max_cells = self.registry.config().limits.max_terrain_cells;
                scene.terrain =
                    convert::terrain_keys((&s.heightmap, &s.terrain), ("spec.", "terrain"), &scene, max_cells)?;
                scene.validate().map_err(ServiceError::from)?;
                scene
            }
            Some(pb::create_scene_request::Source::Toml(t)) => Scene::from_toml(&t).map_err(ServiceError::from)?,
            None => return Err(ServiceError::bad("source", "give a spec, toml or snapshot").into()),
        };
        let c = self.registry.create(scene, name, backend, mode.unwrap_or(Mode::Paused)).await?;
        Ok(Response::new(created_message(c)))
    }

    #[tracing::instrument(skip_all, fields(scene = %request.get_ref().scene_id))]
    async fn save_scene(
        &self,
        request: Request<pb::SaveSceneRequest>,
    ) -> Result<Response<pb::SaveSceneResponse>, Status> {
        let scene = self.registry.get(&request.get_ref().scene_id)?;
        let permit = self.registry.snapshot_permit().await;
        let snapshot = scene.ask(Command::Save).await?;
        let (time, particles) = (snapshot.time, snapshot.particles.len() as u64);
        // Compressing takes time in proportion to the scene: off the async threads, and off the
        // scene's, which steps on meanwhile; the permit goes with it.
        let bytes = tokio::task::spawn_blocking(move || (snapshot.encode(), permit).0)
            .await
            .map_err(|e| ServiceError::Internal { what: "encoding the snapshot", reason: e.to_string() })?
            .map_err(ServiceError::from)?;
        // A reply holds what a request may: the daemon's memory budget counts it as one.
        let limit = self.registry.config().limits.max_message_bytes;
        if bytes.len() > limit {
            return Err(
                ServiceError::from(LimitError::Snapshot { bytes: bytes.len() as u64, limit: limit as u64 }).into()
            );
        }
        Ok(Response::new(pb::SaveSceneResponse { snapshot: bytes, time, particles }))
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
        let scenes = self.registry.list().iter().map(convert::summary_message).collect();
        Ok(Response::new(pb::ListScenesResponse { scenes }))
    }

    #[tracing::instrument(level = "debug", skip_all, fields(scene = %request.get_ref().scene_id))]
    async fn get_scene(&self, request: Request<pb::GetSceneRequest>) -> Result<Response<pb::SceneInfo>, Status> {
        let scene = self.registry.get(&request.get_ref().scene_id)?;
        Ok(Response::new(convert::info_message(&scene.ask(Command::Info).await?)))
    }

    #[tracing::instrument(skip_all, fields(scene = %request.get_ref().scene_id))]
    async fn spawn_water_body(
        &self,
        request: Request<pb::SpawnWaterBodyRequest>,
    ) -> Result<Response<pb::SpawnWaterBodyResponse>, Status> {
        let r = request.into_inner();
        let scene = self.registry.get(&r.scene_id)?;
        let body = water_body(&r.body)?;
        let (body_id, particles) = self.registry.spawn(&scene, body).await?;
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
        let limits = &self.registry.config().limits;
        request::shape_vertices(|| "spec.shape.polygon".into(), spec.polygon.as_ref(), limits)
            .map_err(ServiceError::from)?;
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

    #[tracing::instrument(level = "debug", skip_all, fields(scene = %request.get_ref().scene_id))]
    async fn move_object(
        &self,
        request: Request<pb::MoveObjectRequest>,
    ) -> Result<Response<pb::MoveObjectResponse>, Status> {
        let r = request.into_inner();
        let scene = self.registry.get(&r.scene_id)?;
        let motion = request::motion(pose(&r.pose)?)?;
        let time = scene.ask(|reply| Command::Move(r.object_id, motion, reply)).await?;
        Ok(Response::new(pb::MoveObjectResponse { time }))
    }

    #[tracing::instrument(level = "debug", skip_all, fields(scene = %request.get_ref().scene_id))]
    async fn apply_impulse(
        &self,
        request: Request<pb::ApplyImpulseRequest>,
    ) -> Result<Response<pb::ApplyImpulseResponse>, Status> {
        let r = request.into_inner();
        let scene = self.registry.get(&r.scene_id)?;
        let impulse = point(r.impulse.as_ref().ok_or_else(|| ServiceError::bad("impulse", "is required"))?, "impulse")?;
        let at = r.point.as_ref().map(|p| point(p, "point")).transpose()?;
        let (time, motion) = scene.ask(|reply| Command::Impulse(r.object_id, impulse, at, reply)).await?;
        Ok(Response::new(pb::ApplyImpulseResponse { time, pose: Some(pose_message(&motion)) }))
    }

    /// Poses are queued without waiting for the worker, so a 60 Hz loop is never held up;
    /// their outcomes are collected as they come and summed up when the stream ends.
    async fn stream_object_poses(
        &self,
        request: Request<Streaming<pb::MoveObjectRequest>>,
    ) -> Result<Response<pb::StreamObjectPosesResponse>, Status> {
        let mut stream = request.into_inner();
        // Outcomes in flight, with the index of their message in the stream.
        let mut pending: Vec<(u64, oneshot::Receiver<Result<f64, ServiceError>>)> = Vec::new();
        let mut out = pb::StreamObjectPosesResponse::default();
        // The first rejected message in stream order, whichever outcome arrives first.
        let mut first: Option<(u64, String)> = None;
        let mut tally = |k: u64, r: Result<f64, ServiceError>, out: &mut pb::StreamObjectPosesResponse| match r {
            Ok(_) => out.applied += 1,
            Err(e) => {
                out.rejected += 1;
                if first.as_ref().is_none_or(|(j, _)| k < *j) {
                    first = Some((k, e.to_string()));
                }
            }
        };
        let mut scene: Option<(String, SceneRef)> = None;
        let mut k = 0u64;
        let mut drained = self.registry.drained();
        loop {
            // A drain ends the stream (it would hold up the daemon's graceful shutdown).
            let m = tokio::select! {
                m = stream.message() => match m? {
                    Some(m) => m,
                    None => break,
                },
                _ = drained.wait_for(|&d| d) => return Err(ServiceError::Draining.into()),
            };
            // A bad pose is counted as rejected; the stream goes on.
            let queued = (|| {
                if scene.as_ref().is_none_or(|(id, _)| *id != m.scene_id) {
                    scene = Some((m.scene_id.clone(), self.registry.get(&m.scene_id)?));
                }
                let motion = request::motion(pose(&m.pose)?)?;
                let (tx, rx) = oneshot::channel();
                scene.as_ref().expect("set above").1.send(Command::Move(m.object_id, motion, tx))?;
                Ok::<_, ServiceError>(rx)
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
                        Err(oneshot::error::TryRecvError::Closed) => tally(j, Err(gone(&m.scene_id)), &mut out),
                    }
                }
                pending = still;
            }
        }
        let id = scene.as_ref().map_or(String::new(), |(id, _)| id.clone());
        for (j, rx) in pending {
            tally(j, rx.await.unwrap_or_else(|_| Err(gone(&id))), &mut out);
        }
        out.first_error = first.map(|(_, m)| m).unwrap_or_default();
        Ok(Response::new(out))
    }

    #[tracing::instrument(skip_all, fields(scene = %request.get_ref().scene_id))]
    async fn control(&self, request: Request<pb::ControlRequest>) -> Result<Response<pb::ControlResponse>, Status> {
        let r = request.into_inner();
        let scene = self.registry.get(&r.scene_id)?;
        let mode = run_mode(r.mode, "mode")?;
        let factor = r.real_time_factor.map(request::real_time_factor).transpose()?;
        let c = scene.ask(|reply| Command::Control(mode, factor, reply)).await?;
        let mode = convert::mode_message(c.mode) as i32;
        Ok(Response::new(pb::ControlResponse { mode, real_time_factor: c.factor, time: c.time }))
    }

    #[tracing::instrument(skip_all, fields(scene = %request.get_ref().scene_id))]
    async fn step(&self, request: Request<pb::StepRequest>) -> Result<Response<pb::StepResponse>, Status> {
        let r = request.into_inner();
        let scene = self.registry.get(&r.scene_id)?;
        let amount = match r.amount {
            Some(pb::step_request::Amount::Steps(n)) => Amount::Steps(n),
            Some(pb::step_request::Amount::Seconds(s)) => Amount::Seconds(s),
            None => return Err(ServiceError::bad("amount", "give steps or seconds").into()),
        };
        let amount = request::amount(amount)?;
        let s = scene.ask(|reply| Command::Step(amount, reply)).await?;
        Ok(Response::new(pb::StepResponse { time: s.time, steps: s.steps, total_steps: s.total_steps }))
    }

    type StreamHeightFieldStream = FrameStream;

    #[tracing::instrument(skip_all, fields(scene = %request.get_ref().scene_id))]
    async fn stream_height_field(
        &self,
        request: Request<pb::StreamHeightFieldRequest>,
    ) -> Result<Response<FrameStream>, Status> {
        let r = request.into_inner();
        let scene = self.registry.get(&r.scene_id)?;
        let spec = request::frame_spec(&convert::stream_request(&r)?, &scene.scene, &self.registry.config().limits)?;
        let permit = self.registry.stream_permit(&spec)?;
        let slot = scene.ask(|reply| Command::Subscribe(spec, reply)).await?;
        Ok(Response::new(Box::pin(frames(slot, permit, self.registry.clone()))))
    }

    type StreamObjectStatesStream = ObjectFrameStream;

    #[tracing::instrument(skip_all, fields(scene = %request.get_ref().scene_id))]
    async fn stream_object_states(
        &self,
        request: Request<pb::StreamObjectStatesRequest>,
    ) -> Result<Response<ObjectFrameStream>, Status> {
        let r = request.into_inner();
        let scene = self.registry.get(&r.scene_id)?;
        let rate = request::rate(r.rate)?;
        let permit = self.registry.object_stream_permit()?;
        let slot = scene.ask(|reply| Command::SubscribeObjects(rate, reply)).await?;
        Ok(Response::new(Box::pin(object_frames(slot, permit, self.registry.clone()))))
    }

    #[tracing::instrument(level = "debug", skip_all, fields(scene = %request.get_ref().scene_id))]
    async fn sample_heights(
        &self,
        request: Request<pb::SampleHeightsRequest>,
    ) -> Result<Response<pb::SampleHeightsResponse>, Status> {
        let r = request.into_inner();
        let scene = self.registry.get(&r.scene_id)?;
        let limits = &self.registry.config().limits;
        // Counted before anything is decoded: a huge request costs no more than its check.
        request::sample_count(r.points.len(), limits).map_err(ServiceError::from)?;
        let points: Vec<DVec2> =
            r.points.iter().enumerate().map(|(i, p)| point(p, &format!("points[{i}]"))).collect::<Result<_, _>>()?;
        let points = request::sample_points(points, &scene.scene, limits)?;
        let (time, samples) = scene.ask(|reply| Command::Sample(points, reply)).await?;
        let samples = samples
            .into_iter()
            .map(|s| pb::PointSample {
                height: s.height as f64,
                velocity: Some(pb::Vec2 { x: s.velocity.x as f64, y: s.velocity.y as f64 }),
                bed: s.bed as f64,
                surface: s.surface as f64,
            })
            .collect();
        Ok(Response::new(pb::SampleHeightsResponse { time, samples }))
    }

    #[tracing::instrument(level = "debug", skip_all, fields(scene = %request.get_ref().scene_id))]
    async fn get_stats(&self, request: Request<pb::GetStatsRequest>) -> Result<Response<pb::SceneStats>, Status> {
        let scene = self.registry.get(&request.get_ref().scene_id)?;
        Ok(Response::new(convert::stats_message(scene.ask(Command::Stats).await?)))
    }

    #[tracing::instrument(skip_all, fields(scene = %request.get_ref().scene_id))]
    async fn enable_shared_memory(
        &self,
        request: Request<pb::EnableSharedMemoryRequest>,
    ) -> Result<Response<pb::EnableSharedMemoryResponse>, Status> {
        let r = request.into_inner();
        let scene = self.registry.get(&r.scene_id)?;
        self.registry.check_shm_enabled("")?;
        let rate = request::rate(r.rate)?;
        let raster = convert::raster_request(r.region.as_ref(), r.cell, r.raster, r.height)?;
        let spec = request::raster_spec(&raster, &scene.scene, &self.registry.config().limits)?;
        Ok(Response::new(convert::shm_message(scene.ask(|reply| Command::EnableShm(spec, rate, reply)).await?)))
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

    #[tracing::instrument(skip_all, fields(scene = %request.get_ref().scene_id))]
    async fn set_terrain(
        &self,
        request: Request<pb::SetTerrainRequest>,
    ) -> Result<Response<pb::SetTerrainResponse>, Status> {
        let r = request.into_inner();
        let scene = self.registry.get(&r.scene_id)?;
        let max_cells = self.registry.config().limits.max_terrain_cells;
        let keys = convert::terrain_keys((&r.heightmap, &r.layers), ("", "layers"), &scene.scene, max_cells)?;
        let (time, cells) = scene.ask(|reply| Command::SetTerrain(Box::new(keys), reply)).await?;
        Ok(Response::new(pb::SetTerrainResponse { time, cells }))
    }

    #[tracing::instrument(skip_all, fields(scene = %request.get_ref().scene_id))]
    async fn edit_terrain(
        &self,
        request: Request<pb::EditTerrainRequest>,
    ) -> Result<Response<pb::EditTerrainResponse>, Status> {
        let r = request.into_inner();
        let scene = self.registry.get(&r.scene_id)?;
        // Counted before the shape is decoded.
        let (n, limit) = (editing_polygon(&r).map_or(0, Vec::len), self.registry.config().limits.max_shape_vertices);
        if n > limit {
            return Err(
                ServiceError::from(LimitError::ShapeVertices { field: "shape.polygon".into(), n, limit }).into()
            );
        }
        let editing = convert::terrain_editing(&r)?;
        let (time, cells) = scene.ask(|reply| Command::EditTerrain(Box::new(editing), reply)).await?;
        Ok(Response::new(pb::EditTerrainResponse { time, cells }))
    }
}

/// The vertices of an `EditTerrain`'s polygon, if it is one, for the vertex limit.
fn editing_polygon(r: &pb::EditTerrainRequest) -> Option<&Vec<pb::Vec2>> {
    match r.shape.as_ref()?.kind.as_ref()? {
        pb::shape::Kind::Polygon(p) => Some(&p.vertices),
        _ => None,
    }
}

/// What a pose stream reports for a pose whose scene stopped before applying it.
fn gone(scene_id: &str) -> ServiceError {
    ServiceError::Stopped(scene_id.to_string())
}

/// The response stream of `StreamHeightField`: frames from `slot` until it closes. Dropping it
/// (the client went away) drops the last reference but the worker's, which then forgets it;
/// the permit goes back to the daemon's stream count with it.
fn frames(
    slot: Arc<Slot>,
    permit: StreamPermit,
    registry: Arc<Registry>,
) -> impl Stream<Item = Result<pb::HeightFrame, Status>> {
    slot_stream(slot, permit, registry, convert::frame_message)
}

/// The response stream of `StreamObjectStates`, as [`frames`].
fn object_frames(
    slot: Arc<Slot<ObjectFrame>>,
    permit: StreamPermit,
    registry: Arc<Registry>,
) -> impl Stream<Item = Result<pb::ObjectStatesFrame, Status>> {
    slot_stream(slot, permit, registry, convert::object_frame_message)
}

/// Frames from `slot`, each as `message` puts it on the wire, until the slot closes; the
/// permit is held as long as the stream. A stream its scene's deletion ends ends with OK; one
/// the daemon's shutdown ends, with UNAVAILABLE saying so (the client reconnects elsewhere).
fn slot_stream<T: Counted + Send + 'static, M>(
    slot: Arc<Slot<T>>,
    permit: StreamPermit,
    registry: Arc<Registry>,
    message: fn(T) -> M,
) -> impl Stream<Item = Result<M, Status>> {
    futures_util::stream::unfold(Some((slot, permit)), move |state| {
        let registry = registry.clone();
        async move {
            let (slot, permit) = state?;
            match slot.next().await {
                Some(frame) => {
                    let frame = frame.map(message).map_err(|e| ServiceError::from(e).into());
                    Some((frame, Some((slot, permit))))
                }
                None if registry.draining() => Some((Err(ServiceError::Draining.into()), None)),
                None => None,
            }
        }
    })
}
