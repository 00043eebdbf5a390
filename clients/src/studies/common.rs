//! What the three studies share: where the maps come from and which of them a study uses,
//! seeds derived from run identities, connected free space (start cells and far-apart goals
//! must be reachable in the truth), the known map as the API wants it, resumable CSV output,
//! progress bars and Markdown tables.

use std::collections::HashSet;
use std::fs::{File, OpenOptions};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use crate::dataset::{folder, Dataset, Licence, LoadOptions, MapSample, Source};
use image::{Rgba, RgbaImage};
use indicatif::{ProgressBar, ProgressStyle};
use mapmae::grid::{Class, ClassMap};
use mapmae::mapio::{encode, MaskSpec, Modality};
use mapmae::planning::cell::{offset, MOVES};
use mapmae::planning::{Cell, KnownMap};
use serde::de::DeserializeOwned;
use serde::Serialize;

use super::StudyError;
use crate::api::MapRequestBody;

/// Where a study reads its maps.
#[derive(Debug, Clone, PartialEq)]
pub enum MapSource {
    /// The validation split (held-out buildings) of the shared data root, the default: the
    /// default model never trained on these buildings.
    Validation { data_root: PathBuf },
    /// Any folder of 3-class colour PNGs (fitted into 224x224).
    Folder(PathBuf),
    /// `count` floor plans from the procedural generator, seeds `seed..seed + count`: licence
    /// free, and with doors, so every room is reachable.
    Procgen { count: usize, seed: u64 },
}

impl MapSource {
    /// `--maps` wins over `--data`; the data root defaults to `../shared/data`, where the repo's
    /// checkout and CI find the shared maps.
    pub fn from_args(data: Option<PathBuf>, maps: Option<PathBuf>) -> Self {
        match maps {
            Some(dir) => MapSource::Folder(dir),
            None => MapSource::Validation {
                data_root: data.unwrap_or_else(|| PathBuf::from("../shared/data")),
            },
        }
    }

    /// Seeds of generated maps start here, far from the small seeds a trainer draws from.
    pub const PROCGEN_SEED: u64 = 1 << 40;

    pub fn describe(&self) -> String {
        match self {
            MapSource::Validation { data_root } => {
                format!("validation split of {}", data_root.display())
            }
            MapSource::Folder(d) => format!("folder {}", d.display()),
            MapSource::Procgen { count, seed } => {
                format!("{count} generated floor plans (seeds from {seed})")
            }
        }
    }

    /// Every map of the source, sorted by id (load order differs by source; sorting makes the
    /// subset a study takes independent of it).
    pub fn load(&self) -> Result<Vec<MapSample>, StudyError> {
        let mut maps = match self {
            MapSource::Validation { data_root } => {
                Dataset::load(data_root, &LoadOptions::validation())?
            }
            MapSource::Folder(dir) => folder::load(dir, Source::Folder, Licence::Generated, None)?,
            MapSource::Procgen { count, seed } => {
                let params = crate::procgen::GeneratorParams::default();
                (0..*count as u64)
                    .map(|i| {
                        let s = seed.wrapping_add(i);
                        crate::procgen::generate(&params, s)
                            .map(|map| MapSample {
                                id: format!("generated/{s}"),
                                source: Source::Generated,
                                building: s.to_string(),
                                licence: Licence::Generated,
                                map,
                            })
                            .map_err(|e| StudyError::invalid(format!("procgen seed {s}: {e}")))
                    })
                    .collect::<Result<Vec<_>, _>>()?
            }
        };
        maps.sort_by(|a, b| a.id.cmp(&b.id));
        if maps.is_empty() {
            return Err(StudyError::invalid(format!(
                "no maps in the {}",
                self.describe()
            )));
        }
        Ok(maps)
    }
}

/// `n` maps spread evenly over the list (every source and building family represented, not
/// the first `n` of one), all of them when `n` is at least the list's length.
pub fn spread(maps: &[MapSample], n: usize) -> Vec<MapSample> {
    if n >= maps.len() {
        return maps.to_vec();
    }
    (0..n).map(|i| maps[i * maps.len() / n].clone()).collect()
}

/// FNV-1a over the parts, mixed with `base`: every run gets its own seed from its identity, so
/// a resumed or reordered study draws exactly the same starts.
pub fn derive_seed(base: u64, parts: &[&str]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325 ^ base.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    for p in parts {
        for b in p.bytes().chain(std::iter::once(0xff)) {
            h ^= b as u64;
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    }
    h
}

/// The 8 neighbours of a cell a robot may step to on the truth: free, and for a diagonal both
/// orthogonal cells free too (the planner's no-corner-cutting rule).
fn free_moves(map: &ClassMap, c: Cell) -> impl Iterator<Item = Cell> + '_ {
    let free =
        move |d| offset(c, d, map.width, map.height).filter(|n| map.get(n.x, n.y) == Class::Free);
    MOVES.iter().filter_map(move |&(dx, dy)| {
        let n = free((dx, dy))?;
        let corner_ok = dx == 0 || dy == 0 || (free((dx, 0)).is_some() && free((0, dy)).is_some());
        corner_ok.then_some(n)
    })
}

/// The cells of the largest connected free region of `map` (robot moves, see above), sorted
/// row-major; empty when the map has no free cell.
pub fn largest_free_region(map: &ClassMap) -> Vec<Cell> {
    let (w, h) = (map.width, map.height);
    let mut seen = vec![false; map.data.len()];
    let mut best: Vec<Cell> = Vec::new();
    for start in 0..map.data.len().min(w * h) {
        if seen[start] || map.data[start] != Class::Free {
            continue;
        }
        seen[start] = true;
        let mut region = vec![Cell::new(start % w, start / w)];
        let mut head = 0;
        while head < region.len() {
            let c = region[head];
            head += 1;
            for n in free_moves(map, c) {
                let i = n.y * w + n.x;
                if !seen[i] {
                    seen[i] = true;
                    region.push(n);
                }
            }
        }
        if region.len() > best.len() {
            best = region;
        }
    }
    best.sort_by_key(|c| (c.y, c.x));
    best
}

/// Size of the largest connected free region and its share of all free pixels (1 for a map
/// without free pixels): a map whose free space falls apart (closed doors) strands its robots.
pub fn free_connectivity(map: &ClassMap) -> (usize, f64) {
    let free = map.data.iter().filter(|&&c| c == Class::Free).count();
    let largest = largest_free_region(map).len();
    (
        largest,
        if free == 0 {
            1.0
        } else {
            largest as f64 / free as f64
        },
    )
}

/// The known map in the API's terms: a PNG in the class colours with every unobserved pixel
/// fully transparent, read by the server as `unknown_cells`.
pub fn known_request(known: &KnownMap) -> Result<MapRequestBody, StudyError> {
    let (w, h) = (known.width(), known.height());
    let mut img = RgbaImage::new(w as u32, h as u32);
    for (i, p) in img.pixels_mut().enumerate() {
        let seen = known.known.get(i).copied().unwrap_or(false);
        let c = known.map.data.get(i).copied().unwrap_or(Class::Free).rgb();
        *p = Rgba([c[0], c[1], c[2], if seen { 255 } else { 0 }]);
    }
    let mut bytes = Vec::new();
    image::DynamicImage::ImageRgba8(img)
        .write_to(
            &mut std::io::Cursor::new(&mut bytes),
            image::ImageFormat::Png,
        )
        .map_err(|e| StudyError::Image {
            what: "known map".into(),
            source: e,
        })?;
    Ok(MapRequestBody {
        image: Some(encode::base64_encode(&bytes)),
        modality: Some(Modality::Occupancy),
        mask: Some(MaskSpec::UnknownCells),
        ..MapRequestBody::default()
    })
}

/// A fully known map with a given mask (the FoV study's request).
pub fn masked_request(map: &ClassMap, mask: MaskSpec) -> Result<MapRequestBody, StudyError> {
    let png = encode::encode_png_rgb(&map.to_rgb())?;
    Ok(MapRequestBody {
        image: Some(encode::base64_encode(&png)),
        modality: Some(Modality::Occupancy),
        mask: Some(mask),
        ..MapRequestBody::default()
    })
}

/// Decodes a base64 PNG of the server's reply, checking it has the map's size.
pub fn decode_rgb(
    b64: &str,
    width: usize,
    height: usize,
    endpoint: &'static str,
) -> Result<image::RgbImage, StudyError> {
    let bytes = encode::base64_decode(b64)?;
    let img = image::load_from_memory_with_format(&bytes, image::ImageFormat::Png)
        .map_err(|e| StudyError::Image {
            what: format!("{endpoint} reply"),
            source: e,
        })?
        .to_rgb8();
    if (img.width() as usize, img.height() as usize) != (width, height) {
        return Err(StudyError::Reply {
            endpoint,
            detail: format!(
                "image is {}x{}, expected {width}x{height}",
                img.width(),
                img.height()
            ),
        });
    }
    Ok(img)
}

/// The classes the server assigned in an inpaint reply: its `labels_png` (labelled with the
/// served model's fitted rule) when present, else the composite by nearest class colour.
pub fn reply_classes(
    reply: &crate::api::InpaintReply,
    width: usize,
    height: usize,
    endpoint: &'static str,
) -> Result<ClassMap, StudyError> {
    let png = reply.labels_png.as_deref().unwrap_or(&reply.composite_png);
    decode_classes(png, width, height, endpoint)
}

/// Decodes a class-colour PNG of a reply into classes (nearest class colour).
pub fn decode_classes(
    b64: &str,
    width: usize,
    height: usize,
    endpoint: &'static str,
) -> Result<ClassMap, StudyError> {
    Ok(ClassMap::from_rgb_nearest(&decode_rgb(
        b64, width, height, endpoint,
    )?))
}

/// A row of a study's results CSV: one finished run.
pub trait RunRow: Serialize + DeserializeOwned + Clone {
    /// What identifies the run (map, run index, method...): a row with this key means the run
    /// is done and a restarted study skips it.
    fn key(&self) -> String;
}

/// An append-only CSV of finished runs. Each row is written and flushed as its run ends, so an
/// interrupted study loses at most the run in progress; reopening reads the rows back, drops a
/// last line cut off mid-write, and tells which runs to skip.
pub struct ResultsCsv<R: RunRow> {
    path: PathBuf,
    file: File,
    rows: Vec<R>,
    keys: HashSet<String>,
    header_written: bool,
}

impl<R: RunRow> ResultsCsv<R> {
    pub fn open(path: &Path) -> Result<Self, StudyError> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| StudyError::io(dir, e))?;
        }
        let mut file = OpenOptions::new()
            .create(true)
            .read(true)
            .append(true)
            .open(path)
            .map_err(|e| StudyError::io(path, e))?;
        let mut text = String::new();
        file.read_to_string(&mut text)
            .map_err(|e| StudyError::io(path, e))?;
        if !text.is_empty() && !text.ends_with('\n') {
            // A crash mid-row: keep everything up to the last complete line.
            let keep = text.rfind('\n').map_or(0, |i| i + 1);
            text.truncate(keep);
            file.set_len(keep as u64)
                .map_err(|e| StudyError::io(path, e))?;
        }
        let csv_err = |source| StudyError::Csv {
            path: path.to_path_buf(),
            source,
        };
        let mut rows: Vec<R> = Vec::new();
        let mut rdr = csv::Reader::from_reader(text.as_bytes());
        for rec in rdr.deserialize() {
            rows.push(rec.map_err(csv_err)?);
        }
        let keys = rows.iter().map(RunRow::key).collect();
        Ok(ResultsCsv {
            path: path.to_path_buf(),
            file,
            rows,
            keys,
            header_written: !text.is_empty(),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn contains(&self, key: &str) -> bool {
        self.keys.contains(key)
    }

    pub fn rows(&self) -> &[R] {
        &self.rows
    }

    /// Writes one finished run (and the header first, in a new file) and flushes it to disk.
    pub fn append(&mut self, row: R) -> Result<(), StudyError> {
        let mut w = csv::WriterBuilder::new()
            .has_headers(!self.header_written)
            .from_writer(Vec::new());
        w.serialize(&row).map_err(|source| StudyError::Csv {
            path: self.path.clone(),
            source,
        })?;
        let bytes = w
            .into_inner()
            .map_err(|e| StudyError::Invalid(e.to_string()))?;
        self.file
            .write_all(&bytes)
            .and_then(|_| self.file.flush())
            .map_err(|e| StudyError::io(&self.path, e))?;
        self.header_written = true;
        self.keys.insert(row.key());
        self.rows.push(row);
        Ok(())
    }
}

/// A progress bar on stderr; hidden when `quiet` (tests, pipes).
pub fn progress(total: usize, what: &str, quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(total as u64);
    if let Ok(style) = ProgressStyle::with_template(
        "{prefix} [{elapsed_precise}] {wide_bar} {pos}/{len} eta {eta} {msg}",
    ) {
        pb.set_style(style);
    }
    pb.set_prefix(what.to_string());
    pb
}

/// A GitHub-flavoured Markdown table.
pub fn markdown_table(headers: &[&str], rows: &[Vec<String>]) -> String {
    let mut s = format!("| {} |\n|", headers.join(" | "));
    for _ in headers {
        s.push_str("---|");
    }
    s.push('\n');
    for r in rows {
        s.push_str(&format!("| {} |\n", r.join(" | ")));
    }
    s
}

/// `mean ± std` (population std) with `digits` decimals, `-` for an empty sample.
pub fn mean_std(values: &[f64], digits: usize) -> String {
    match crate::scoring::summarize(values) {
        Ok(s) => format!("{:.*} ± {:.*}", digits, s.mean, digits, s.std),
        Err(_) => "-".into(),
    }
}

/// Cells as `x,y;x,y;...` for one CSV field.
pub fn cells_to_field(cells: &[Cell]) -> String {
    cells
        .iter()
        .map(|c| format!("{},{}", c.x, c.y))
        .collect::<Vec<_>>()
        .join(";")
}

pub fn cells_from_field(s: &str) -> Result<Vec<Cell>, StudyError> {
    if s.is_empty() {
        return Ok(vec![]);
    }
    s.split(';')
        .map(|p| {
            let (x, y) = p
                .split_once(',')
                .ok_or_else(|| StudyError::invalid(format!("bad cell `{p}` in a CSV field")))?;
            let num = |t: &str| {
                t.trim()
                    .parse::<usize>()
                    .map_err(|_| StudyError::invalid(format!("bad cell `{p}` in a CSV field")))
            };
            Ok(Cell::new(num(x)?, num(y)?))
        })
        .collect()
}

/// Numbers as `a;b;c` (4 decimals) for one CSV field.
pub fn floats_to_field(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x:.4}"))
        .collect::<Vec<_>>()
        .join(";")
}

pub fn floats_from_field(s: &str) -> Result<Vec<f64>, StudyError> {
    if s.is_empty() {
        return Ok(vec![]);
    }
    s.split(';')
        .map(|t| {
            t.trim()
                .parse::<f64>()
                .map_err(|_| StudyError::invalid(format!("bad number `{t}` in a CSV field")))
        })
        .collect()
}

/// Writes a text file, creating its folder.
pub fn write_text(path: &Path, text: &str) -> Result<(), StudyError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| StudyError::io(dir, e))?;
    }
    std::fs::write(path, text).map_err(|e| StudyError::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    struct Row {
        map: String,
        run: usize,
        value: Option<f64>,
    }

    impl RunRow for Row {
        fn key(&self) -> String {
            format!("{}|{}", self.map, self.run)
        }
    }

    #[test]
    fn csv_resumes_and_drops_a_cut_off_last_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sub/r.csv");
        let mut csv = ResultsCsv::<Row>::open(&path).unwrap();
        assert!(csv.rows().is_empty());
        for (run, value) in [(0, Some(0.5)), (1, None)] {
            csv.append(Row {
                map: "a/b,c".into(), // a comma: must be quoted
                run,
                value,
            })
            .unwrap();
        }
        drop(csv);
        // Simulate a crash in the middle of a third row.
        let mut f = OpenOptions::new().append(true).open(&path).unwrap();
        f.write_all(b"\"a/b,c\",2,0.7").unwrap();
        drop(f);
        let mut csv = ResultsCsv::<Row>::open(&path).unwrap();
        assert_eq!(csv.rows().len(), 2);
        assert!(csv.contains("a/b,c|0") && csv.contains("a/b,c|1"));
        assert!(!csv.contains("a/b,c|2"));
        assert_eq!(csv.rows()[1].value, None);
        csv.append(Row {
            map: "x".into(),
            run: 2,
            value: Some(1.0),
        })
        .unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text.lines().count(), 4, "{text}"); // one header, three rows
        assert_eq!(text.matches("map,run,value").count(), 1);
        // A file of another shape is refused, not silently misread.
        std::fs::write(&path, "other,columns\n1,2\n").unwrap();
        assert!(ResultsCsv::<Row>::open(&path).is_err());
    }

    #[test]
    fn largest_region_respects_walls_and_corners() {
        // Two free areas split by a wall; the diagonal gap at the wall's end is a corner cut.
        let mut m = ClassMap::filled(10, 6, Class::Free);
        for y in 0..6 {
            m.set(3, y, Class::Occupied);
        }
        m.set(3, 5, Class::Free);
        m.set(4, 5, Class::Occupied);
        m.set(2, 4, Class::Occupied);
        // (3,5) joins the left region through (2,5); its diagonal to (4,4) would cut the wall
        // corner at (3,4), so the left (18 cells) and right (35 cells) regions stay apart.
        let r = largest_free_region(&m);
        assert!(r.iter().all(|c| c.x >= 4), "{r:?}");
        assert_eq!(r.len(), 6 * 6 - 1);
        assert!(largest_free_region(&ClassMap::filled(4, 4, Class::Outside)).is_empty());
        let (n, share) = free_connectivity(&m);
        assert_eq!(n, 35);
        assert!((share - 35.0 / 53.0).abs() < 1e-12);
    }

    #[test]
    fn generated_maps_are_seeded_and_named_by_seed() {
        let src = MapSource::Procgen { count: 2, seed: 5 };
        let a = src.load().unwrap();
        let ids: Vec<&str> = a.iter().map(|m| m.id.as_str()).collect();
        assert_eq!(ids, ["generated/5", "generated/6"]);
        assert_eq!(a, src.load().unwrap());
        assert_ne!(a[0].map, a[1].map);
        // Generated plans have doors: their free space is one region.
        assert!(a.iter().all(|m| free_connectivity(&m.map).1 > 0.9));
        assert!(MapSource::Procgen { count: 0, seed: 0 }.load().is_err());
    }

    #[test]
    fn seeds_depend_on_every_part() {
        let a = derive_seed(1, &["map", "0"]);
        assert_eq!(a, derive_seed(1, &["map", "0"]));
        assert_ne!(a, derive_seed(2, &["map", "0"]));
        assert_ne!(a, derive_seed(1, &["map", "1"]));
        assert_ne!(derive_seed(1, &["ab", "c"]), derive_seed(1, &["a", "bc"]));
    }

    #[test]
    fn known_maps_go_out_transparent_where_unobserved() {
        let mut truth = ClassMap::filled(8, 8, Class::Free);
        truth.set(1, 1, Class::Occupied);
        let mut k = KnownMap::unknown(8, 8);
        mapmae::planning::sense(&truth, &mut k, Cell::new(1, 1), 3).unwrap();
        let req = known_request(&k).unwrap();
        let bytes = encode::base64_decode(req.image.as_deref().unwrap()).unwrap();
        let img = image::load_from_memory(&bytes).unwrap().to_rgba8();
        assert_eq!(img.get_pixel(1, 1).0, [255, 0, 0, 255]);
        assert_eq!(img.get_pixel(0, 0).0, [0, 255, 0, 255]);
        assert_eq!(img.get_pixel(5, 5).0[3], 0);
        assert_eq!(img.pixels().filter(|p| p.0[3] == 255).count(), 9);
    }

    #[test]
    fn fields_round_trip_and_bad_ones_are_errors() {
        let cells = vec![Cell::new(1, 2), Cell::new(30, 4)];
        assert_eq!(cells_from_field(&cells_to_field(&cells)).unwrap(), cells);
        assert!(cells_from_field("").unwrap().is_empty());
        assert!(cells_from_field("1;2").is_err());
        let v = floats_from_field(&floats_to_field(&[0.25, 1.0])).unwrap();
        assert_eq!(v, vec![0.25, 1.0]);
        assert!(floats_from_field("x").is_err());
    }

    #[test]
    fn spread_takes_evenly_spaced_maps() {
        let maps: Vec<MapSample> = (0..10)
            .map(|i| MapSample {
                id: format!("m{i}"),
                source: Source::Generated,
                building: format!("b{i}"),
                licence: Licence::Generated,
                map: ClassMap::filled(2, 2, Class::Free),
            })
            .collect();
        let ids: Vec<String> = spread(&maps, 3).into_iter().map(|m| m.id).collect();
        assert_eq!(ids, ["m0", "m3", "m6"]);
        assert_eq!(spread(&maps, 20).len(), 10);
        assert_eq!(
            markdown_table(&["a", "b"], &[vec!["1".into(), "2".into()]]),
            "| a | b |\n|---|---|\n| 1 | 2 |\n"
        );
        assert_eq!(mean_std(&[1.0, 3.0], 1), "2.0 ± 1.0");
        assert_eq!(mean_std(&[], 1), "-");
    }
}
