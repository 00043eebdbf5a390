//! `slam-maps/`: ROS map_server occupancy grids from real robots and from simulators, drawn
//! floor plans, and Open-RMF building files, one folder per building. What a folder is and its
//! licence come from `MANIFEST.csv` ([`manifest`]); a folder the manifest does not list is
//! refused. Real runs are [`Source::Slam`], simulated maps [`Source::Simulated`] and drawn
//! plans [`Source::Drawn`], so each is sampled and validated as its own kind of map.
//!
//! Pixels become classes by map_server's rule through the server's own reader
//! (`mapmae::mapio::map_server`), so a map the trainer learns from is read as a user's upload
//! of it would be. Folders without a map_server yaml get one made for them: a Stage world's
//! bitmap (gray 206 unknown: free from 250 up, occupied to 100), an RMF building's drawings at
//! the scale of their measurements, and drawn plans with no scale at all from
//! [`UNSCALED_PLANS`]. Drawings are read with [`DRAWN_OCCUPIED`] and [`DRAWN_FREE`], because
//! their walls may be mid-grey ink rather than a scan's black. Then [`classify`] applies the
//! exterior conventions and drops marks no robot could have seen; every map is brought to the
//! load's resolution by class-priority pooling and cut into windows. Laser "rays" of free
//! space are kept as they are (inputs and ground truth come from the same map).

pub mod classify;
pub mod manifest;
pub mod rmf;

use std::path::{Path, PathBuf};

use image::DynamicImage;

use super::pool::rescale_to_resolution;
use super::window::METRIC_RESOLUTION;
use super::{sorted_entries, window_samples, DatasetError, LoadOptions, MapSample, Source};
use classify::Made;
use manifest::{Entry, Kind};
use mapmae::grid::ClassMap;
use mapmae::mapio::decode::{decode_image, DecodeLimits};
use mapmae::mapio::map_server::{image_to_grid, MapServerYaml};
use mapmae::mapio::occupancy::{grid_to_classes, Convention, Thresholds};

/// Drawn plans without any scale in their folder, with the metres per pixel estimated from
/// their drawing: the Birmingham CS plans' toilet cubicles and door leaves (about 0.9 m) are
/// 17-19 px wide.
pub const UNSCALED_PLANS: [(&str, f64); 1] = [("strands_bham-cs-architecture", 0.05)];

/// map_server thresholds for drawings: ink up to gray 130 is wall (the RMF plans draw walls in
/// gray 107-128), and everything lighter than 140 is floor, the grey fills of shaded rooms
/// (150-154 on the Birmingham plans, the rooms of Yujin's) included: a shaded room is a room.
pub const DRAWN_OCCUPIED: f64 = 0.49;
pub const DRAWN_FREE: f64 = 0.45;

/// Drawings read otherwise: (folder, ink threshold, floor threshold, whether the building's
/// outline is on the drawing). The airport's walls are one or two anti-aliased pixels wide and
/// close only with their edge pixels (up to gray 160); its grey blocks are shops a robot's map
/// would not see into, so only the white concourse is floor; and its plan is a strip cut out of
/// the terminal, with no outer wall to find a footprint by.
pub const DRAWINGS: [(&str, f64, f64, bool); 1] = [("rmf_airport_terminal", 0.37, 0.02, false)];

/// The thresholds and how a drawing of `folder` is read.
fn drawing(folder: &str) -> ((f64, f64), Made) {
    let (ink, floor, outline) = DRAWINGS
        .iter()
        .find(|(n, ..)| *n == folder)
        .map_or((DRAWN_OCCUPIED, DRAWN_FREE, true), |&(_, i, f, o)| {
            (i, f, o)
        });
    ((ink, floor), Made::Drawn { outline })
}

/// The largest map image read (the campus maps are a few megapixels).
const LIMITS: DecodeLimits = DecodeLimits {
    max_pixels: 64 << 20,
};

/// One map of a folder at native resolution.
#[derive(Debug, Clone, PartialEq)]
pub struct Native {
    pub source: Source,
    /// Names the image when a folder holds several.
    pub stem: Option<String>,
    pub map: ClassMap,
    /// Metres per pixel.
    pub resolution: f64,
}

fn yaml_err(path: &Path, reason: impl Into<String>) -> DatasetError {
    DatasetError::Yaml {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

fn synthetic_yaml(image: &str, resolution: f64, occupied: f64, free: f64) -> String {
    format!(
        "image: {image}\nresolution: {resolution}\norigin: [0, 0, 0]\noccupied_thresh: {occupied}\nfree_thresh: {free}\n"
    )
}

/// An image under a yaml, by the server's map_server reader: the classes, unknown as outside.
fn server_classes(
    img: &DynamicImage,
    yaml: &MapServerYaml,
    path: &Path,
) -> Result<ClassMap, DatasetError> {
    let read = |e: mapmae::mapio::MapIoError| DatasetError::invalid(path, e.to_string());
    let grid = image_to_grid(yaml, img).map_err(read)?.grid;
    // The grid holds 0 free, 100 occupied, -1 unknown (and, in scale mode, values between,
    // which are neither): thresholds just inside 0 and 100 keep exactly those readings.
    let t = Thresholds {
        occupied: 0.99,
        free: 0.01,
        convention: Convention::Percent,
    };
    Ok(grid_to_classes(&grid, &t, &LIMITS).map_err(read)?.classes)
}

fn decode(path: &Path) -> Result<DynamicImage, DatasetError> {
    let bytes = std::fs::read(path).map_err(|e| DatasetError::io(path, e))?;
    decode_image(&bytes, &LIMITS).map_err(|e| DatasetError::invalid(path, e.to_string()))
}

/// One image under `yaml_text` (its `image` field names the file for error messages only).
fn read_image(
    path: &Path,
    yaml_text: &str,
    yaml_path: &Path,
    (source, made): (Source, Made),
    stem: Option<String>,
) -> Result<Native, DatasetError> {
    let yaml = MapServerYaml::parse(yaml_text).map_err(|e| yaml_err(yaml_path, e.to_string()))?;
    let img = decode(path)?;
    let map = classify::finish(server_classes(&img, &yaml, path)?, yaml.resolution, made);
    Ok(Native {
        source,
        stem,
        map,
        resolution: yaml.resolution,
    })
}

/// The source a folder's maps count as, by its manifest kind (`layer` marks an RMF image
/// layer, which is the scan of a real-and-drawn folder).
fn source_of(kind: Kind, layer: bool) -> Source {
    match kind {
        Kind::Real => Source::Slam,
        Kind::Simulated => Source::Simulated,
        Kind::Drawn => Source::Drawn,
        Kind::RealAndDrawn if layer => Source::Slam,
        Kind::RealAndDrawn => Source::Drawn,
    }
}

fn stem(path: &Path) -> Option<String> {
    path.file_name().map(|f| {
        f.to_string_lossy()
            .split('.')
            .next()
            .unwrap_or("")
            .to_string()
    })
}

/// The bitmap and its width in metres from a Stage world file in `dir`.
fn stage_world(dir: &Path) -> Result<Option<(PathBuf, f64)>, DatasetError> {
    for p in sorted_entries(dir)? {
        if p.extension().is_none_or(|e| e != "world") {
            continue;
        }
        let text = std::fs::read_to_string(&p).map_err(|e| DatasetError::io(&p, e))?;
        let Some(fp) = text
            .find("floorplan\n(")
            .or_else(|| text.find("floorplan ("))
        else {
            continue;
        };
        let block = &text[fp..];
        let block = &block[..block.find(')').unwrap_or(block.len())];
        let bitmap = block.find("bitmap").and_then(|i| {
            let rest = &block[i + "bitmap".len()..];
            let a = rest.find('"')? + 1;
            let b = rest[a..].find('"')? + a;
            Some(rest[a..b].to_string())
        });
        let size_x = block.find("size").and_then(|i| {
            let rest = &block[i..];
            let a = rest.find('[')? + 1;
            rest[a..].split_whitespace().next()?.parse::<f64>().ok()
        });
        if let (Some(bitmap), Some(sx)) = (bitmap, size_x) {
            if sx.is_finite() && sx > 0.0 {
                return Ok(Some((dir.join(bitmap), sx)));
            }
        }
    }
    Ok(None)
}

fn is_image(p: &Path) -> bool {
    p.extension().is_some_and(|e| e == "pgm" || e == "png")
}

/// Every map of the folder `dir` (named `name` in the manifest) at native resolution.
pub fn read_folder(dir: &Path, name: &str, entry: &Entry) -> Result<Vec<Native>, DatasetError> {
    let entries = sorted_entries(dir)?;
    let file_name = |p: &Path| {
        p.file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default()
    };
    if let Some(b) = entries
        .iter()
        .find(|p| file_name(p).ends_with(".building.yaml"))
    {
        let images = rmf::images(b)?;
        let several = images.len() > 1;
        return images
            .iter()
            .map(|img| {
                let source = source_of(entry.kind, img.is_layer);
                let ((occ, free), made) = if source == Source::Drawn {
                    drawing(name)
                } else {
                    ((0.65, 0.196), Made::Scan)
                };
                let yaml = synthetic_yaml(&file_name(&img.path), img.resolution, occ, free);
                let stem = several.then(|| stem(&img.path)).flatten();
                read_image(&img.path, &yaml, b, (source, made), stem)
            })
            .collect();
    }
    let source = source_of(entry.kind, false);
    let made = if source == Source::Drawn {
        drawing(name).1
    } else {
        Made::Scan
    };
    if let Some(yp) = entries
        .iter()
        .find(|p| p.extension().is_some_and(|e| e == "yaml" || e == "yml"))
    {
        let text = std::fs::read_to_string(yp).map_err(|e| DatasetError::io(yp, e))?;
        let meta = MapServerYaml::parse(&text).map_err(|e| yaml_err(yp, e.to_string()))?;
        let mut img = dir.join(&meta.image);
        if !img.is_file() {
            // porto.yaml names map.pgm for porto.pgm: fall back to the folder's only image.
            match entries
                .iter()
                .filter(|p| is_image(p))
                .collect::<Vec<_>>()
                .as_slice()
            {
                [only] => img = (*only).clone(),
                _ => {
                    return Err(yaml_err(
                        yp,
                        format!("image {} not found and no single image to use", meta.image),
                    ))
                }
            }
        }
        return Ok(vec![read_image(&img, &text, yp, (source, made), None)?]);
    }
    if let Some((bitmap, width_m)) = stage_world(dir)? {
        let w = decode(&bitmap)?.width().max(1) as f64;
        let yaml = synthetic_yaml(&file_name(&bitmap), width_m / w, 0.607, 0.02);
        return Ok(vec![read_image(&bitmap, &yaml, dir, (source, made), None)?]);
    }
    let Some(&(_, res)) = UNSCALED_PLANS.iter().find(|(n, _)| *n == name) else {
        return Err(DatasetError::invalid(
            dir,
            "no map yaml, RMF building file or Stage world, and no known scale",
        ));
    };
    let images: Vec<&PathBuf> = entries.iter().filter(|p| is_image(p)).collect();
    images
        .iter()
        .map(|p| {
            let ((ink, floor), made) = drawing(name);
            let yaml = synthetic_yaml(&file_name(p), res, ink, floor);
            let stem = (images.len() > 1).then(|| stem(p)).flatten();
            read_image(p, &yaml, dir, (Source::Drawn, made), stem)
        })
        .collect()
}

/// Map folders under `slam-maps/` as manifest names (`_simulated/x` for simulated ones), each
/// with its manifest entry; a folder the manifest does not list is an error that names it.
pub fn folders(dir: &Path) -> Result<Vec<(String, Entry)>, DatasetError> {
    let table = manifest::read(dir)?;
    let mut names = Vec::new();
    for p in sorted_entries(dir)?.into_iter().filter(|p| p.is_dir()) {
        let name = p
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default();
        if name == "_simulated" {
            for q in sorted_entries(&p)?.into_iter().filter(|q| q.is_dir()) {
                if let Some(f) = q.file_name() {
                    names.push(format!("_simulated/{}", f.to_string_lossy()));
                }
            }
        } else {
            names.push(name);
        }
    }
    names
        .into_iter()
        .map(|n| match table.get(&n) {
            Some(e) => Ok((n, e.clone())),
            None => Err(DatasetError::Manifest {
                path: dir.join(manifest::FILE),
                line: 0,
                reason: format!(
                    "folder `{n}` has no row: add `{n},<kind>,<licence>,<train>,<note>` stating its kind and licence"
                ),
            }),
        })
        .collect()
}

/// Windows of every map under `dir` (= `slam-maps/`) whose source is `source` and that `opts`
/// accepts.
pub fn load_source(
    dir: &Path,
    source: Source,
    opts: &LoadOptions,
) -> Result<Vec<MapSample>, DatasetError> {
    let mut out = Vec::new();
    for (name, entry) in folders(dir)? {
        if opts.full(out.len()) {
            break;
        }
        let kinds = [source_of(entry.kind, false), source_of(entry.kind, true)];
        if !kinds.contains(&source) || !opts.accepts(source, &name, entry.licence) {
            continue;
        }
        for native in read_folder(&dir.join(&name), &name, &entry)? {
            if native.source != source {
                continue;
            }
            let map = rescale_to_resolution(&native.map, native.resolution, opts.slam_resolution)?;
            let scale = (opts.slam_resolution != METRIC_RESOLUTION)
                .then(|| format!("{:.0}mm", opts.slam_resolution * 1000.0));
            let stem = match (native.stem, scale) {
                (Some(a), Some(b)) => Some(format!("{a}/{b}")),
                (a, b) => a.or(b),
            };
            out.extend(window_samples(
                &map,
                source,
                &name,
                stem.as_deref(),
                entry.licence,
                &opts.window,
            )?);
        }
    }
    if let Some(l) = opts.limit {
        out.truncate(l);
    }
    Ok(out)
}
