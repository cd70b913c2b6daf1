//! # swp-viewer
//!
//! Draws what `swpd` publishes to shared memory: the height map shaded like water (colour by
//! depth, light from the surface normal, dry ground as sand, hill-shaded by the ground's slope
//! and tinted by its elevation where the scene has terrain) with the objects' outlines filled
//! on top. [`render`] turns one frame into an RGB image; [`write_png`] saves it; the binary
//! subscribes and writes PNG frames (and, built with `--features window`, shows them live).

use std::path::Path;

use swp::shm::{FrameHeader, ShmObject};

/// An RGB image, row-major from the top row, 3 bytes a pixel.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    /// Pixels across.
    pub width: usize,
    /// Pixels down.
    pub height: usize,
    /// `[r, g, b]` per pixel.
    pub rgb: Vec<u8>,
}

impl Image {
    /// The pixel at column `x`, row `y` (row 0 at the top).
    pub fn pixel(&self, x: usize, y: usize) -> [u8; 3] {
        let k = 3 * (y * self.width + x);
        [self.rgb[k], self.rgb[k + 1], self.rgb[k + 2]]
    }
}

/// How the water is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Style {
    /// Pixels per cell along each axis.
    pub scale: usize,
    /// Depth drawn as the deepest blue, m; deeper water looks the same.
    pub full_depth: f32,
    /// Water shallower than this is drawn as dry ground, m.
    pub dry: f32,
    /// How much the slope shades (the normal's height exaggeration).
    pub relief: f32,
}

impl Default for Style {
    fn default() -> Style {
        Style { scale: 4, full_depth: 0.5, dry: 1e-3, relief: 6.0 }
    }
}

const SAND: [f32; 3] = [0.76, 0.70, 0.55];
/// High dry ground is tinted towards this (grass).
const GRASS: [f32; 3] = [0.42, 0.55, 0.30];
/// Ground this far above the lowest cell is drawn as grass, m.
const GRASS_ABOVE: f32 = 0.3;
const SHALLOW: [f32; 3] = [0.45, 0.80, 0.90];
const DEEP: [f32; 3] = [0.02, 0.18, 0.42];
/// Objects are filled with this colour.
pub const HULL: [u8; 3] = [0x6b, 0x3e, 0x26];
/// And rimmed with this one.
pub const EDGE: [u8; 3] = [0xf2, 0xe8, 0xd5];

/// Draws one frame: `heights` row-major (`nx · ny`, row 0 at the bottom: world y grows up,
/// image rows grow down, so the image is flipped), objects filled over the water. `ground`,
/// the bed at the same cells (the daemon's `terrain` service, a run's `terrain.npy`), shades
/// dry land by its slope and tints it by its elevation; without it dry land is flat sand.
pub fn render(
    header: &FrameHeader,
    heights: &[f32],
    ground: Option<&[f32]>,
    outlines: &[ShmObject],
    style: &Style,
) -> Image {
    let (nx, ny, s) = (header.nx as usize, header.ny as usize, style.scale.max(1));
    assert_eq!(heights.len(), nx * ny, "a frame holds nx·ny heights");
    let ground = ground.filter(|g| g.len() == nx * ny);
    let (width, height) = (nx * s, ny * s);
    let mut img = Image { width, height, rgb: vec![0; width * height * 3] };
    let slope = |field: &[f32], i: usize, j: usize| {
        let at = |i: isize, j: isize| {
            field[(j.clamp(0, ny as isize - 1) as usize) * nx + i.clamp(0, nx as isize - 1) as usize]
        };
        let (ii, jj) = (i as isize, j as isize);
        let dx = (at(ii + 1, jj) - at(ii - 1, jj)) / (2.0 * header.cell as f32);
        let dy = (at(ii, jj + 1) - at(ii, jj - 1)) / (2.0 * header.cell as f32);
        glam::Vec3::new(-style.relief * dx, -style.relief * dy, 1.0).normalize()
    };
    let lowest = ground.map_or(0.0, |g| g.iter().copied().fold(f32::INFINITY, f32::min));
    // Light from the upper left, a little above the horizon of the surface.
    let light = glam::Vec3::new(-0.5, 0.5, 0.7).normalize();
    for j in 0..ny {
        for i in 0..nx {
            let h = heights[j * nx + i];
            let colour = if h.is_nan() || h <= style.dry {
                match ground {
                    None => SAND,
                    Some(g) => {
                        let lit = 0.45 + 0.55 * slope(g, i, j).dot(light).max(0.0);
                        let t = ((g[j * nx + i] - lowest) / GRASS_ABOVE).clamp(0.0, 1.0);
                        [0, 1, 2].map(|k| (SAND[k] + (GRASS[k] - SAND[k]) * t) * lit)
                    }
                }
            } else {
                let lit = 0.55 + 0.45 * slope(heights, i, j).dot(light).max(0.0);
                let t = (h / style.full_depth).clamp(0.0, 1.0).sqrt();
                [0, 1, 2].map(|k| (SHALLOW[k] + (DEEP[k] - SHALLOW[k]) * t) * lit)
            };
            let rgb = colour.map(|c| (c.clamp(0.0, 1.0) * 255.0).round() as u8);
            for py in 0..s {
                let row = (ny - 1 - j) * s + py;
                for px in 0..s {
                    let k = 3 * (row * width + i * s + px);
                    img.rgb[k..k + 3].copy_from_slice(&rgb);
                }
            }
        }
    }
    for o in outlines {
        fill_outline(&mut img, header, o, s);
    }
    img
}

/// Fills an object's outline (even-odd scanlines at pixel centres) with a one-pixel rim where
/// the inside meets the outside, in the frame's pixel grid.
fn fill_outline(img: &mut Image, header: &FrameHeader, o: &ShmObject, scale: usize) {
    let px = (header.cell / scale as f64) as f32;
    let (ox, oy) = (header.origin_x as f32, header.origin_y as f32);
    // Vertices in pixel coordinates, y down.
    let v: Vec<[f32; 2]> =
        o.points().iter().map(|p| [(p[0] - ox) / px, img.height as f32 - (p[1] - oy) / px]).collect();
    if v.len() < 3 {
        return;
    }
    // Work in the outline's bounding box (one pixel wider, for the rim test).
    let (lo, hi) = v.iter().fold(([f32::MAX; 2], [f32::MIN; 2]), |(lo, hi), p| {
        ([lo[0].min(p[0]), lo[1].min(p[1])], [hi[0].max(p[0]), hi[1].max(p[1])])
    });
    let clamp = |t: f32, n: usize| (t.max(0.0) as usize).min(n);
    let (x_lo, x_hi) = (clamp(lo[0] - 1.0, img.width), clamp(hi[0] + 2.0, img.width));
    let (y_lo, y_hi) = (clamp(lo[1] - 1.0, img.height), clamp(hi[1] + 2.0, img.height));
    let (w, h) = (x_hi - x_lo, y_hi - y_lo);
    let mut inside = vec![false; w * h];
    for r in 0..h {
        let row = y_lo + r;
        let y = row as f32 + 0.5;
        let mut xs: Vec<f32> = Vec::new();
        for (a, b) in v.iter().zip(v.iter().cycle().skip(1)) {
            if (a[1] <= y) != (b[1] <= y) {
                xs.push(a[0] + (y - a[1]) / (b[1] - a[1]) * (b[0] - a[0]));
            }
        }
        xs.sort_by(f32::total_cmp);
        for pair in xs.chunks_exact(2) {
            let x0 = clamp((pair[0] - 0.5).ceil(), x_hi).max(x_lo) - x_lo;
            let x1 = clamp((pair[1] - 0.5).floor() + 1.0, x_hi).max(x_lo) - x_lo;
            inside[r * w..][x0.min(x1)..x1].fill(true);
        }
    }
    let is_in = |x: isize, y: isize| {
        x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h && inside[y as usize * w + x as usize]
    };
    for y in 0..h {
        for x in 0..w {
            if !inside[y * w + x] {
                continue;
            }
            let (xi, yi) = (x as isize, y as isize);
            let rim = !(is_in(xi - 1, yi) && is_in(xi + 1, yi) && is_in(xi, yi - 1) && is_in(xi, yi + 1));
            let k = 3 * ((y_lo + y) * img.width + x_lo + x);
            img.rgb[k..k + 3].copy_from_slice(if rim { &EDGE } else { &HULL });
        }
    }
}

/// The height field of a `swp simulate` output folder: `heights.npy` (`[ny, nx]`, row `j` at
/// world `y`) and, from `meta.json`, where its cells lie and the simulated time, as the header
/// of a frame at sequence 0; and `terrain.npy`, the bed at the same cells, if the run has one.
pub fn read_run(dir: &Path) -> anyhow::Result<(FrameHeader, Vec<f32>, Option<Vec<f32>>)> {
    use anyhow::Context;
    let meta_path = dir.join("meta.json");
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&meta_path).with_context(|| format!("reading {}", meta_path.display()))?)
            .with_context(|| format!("{} is not JSON", meta_path.display()))?;
    let number = |key: &str| meta[key].as_f64().with_context(|| format!("{}: no number {key}", meta_path.display()));
    let origin = |k: usize| {
        meta["origin"][k].as_f64().with_context(|| format!("{}: origin[{k}] is not a number", meta_path.display()))
    };
    let heights_path = dir.join("heights.npy");
    let array = swp::field::read_npy_f32(
        &std::fs::read(&heights_path).with_context(|| format!("reading {}", heights_path.display()))?,
    )
    .with_context(|| heights_path.display().to_string())?;
    let (nx, ny) = (number("nx")? as usize, number("ny")? as usize);
    anyhow::ensure!(
        array.shape == [ny, nx],
        "{}: shape {:?}, but meta.json says [{ny}, {nx}]",
        heights_path.display(),
        array.shape
    );
    let terrain_path = dir.join("terrain.npy");
    let terrain = match terrain_path.exists() {
        false => None,
        true => {
            let t = swp::field::read_npy_f32(
                &std::fs::read(&terrain_path).with_context(|| format!("reading {}", terrain_path.display()))?,
            )
            .with_context(|| terrain_path.display().to_string())?;
            anyhow::ensure!(t.shape == [ny, nx], "{}: shape {:?}, not [{ny}, {nx}]", terrain_path.display(), t.shape);
            Some(t.data)
        }
    };
    let header = FrameHeader {
        time: number("time")?,
        origin_x: origin(0)?,
        origin_y: origin(1)?,
        cell: number("cell")?,
        nx: nx as u32,
        ny: ny as u32,
        ..FrameHeader::default()
    };
    Ok((header, array.data, terrain))
}

/// Writes `img` as an 8-bit RGB PNG, all or nothing (a temporary file renamed into place).
pub fn write_png(img: &Image, path: &Path) -> anyhow::Result<()> {
    let tmp = path.with_extension("png.tmp");
    {
        let file = std::io::BufWriter::new(std::fs::File::create(&tmp)?);
        let mut enc = png::Encoder::new(file, img.width as u32, img.height as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header()?;
        w.write_image_data(&img.rgb)?;
        w.finish()?;
    }
    std::fs::rename(&tmp, path)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec2;

    fn header(nx: u32, ny: u32) -> FrameHeader {
        FrameHeader { nx, ny, cell: 0.1, ..FrameHeader::default() }
    }

    #[test]
    fn deeper_water_is_darker_dry_ground_is_sand_and_rows_flip() {
        let (nx, ny) = (4, 2);
        // Bottom row dry, top row deep.
        let heights = [0.0, 0.0, 0.0, 0.0, 0.4, 0.4, 0.4, 0.4];
        let img = render(&header(nx, ny), &heights, None, &[], &Style { scale: 1, relief: 0.0, ..Style::default() });
        assert_eq!((img.width, img.height), (4, 2));
        let sand = SAND.map(|c| (c * 255.0).round() as u8);
        assert_eq!(img.pixel(0, 1), sand, "world row 0 is the image's bottom row");
        let deep = img.pixel(0, 0);
        assert!(deep[2] > deep[0] && deep[2] < 200, "deep water is a dark blue: {deep:?}");
    }

    /// Dry ground is shaded by its slope and tinted by its elevation: a ridge's two faces are
    /// lit differently, and high ground is greener than low.
    #[test]
    fn dry_ground_is_hill_shaded_and_tinted_by_elevation() {
        let (nx, ny) = (6, 1);
        let heights = vec![0.0; nx];
        // A ridge: up from x = 0 to x = 3, down after.
        let ground = vec![0.0, 0.1, 0.2, 0.3, 0.2, 0.1];
        let style = Style { scale: 1, ..Style::default() };
        let img = render(&header(nx as u32, ny as u32), &heights, Some(&ground), &[], &style);
        let (west, east) = (img.pixel(1, 0), img.pixel(4, 0));
        assert_ne!(west, east, "the faces of the ridge are lit differently");
        let green = |p: [u8; 3]| p[1] as i32 - p[0] as i32;
        assert!(green(img.pixel(3, 0)) > green(img.pixel(0, 0)), "the top is greener than the foot");
        let flat = render(&header(nx as u32, ny as u32), &heights, None, &[], &style);
        assert_eq!(flat.pixel(1, 0), flat.pixel(4, 0), "without ground, dry land is one sand");
    }

    #[test]
    fn objects_are_filled_where_they_are() {
        let (nx, ny) = (20, 20);
        let heights = vec![0.2; nx * ny];
        // A square from (0.5, 0.5) to (1.5, 1.5) m in a 2 m frame: pixels 20..60 at scale 4.
        let square = [[0.5, 0.5], [1.5, 0.5], [1.5, 1.5], [0.5, 1.5]].map(|p| DVec2::new(p[0], p[1]));
        let o = ShmObject::new(1, &swp::solver::ObjectMotion::default(), &square);
        let img = render(&header(nx as u32, ny as u32), &heights, None, &[o], &Style::default());
        assert_eq!((img.width, img.height), (80, 80));
        assert_eq!(img.pixel(40, 40), HULL, "inside the square");
        assert_ne!(img.pixel(10, 10), HULL, "outside it");
        assert_ne!(img.pixel(70, 40), HULL);
        assert_eq!(img.pixel(20, 40), EDGE, "its left rim");
        assert_eq!(img.pixel(40, 20), EDGE, "its top rim");
        assert_eq!(img.pixel(59, 40), EDGE, "its right rim");
    }

    /// A real `swp simulate` folder draws as its height field, placed by its `meta.json`; a
    /// folder whose array and `meta.json` disagree is refused with both shapes named.
    #[test]
    fn a_simulate_output_folder_draws_as_its_height_field() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("run");
        let args = swp::simulate::SimulateArgs {
            scene: None,
            preset: Some("lake-at-rest".into()),
            until: Some(0.01),
            out: out.clone(),
            backend: swp::solver::BackendChoice::Cpu,
            ..Default::default()
        };
        let done = args.load().unwrap().run(&mut |_| {}).unwrap();
        let (h, heights, ground) = read_run(&out).unwrap();
        assert!(ground.is_none(), "a flat scene writes no terrain.npy");
        let m = &done.meta;
        assert_eq!((h.nx as usize, h.ny as usize, h.cell, h.time), (m.nx, m.ny, m.cell, m.time));
        assert_eq!([h.origin_x, h.origin_y], m.origin);
        let img = render(&h, &heights, None, &[], &Style { scale: 1, ..Style::default() });
        assert_eq!((img.width, img.height), (m.nx, m.ny));
        let sand = SAND.map(|c| (c * 255.0).round() as u8);
        assert_ne!(img.pixel(m.nx / 2, m.ny / 2), sand, "the lake is water");

        let mut meta: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("meta.json")).unwrap()).unwrap();
        meta["nx"] = (m.nx + 1).into();
        std::fs::write(out.join("meta.json"), meta.to_string()).unwrap();
        let e = read_run(&out).unwrap_err().to_string();
        assert!(e.contains(&format!("[{}, {}]", m.ny, m.nx + 1)), "{e}");
    }

    #[test]
    fn a_png_reads_back_as_the_image() {
        let img =
            render(&header(3, 2), &[0.1, 0.2, 0.3, 0.0, 0.5, 0.1], None, &[], &Style { scale: 2, ..Style::default() });
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.png");
        write_png(&img, &path).unwrap();
        let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&path).unwrap()));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (6, 4));
        assert_eq!(&buf[..info.buffer_size()], img.rgb.as_slice());
        assert!(!path.with_extension("png.tmp").exists());
    }
}
