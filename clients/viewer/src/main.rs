//! `swp-viewer`: subscribes to a scene's shared-memory height service and draws the water to
//! PNG frames (and live in a window when built with `--features window` and a display), or
//! draws the height field a `swp simulate` run wrote (`--from DIR`).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use clap::Parser;
use swp::shm::{FrameHeader, HeightSubscriber, ShmObject};
use swp_viewer::{render, write_png, Style};

/// Draws the water swpd publishes to shared memory.
#[derive(Debug, Parser)]
#[command(version)]
struct Args {
    /// The height service (`EnableSharedMemory` returns it; the demo's is swp/scene-1/height).
    #[arg(long, default_value = "swp/scene-1/height")]
    service: String,
    /// The objects service (states and outlines). Default: the height service's sibling `…/objects`.
    #[arg(long)]
    objects: Option<String>,
    /// Directory for the PNG frames (`frame-SEQUENCE.png`); none: no files.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Frames to draw, then exit (0: until stopped).
    #[arg(long, default_value_t = 1)]
    frames: u64,
    /// Draw every k-th frame received.
    #[arg(long, default_value_t = 1)]
    every: u64,
    /// Pixels per cell.
    #[arg(long, default_value_t = 4)]
    scale: usize,
    /// Depth drawn as the deepest blue, m.
    #[arg(long, default_value_t = 0.5)]
    full_depth: f32,
    /// Seconds to wait for the service and for each frame.
    #[arg(long, default_value_t = 30.0)]
    timeout: f64,
    /// Show the frames in a window (needs `--features window` and a display).
    #[arg(long)]
    window: bool,
    /// Draw the `heights.npy` of a `swp simulate` output folder (placed by its `meta.json`)
    /// into `--out` as `frame-000000.png`, instead of subscribing. Objects are not drawn:
    /// the folder does not say where they are.
    #[arg(long, conflicts_with_all = ["service", "objects", "frames", "every", "window"])]
    from: Option<PathBuf>,
}

fn main() -> anyhow::Result<()> {
    swp::logs::init(swp::logs::LogFormat::Text, "error");
    let args = Args::parse();
    if args.every == 0 || args.scale == 0 {
        bail!("--every and --scale must be at least 1");
    }
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let objects = args.objects.clone().unwrap_or_else(|| match args.service.strip_suffix("/height") {
        Some(root) => format!("{root}/objects"),
        None => format!("{}/objects", args.service),
    });
    let style = Style { scale: args.scale, full_depth: args.full_depth, ..Style::default() };
    if let Some(run) = &args.from {
        let out = args.out.as_ref().context("--from needs --out, the folder to draw into")?;
        let (header, heights, ground) = swp_viewer::read_run(run)?;
        let path = out.join("frame-000000.png");
        write_png(&render(&header, &heights, ground.as_deref(), &[], &style), &path)?;
        println!("{} t={:.3}s {}x{} cells -> {}", run.display(), header.time, header.nx, header.ny, path.display());
        return Ok(());
    }
    let timeout = Duration::from_secs_f64(args.timeout);
    let sub = open(&args.service, &objects, timeout)?;
    // The ground, where the daemon publishes it beside the heights (the newest one is kept).
    let ground_sub = args
        .service
        .strip_suffix("/height")
        .and_then(|root| HeightSubscriber::open(&format!("{root}/terrain"), None).ok());
    let mut ground: Option<Vec<f32>> = None;
    let mut window = Window::new(args.window)?;
    let (mut drawn, mut received) = (0u64, 0u64);
    let mut outlines = Outlines::default();
    let mut last = Instant::now();
    while args.frames == 0 || drawn < args.frames {
        let Some(frame) = sub.receive()? else {
            if last.elapsed() > timeout {
                bail!("no frame from {} for {:?}", args.service, timeout);
            }
            if !window.alive() {
                break;
            }
            std::thread::sleep(Duration::from_millis(2));
            continue;
        };
        last = Instant::now();
        received += 1;
        if (received - 1) % args.every != 0 {
            continue;
        }
        let h = *frame.header();
        while let Some(g) = ground_sub.as_ref().map(|s| s.receive()).transpose()?.flatten() {
            ground = Some(g.heights().to_vec());
        }
        let img = render(&h, frame.heights(), ground.as_deref(), outlines.of(&sub, &h)?, &style);
        drop(frame); // the sample goes back to the publisher before the PNG is compressed
        if let Some(dir) = &args.out {
            let path = dir.join(format!("frame-{:06}.png", h.sequence));
            write_png(&img, &path)?;
            println!("{} t={:.3}s {}x{} cells -> {}", h.scene_id(), h.time, h.nx, h.ny, path.display());
        }
        window.show(&img)?;
        drawn += 1;
    }
    Ok(())
}

/// The newest object outlines received, with the sequence of their frame.
#[derive(Default)]
struct Outlines {
    sequence: Option<u64>,
    outlines: Vec<ShmObject>,
}

impl Outlines {
    /// The outlines to draw over frame `h`: none if it has none, else those of its frame (sent
    /// just before it; a renderer that has only just connected waits a moment for them).
    fn of(&mut self, sub: &HeightSubscriber, h: &FrameHeader) -> anyhow::Result<&[ShmObject]> {
        if h.objects == 0 {
            return Ok(&[]);
        }
        let deadline = Instant::now() + Duration::from_millis(200);
        loop {
            if let Some((oh, o)) = sub.latest_objects()? {
                (self.sequence, self.outlines) = (Some(oh.sequence), o);
            }
            if self.sequence.is_some_and(|s| s >= h.sequence) || Instant::now() > deadline {
                return Ok(&self.outlines);
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}

/// Subscribes, waiting up to `timeout` for the daemon to create the services.
fn open(service: &str, objects: &str, timeout: Duration) -> anyhow::Result<HeightSubscriber> {
    let started = Instant::now();
    loop {
        // Outlines are optional: a daemon always creates both, but an older one may not.
        match HeightSubscriber::open(service, Some(objects)).or_else(|_| HeightSubscriber::open(service, None)) {
            Ok(s) => return Ok(s),
            Err(e) if started.elapsed() > timeout => return Err(e).context("is swpd running with the path on?"),
            Err(_) => std::thread::sleep(Duration::from_millis(100)),
        }
    }
}

/// A live window, opened at the first frame's size.
#[cfg(feature = "window")]
struct Window {
    wanted: bool,
    win: Option<minifb::Window>,
}

#[cfg(feature = "window")]
impl Window {
    fn new(wanted: bool) -> anyhow::Result<Window> {
        if wanted && std::env::var_os("DISPLAY").is_none() && std::env::var_os("WAYLAND_DISPLAY").is_none() {
            bail!("--window: no display (DISPLAY and WAYLAND_DISPLAY are unset); write PNG frames with --out");
        }
        Ok(Window { wanted, win: None })
    }

    /// False once the user closed it.
    fn alive(&self) -> bool {
        self.win.as_ref().is_none_or(|w| w.is_open())
    }

    fn show(&mut self, img: &swp_viewer::Image) -> anyhow::Result<()> {
        if !self.wanted {
            return Ok(());
        }
        if self.win.is_none() {
            let w = minifb::Window::new("swp-viewer", img.width, img.height, minifb::WindowOptions::default())?;
            self.win = Some(w);
        }
        let w = self.win.as_mut().expect("opened above");
        let pixels: Vec<u32> =
            img.rgb.chunks_exact(3).map(|p| (p[0] as u32) << 16 | (p[1] as u32) << 8 | p[2] as u32).collect();
        w.update_with_buffer(&pixels, img.width, img.height)?;
        Ok(())
    }
}

#[cfg(not(feature = "window"))]
struct Window;

#[cfg(not(feature = "window"))]
impl Window {
    fn new(wanted: bool) -> anyhow::Result<Window> {
        if wanted {
            bail!("--window needs a viewer built with `--features window`");
        }
        Ok(Window)
    }

    fn alive(&self) -> bool {
        true
    }

    fn show(&mut self, _img: &swp_viewer::Image) -> anyhow::Result<()> {
        Ok(())
    }
}
