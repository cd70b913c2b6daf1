//! The device and the compute pipelines, created once per process and shared by every scene
//! (per-scene buffers live in [`super::GpuSolver`]).

use std::sync::Arc;

/// Why no GPU solver could be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GpuError {
    /// No adapter of the kind asked for.
    #[error("no GPU adapter found ({0})")]
    NoAdapter(String),
    /// The adapter refused a device.
    #[error("GPU device request failed: {0}")]
    Device(String),
    /// The scene needs something the GPU backend does not do yet.
    #[error("the GPU backend does not support {0} yet; use --backend cpu")]
    Unsupported(String),
    /// The scene is not acceptable.
    #[error(transparent)]
    Scene(#[from] crate::scene::SceneError),
}

/// Which adapters may be used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AdapterChoice {
    /// A hardware GPU if there is one, else a software one (lavapipe).
    Any,
    /// Only a hardware GPU.
    Hardware,
}

macro_rules! shader {
    ($file:literal) => {
        concat!(
            include_str!("../../../shaders/common.wgsl"),
            include_str!("../../../shaders/control.wgsl"),
            include_str!("../../../shaders/pair.wgsl"),
            include_str!(concat!("../../../shaders/", $file))
        )
    };
}

/// A shader of an adaptive smoothing length's passes: [`shader!`] with `adaptive.wgsl`.
macro_rules! adaptive_shader {
    ($file:literal) => {
        concat!(
            include_str!("../../../shaders/common.wgsl"),
            include_str!("../../../shaders/control.wgsl"),
            include_str!("../../../shaders/pair.wgsl"),
            include_str!("../../../shaders/adaptive.wgsl"),
            include_str!(concat!("../../../shaders/", $file))
        )
    };
}

/// Every compute pipeline, one per shader file (one per entry point of `reach_dilate.wgsl`).
#[derive(Debug)]
pub struct Pipelines {
    pub integrate: wgpu::ComputePipeline,
    pub grid_count: wgpu::ComputePipeline,
    pub scan_block: wgpu::ComputePipeline,
    pub grid_scatter: wgpu::ComputePipeline,
    pub cell_order: wgpu::ComputePipeline,
    pub reorder_scalar: wgpu::ComputePipeline,
    pub height: wgpu::ComputePipeline,
    pub forces: wgpu::ComputePipeline,
    pub signal: wgpu::ComputePipeline,
    pub raster: wgpu::ComputePipeline,
    pub object_place: wgpu::ComputePipeline,
    pub object_force: wgpu::ComputePipeline,
    pub object_loads: wgpu::ComputePipeline,
    pub object_push: wgpu::ComputePipeline,
    pub object_impulse: wgpu::ComputePipeline,
    pub height_adaptive: wgpu::ComputePipeline,
    pub reach_own: wgpu::ComputePipeline,
    pub reach_dilate_x: wgpu::ComputePipeline,
    pub reach_dilate_y: wgpu::ComputePipeline,
    pub pressure_adaptive: wgpu::ComputePipeline,
    pub viscosity_adaptive: wgpu::ComputePipeline,
    pub object_force_adaptive: wgpu::ComputePipeline,
    pub object_loads_adaptive: wgpu::ComputePipeline,
    pub raster_adaptive: wgpu::ComputePipeline,
    pub terrain: wgpu::ComputePipeline,
    pub terrain_kernel: wgpu::ComputePipeline,
}

/// The most storage buffers one pass binds: the object-loads passes (`shaders/object_loads*.wgsl`),
/// eleven, over WebGPU's default limit of eight. The device is asked for the adapter's own
/// limits, which on Vulkan, Metal and DX12 hardware and on lavapipe allow more; an adapter that
/// does not is refused by name when the context opens rather than when a scene's pass would
/// fail to build.
pub const MOST_STORAGE_BUFFERS: u32 = 11;

/// The features per-pass GPU times need (asked for where the adapter has them).
const TIMING: wgpu::Features = wgpu::Features::TIMESTAMP_QUERY.union(wgpu::Features::TIMESTAMP_QUERY_INSIDE_ENCODERS);

/// Every Vulkan, Metal or DX12 adapter (compute needs no GL, and probing GL only logs EGL
/// failures), in the order wgpu lists them.
fn enumerate() -> Vec<wgpu::Adapter> {
    let backends = wgpu::Backends::PRIMARY;
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
        backends,
        ..wgpu::InstanceDescriptor::new_without_display_handle_from_env()
    });
    pollster::block_on(instance.enumerate_adapters(backends))
}

/// The adapter `choice` takes: the first hardware one swp can run on, else (for
/// [`AdapterChoice::Any`]) the first it can run on of any kind, else the first of its kind (which
/// [`GpuContext::new`] then refuses by name).
fn pick(adapters: &[wgpu::Adapter], choice: AdapterChoice) -> Option<usize> {
    let is_hardware = |a: &wgpu::Adapter| a.get_info().device_type != wgpu::DeviceType::Cpu;
    let allowed = |a: &wgpu::Adapter| choice == AdapterChoice::Any || is_hardware(a);
    adapters
        .iter()
        .position(|a| is_hardware(a) && unusable(a).is_none())
        .or_else(|| adapters.iter().position(|a| allowed(a) && unusable(a).is_none()))
        .or_else(|| adapters.iter().position(allowed))
}

/// Why swp cannot run on `adapter`, if it cannot: the object passes bind
/// [`MOST_STORAGE_BUFFERS`] storage buffers in one stage.
fn unusable(adapter: &wgpu::Adapter) -> Option<String> {
    let storage = adapter.limits().max_storage_buffers_per_shader_stage;
    (storage < MOST_STORAGE_BUFFERS).then(|| {
        format!("allows {storage} storage buffers per shader stage; the object passes bind {MOST_STORAGE_BUFFERS}")
    })
}

/// One adapter as `swp adapters` reports it: what it is, the limits and features swp's passes
/// depend on, and whether the GPU backend would take it.
#[derive(Debug, Clone, serde::Serialize)]
pub struct AdapterReport {
    /// The adapter's name.
    pub name: String,
    /// Its kind ([`crate::solver::BackendInfo::adapter_type`]).
    pub adapter_type: &'static str,
    /// Vulkan, Metal or DX12.
    pub backend: String,
    /// PCI vendor and device ids (0 where the backend gives none).
    pub vendor: u32,
    /// See `vendor`.
    pub device: u32,
    /// Driver name and version, as the driver reports them.
    pub driver: String,
    /// See `driver`.
    pub driver_info: String,
    /// Storage buffers one shader stage may bind (swp needs [`MOST_STORAGE_BUFFERS`]).
    pub max_storage_buffers_per_shader_stage: u32,
    /// Largest storage binding, bytes: bounds the particles one set holds.
    pub max_storage_buffer_binding_size: u64,
    /// Workgroups per dispatch dimension: bounds the particles one pass covers.
    pub max_compute_workgroups_per_dimension: u32,
    /// Timestamp queries inside encoders: per-pass GPU times.
    pub timestamps: bool,
    /// Subgroup operations.
    pub subgroups: bool,
    /// Why swp cannot run on it, or `None` where it can.
    pub unusable: Option<String>,
    /// Whether `--backend gpu` takes it (`auto` takes it where it is hardware).
    pub chosen: bool,
}

/// Every adapter this process can see (`swp adapters`; `--json` prints it as an array).
#[derive(Debug, Clone, serde::Serialize)]
#[serde(transparent)]
pub struct Adapters(pub Vec<AdapterReport>);

impl Adapters {
    /// Whether some hardware adapter can run swp (`swp adapters --require-hardware`).
    pub fn has_hardware(&self) -> bool {
        self.0.iter().any(|a| a.adapter_type != "software" && a.unusable.is_none())
    }
}

/// One line per adapter: the chosen one marked `*`, then what it is and what it lacks.
impl std::fmt::Display for Adapters {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.0.is_empty() {
            return writeln!(f, "no Vulkan, Metal or DX12 adapter");
        }
        for a in &self.0 {
            writeln!(
                f,
                "{} {} ({}, {}; driver {} {}): {} storage buffers per stage, timestamps {}, subgroups {}{}",
                if a.chosen { "*" } else { " " },
                a.name,
                a.adapter_type,
                a.backend,
                a.driver,
                a.driver_info,
                a.max_storage_buffers_per_shader_stage,
                if a.timestamps { "yes" } else { "no" },
                if a.subgroups { "yes" } else { "no" },
                a.unusable.as_ref().map_or(String::new(), |why| format!("; unusable: {why}")),
            )?;
        }
        Ok(())
    }
}

/// Every adapter this process can see, for `swp adapters` and `scripts/gpu-check.sh`.
pub fn adapters() -> Adapters {
    let adapters = enumerate();
    let chosen = pick(&adapters, AdapterChoice::Any);
    let reports = adapters
        .iter()
        .enumerate()
        .map(|(i, a)| {
            let (info, limits, features) = (a.get_info(), a.limits(), a.features());
            AdapterReport {
                adapter_type: adapter_type(info.device_type),
                backend: format!("{:?}", info.backend),
                vendor: info.vendor,
                device: info.device,
                driver: info.driver.clone(),
                driver_info: info.driver_info.clone(),
                max_storage_buffers_per_shader_stage: limits.max_storage_buffers_per_shader_stage,
                max_storage_buffer_binding_size: limits.max_storage_buffer_binding_size,
                max_compute_workgroups_per_dimension: limits.max_compute_workgroups_per_dimension,
                timestamps: features.contains(TIMING),
                subgroups: features.contains(wgpu::Features::SUBGROUP),
                unusable: unusable(a),
                chosen: chosen == Some(i),
                name: info.name,
            }
        })
        .collect();
    Adapters(reports)
}

/// A device with its queue and compiled pipelines.
#[derive(Debug)]
pub struct GpuContext {
    /// The logical device every scene on this adapter allocates from.
    pub device: wgpu::Device,
    /// Its queue: one per device, shared by the scenes' submissions.
    pub queue: wgpu::Queue,
    /// The adapter, for reports (name, type, backend).
    pub info: wgpu::AdapterInfo,
    /// Every compute pipeline, compiled once.
    pub pipelines: Pipelines,
    /// Whether passes can be timed with timestamps written between them (then per-pass GPU
    /// times are in the step statistics).
    pub timestamps: bool,
    /// Read-backs still to fail on purpose: see [`GpuContext::fail_readbacks`].
    failures: std::sync::atomic::AtomicU32,
}

/// Keeps the Vulkan loader quiet in a process with no display: call first thing in `main`,
/// before any thread starts (it sets an environment variable, which is only sound while the
/// process has one thread). Mesa's device-select layer, loaded into every Vulkan instance,
/// connects to a Wayland or X display to learn which GPU it shows, and without one prints
/// "error: XDG_RUNTIME_DIR is invalid or not set" from libwayland though nothing failed. swp
/// renders nothing and chooses its adapter itself, so it turns the layer off with the layer's
/// own switch, `NODEVICE_SELECT=1`, unless the environment already says otherwise.
pub fn quiet_vulkan_loader() {
    if std::env::var_os("NODEVICE_SELECT").is_none() {
        std::env::set_var("NODEVICE_SELECT", "1");
    }
}

/// A wgpu device type as reports spell it: see [`crate::solver::BackendInfo::adapter_type`].
pub fn adapter_type(device_type: wgpu::DeviceType) -> &'static str {
    match device_type {
        wgpu::DeviceType::DiscreteGpu => "discrete-gpu",
        wgpu::DeviceType::IntegratedGpu => "integrated-gpu",
        wgpu::DeviceType::VirtualGpu => "virtual-gpu",
        wgpu::DeviceType::Cpu => "software",
        wgpu::DeviceType::Other => "other",
    }
}

impl GpuContext {
    /// Makes the next `n` read-backs on this device fail with [`DeviceError::Injected`]
    /// instead of returning data, as a lost device would: the tests of every caller's failure
    /// path use it, since a real device cannot be made to fail on cue.
    ///
    /// [`DeviceError::Injected`]: crate::solver::DeviceError::Injected
    pub fn fail_readbacks(&self, n: u32) {
        self.failures.store(n, std::sync::atomic::Ordering::SeqCst);
    }

    /// Takes one injected failure, if any are left.
    pub(crate) fn injected_failure(&self) -> bool {
        use std::sync::atomic::Ordering;
        self.failures.fetch_update(Ordering::SeqCst, Ordering::SeqCst, |n| n.checked_sub(1)).is_ok()
    }

    /// Opens an adapter of the kind asked for and compiles every pipeline.
    pub fn new(choice: AdapterChoice) -> Result<Arc<GpuContext>, GpuError> {
        let adapters = enumerate();
        let names: Vec<String> =
            adapters.iter().map(|a| format!("{} ({:?})", a.get_info().name, a.get_info().device_type)).collect();
        let adapter = pick(&adapters, choice).and_then(|i| adapters.into_iter().nth(i)).ok_or_else(|| {
            let seen = if names.is_empty() { "none at all".to_string() } else { names.join(", ") };
            GpuError::NoAdapter(format!("wanted {choice:?}; adapters: {seen}"))
        })?;
        let info = adapter.get_info();
        if let Some(why) = unusable(&adapter) {
            return Err(GpuError::Device(format!("{}: {why}", info.name)));
        }
        let timestamps = adapter.features().contains(TIMING);
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("swp"),
            required_features: if timestamps { TIMING } else { wgpu::Features::empty() },
            required_limits: adapter.limits(),
            ..Default::default()
        }))
        .map_err(|e| GpuError::Device(e.to_string()))?;
        let make_entry = |label: &str, source: &'static str, entry: &str| {
            let module = super::trusted::module(&device, label, source);
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(label),
                layout: None,
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        let make = |label: &str, source: &'static str| make_entry(label, source, "main");
        let scan = |label: &str, source: &'static str| make(label, source);
        let pipelines = Pipelines {
            integrate: make("integrate", shader!("integrate.wgsl")),
            grid_count: make("grid-count", shader!("grid_count.wgsl")),
            scan_block: scan("scan-block", include_str!("../../../shaders/scan_block.wgsl")),
            grid_scatter: make("grid-scatter", shader!("grid_scatter.wgsl")),
            cell_order: make("cell-order", shader!("cell_order.wgsl")),
            reorder_scalar: make("reorder-scalar", shader!("reorder_scalar.wgsl")),
            height: make("height", concat!(shader!("height.wgsl"), include_str!("../../../shaders/step_close.wgsl"))),
            forces: make("forces", shader!("forces.wgsl")),
            signal: make("signal", shader!("signal.wgsl")),
            raster: make("raster", shader!("raster.wgsl")),
            object_place: make("object-place", shader!("object_place.wgsl")),
            object_force: make("object-force", shader!("object_force.wgsl")),
            object_loads: make("object-loads", shader!("object_loads.wgsl")),
            object_push: make("object-push", shader!("object_push.wgsl")),
            object_impulse: make("object-impulse", shader!("object_impulse.wgsl")),
            height_adaptive: make(
                "height-adaptive",
                concat!(adaptive_shader!("height_adaptive.wgsl"), include_str!("../../../shaders/step_close.wgsl")),
            ),
            reach_own: make("reach-own", adaptive_shader!("reach_own.wgsl")),
            reach_dilate_x: make_entry("reach-dilate-x", adaptive_shader!("reach_dilate.wgsl"), "dilate_x"),
            reach_dilate_y: make_entry("reach-dilate-y", adaptive_shader!("reach_dilate.wgsl"), "dilate_y"),
            pressure_adaptive: make("pressure-adaptive", adaptive_shader!("pressure_adaptive.wgsl")),
            viscosity_adaptive: make("viscosity-adaptive", adaptive_shader!("viscosity_adaptive.wgsl")),
            object_force_adaptive: make("object-force-adaptive", adaptive_shader!("object_force_adaptive.wgsl")),
            object_loads_adaptive: make("object-loads-adaptive", adaptive_shader!("object_loads_adaptive.wgsl")),
            raster_adaptive: make("raster-adaptive", adaptive_shader!("raster_adaptive.wgsl")),
            terrain: make("terrain", shader!("terrain.wgsl")),
            terrain_kernel: make_entry("terrain-kernel", shader!("terrain.wgsl"), "main_kernel"),
        };
        let kind = adapter_type(info.device_type);
        tracing::info!(adapter = %info.name, backend = ?info.backend, adapter_type = kind, "GPU ready");
        if info.device_type == wgpu::DeviceType::Cpu {
            tracing::warn!(adapter = %info.name, "software GPU adapter: slower than the CPU backend");
        }
        Ok(Arc::new(GpuContext { device, queue, info, pipelines, timestamps, failures: Default::default() }))
    }

    /// Whether the adapter is a hardware GPU.
    pub fn is_hardware(&self) -> bool {
        self.info.device_type != wgpu::DeviceType::Cpu
    }

    /// The adapter's type as reports spell it ([`BackendInfo::adapter_type`]).
    ///
    /// [`BackendInfo::adapter_type`]: crate::solver::BackendInfo::adapter_type
    pub fn adapter_type(&self) -> &'static str {
        adapter_type(self.info.device_type)
    }
}
