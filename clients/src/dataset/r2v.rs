//! Raster-to-Vector (LIFULL HOME'S) apartment plans: vector walls rasterised straight at the
//! final 224 px scale, so walls keep a fixed 3 px width whatever the plan's size.
//!
//! Recipe (the data README's, verified on all plans): scale the bbox of the wall endpoints
//! uniformly so its longer side is 224 - 2*8 px (centred, 8 px padding); draw every wall as a
//! 3 px line (a one-pixel Bresenham line stamped with a 3x3 square: exactly 3 px across for the
//! axis-aligned walls that are 99 % of the data) = occupied; non-wall pixels 4-connected to the
//! image border = outside; the rest = free.
//!
//! Outer-wall "leaks" (a room seed - the centre of a room-category rectangle, which the format
//! guarantees lies inside its room - landing in outside): the manifest flags 40 plans, but with
//! this rasterisation only 17 have a seed outside (15 flagged + 2 not; the 3 px stamp seals the
//! thin gaps), and those are almost never gaps in a wall but balconies and porches drawn with
//! only two or three walls, or with none. We flood-fill *free* from each leaking seed, restricted to pixels enclosed on at
//! least three of the four axis directions (a ray hits a wall before the map edge). That fills
//! a three-sided pocket or a room behind a gap, up to the line of its shortest side wall, and
//! stops where the exterior opens up (at most two rays hit); a seed floating in open space
//! stays outside, because nothing in the plan says where that balcony ends. On the shared
//! data this resolves 10 of the 17 plans; 7 keep a wall-less balcony label outside. A morphological closing was
//! tried first and rejected: it sealed 1 of the 17 leaking plans even at radius 8, because
//! the openings are whole missing sides, not gaps.

use std::path::Path;

use super::morph::{flood, flood_from_border};
use super::{sorted_entries, DatasetError, Licence, LoadOptions, MapSample, Source};
use mapmae::grid::{Class, ClassMap, MAP_SIZE};

/// Padding around the plan, in pixels of the final map.
pub const PAD: usize = 8;
/// Axis directions (of four) that must hit a wall for a pixel to count as enclosed.
pub const ENCLOSED_SIDES: u8 = 3;

const ICONS: [&str; 9] = [
    "washing_basin",
    "closet",
    "cooking_counter",
    "bathtub",
    "toilet",
    "special",
    "stairs",
    "point",
    "PS",
];
/// `closet` is both an icon and a room in this format: it seeds free space and, in the
/// furniture variant, is drawn as occupied like the other icons.
const ROOMS: [&str; 10] = [
    "bedroom",
    "kitchen",
    "bathroom",
    "living_room",
    "restroom",
    "washing_room",
    "corridor",
    "balcony",
    "entrance",
    "closet",
];

/// Axis-aligned box or segment in plan coordinates (original raster pixels, y down).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Span {
    pub x0: f64,
    pub y0: f64,
    pub x1: f64,
    pub y1: f64,
}

/// The parts of one annotation file this crate uses.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Plan {
    /// Wall centre lines, from (x0, y0) to (x1, y1).
    pub walls: Vec<Span>,
    /// Door segments (they lie on walls; kept for navigation studies that cut door gaps).
    pub doors: Vec<Span>,
    /// Icon rectangles (furniture, fixtures, stairs).
    pub icons: Vec<Span>,
    /// Room label rectangles; only their centres are meaningful.
    pub rooms: Vec<Span>,
}

/// Parses a tab-separated annotation (`x_min y_min x_max y_max category dummy dummy`).
pub fn parse_plan(text: &str, path: &Path) -> Result<Plan, DatasetError> {
    let mut plan = Plan::default();
    for (i, line) in text.lines().enumerate() {
        let err = |reason: String| DatasetError::Annotation {
            path: path.to_path_buf(),
            line: i + 1,
            reason,
        };
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.is_empty() {
            continue;
        }
        if fields.len() < 5 {
            return Err(err(format!("{} fields, need at least 5", fields.len())));
        }
        let mut c = [0.0f64; 4];
        for (k, v) in c.iter_mut().enumerate() {
            *v = fields[k]
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| err(format!("coordinate {:?} is not a number", fields[k])))?;
        }
        let span = Span {
            x0: c[0],
            y0: c[1],
            x1: c[2],
            y1: c[3],
        };
        let cat = fields[4];
        match cat {
            "wall" => plan.walls.push(span),
            "door" => plan.doors.push(span),
            _ => {
                let icon = ICONS.contains(&cat);
                let room = ROOMS.contains(&cat);
                if !icon && !room {
                    return Err(err(format!("unknown category {cat:?}")));
                }
                if icon {
                    plan.icons.push(span);
                }
                if room {
                    plan.rooms.push(span);
                }
            }
        }
    }
    if plan.walls.is_empty() {
        return Err(DatasetError::Annotation {
            path: path.to_path_buf(),
            line: 0,
            reason: "no walls".into(),
        });
    }
    Ok(plan)
}

/// Plan-to-pixel mapping: uniform scale, centred, `PAD` px margin.
#[derive(Debug, Clone, Copy)]
struct Frame {
    min_x: f64,
    min_y: f64,
    scale: f64,
    off_x: f64,
    off_y: f64,
}

impl Frame {
    fn of(plan: &Plan, path: &Path) -> Result<Frame, DatasetError> {
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for w in &plan.walls {
            x0 = x0.min(w.x0).min(w.x1);
            x1 = x1.max(w.x0).max(w.x1);
            y0 = y0.min(w.y0).min(w.y1);
            y1 = y1.max(w.y0).max(w.y1);
        }
        let long = (x1 - x0).max(y1 - y0);
        if long.is_nan() || long <= 0.0 {
            return Err(DatasetError::invalid(path, "walls span no area"));
        }
        let inner = (MAP_SIZE - 2 * PAD) as f64;
        let scale = inner / long;
        Ok(Frame {
            min_x: x0,
            min_y: y0,
            scale,
            off_x: PAD as f64 + (inner - (x1 - x0) * scale) / 2.0,
            off_y: PAD as f64 + (inner - (y1 - y0) * scale) / 2.0,
        })
    }

    /// Pixel holding plan point (x, y), clamped to the map (the epsilon keeps exact grid
    /// coordinates from falling one pixel short through rounding).
    fn pixel(&self, x: f64, y: f64) -> (i64, i64) {
        let px = (self.off_x + (x - self.min_x) * self.scale + 1e-9).floor();
        let py = (self.off_y + (y - self.min_y) * self.scale + 1e-9).floor();
        let hi = (MAP_SIZE - 1) as f64;
        (px.clamp(0.0, hi) as i64, py.clamp(0.0, hi) as i64)
    }

    /// Plan point (x, y) in continuous pixel coordinates, unclamped.
    fn point(&self, x: f64, y: f64) -> (f64, f64) {
        (
            self.off_x + (x - self.min_x) * self.scale,
            self.off_y + (y - self.min_y) * self.scale,
        )
    }

    /// The pixel holding a continuous pixel position, clamped to the map.
    fn clamp(&self, x: f64, y: f64) -> (i64, i64) {
        let hi = (MAP_SIZE - 1) as f64;
        (
            (x + 1e-9).floor().clamp(0.0, hi) as i64,
            (y + 1e-9).floor().clamp(0.0, hi) as i64,
        )
    }
}

/// Sets the 3x3 block around every pixel of the Bresenham line from `a` to `b`.
fn draw_wall(mask: &mut [bool], a: (i64, i64), b: (i64, i64)) {
    let n = MAP_SIZE as i64;
    let (mut x, mut y) = a;
    let dx = (b.0 - a.0).abs();
    let dy = -(b.1 - a.1).abs();
    let sx = if a.0 < b.0 { 1 } else { -1 };
    let sy = if a.1 < b.1 { 1 } else { -1 };
    let mut err = dx + dy;
    loop {
        for yy in (y - 1).max(0)..=(y + 1).min(n - 1) {
            for xx in (x - 1).max(0)..=(x + 1).min(n - 1) {
                mask[(yy * n + xx) as usize] = true;
            }
        }
        if x == b.0 && y == b.1 {
            break;
        }
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x += sx;
        }
        if e2 <= dx {
            err += dx;
            y += sy;
        }
    }
}

/// For every pixel, how many of the four axis rays from it hit a wall before the map edge.
fn enclosure(wall: &[bool], n: usize) -> Vec<u8> {
    let mut hits = vec![0u8; n * n];
    for y in 0..n {
        let mut seen = false;
        for x in 0..n {
            seen |= wall[y * n + x];
            hits[y * n + x] += seen as u8;
        }
        seen = false;
        for x in (0..n).rev() {
            seen |= wall[y * n + x];
            hits[y * n + x] += seen as u8;
        }
    }
    for x in 0..n {
        let mut seen = false;
        for y in 0..n {
            seen |= wall[y * n + x];
            hits[y * n + x] += seen as u8;
        }
        seen = false;
        for y in (0..n).rev() {
            seen |= wall[y * n + x];
            hits[y * n + x] += seen as u8;
        }
    }
    hits
}

/// A rasterised plan and how its outside was decided.
#[derive(Debug, Clone, PartialEq)]
pub struct Rasterized {
    pub map: ClassMap,
    /// Room seeds that fell in outside under the plain border fill.
    pub leaking_seeds: usize,
    /// Seeds still outside after the enclosed-pocket fill (balconies with no walls).
    pub unresolved_seeds: usize,
}

/// Rasterises a plan to 224x224 (see the module docs for the recipe and leak handling).
pub fn rasterize(plan: &Plan, furniture: bool, path: &Path) -> Result<Rasterized, DatasetError> {
    rasterize_with(plan, furniture, false, path)
}

/// Pixels a door's gap takes out of its wall: the door line's brush, less `DOOR_JAMB` px at
/// each end so the walls it meets keep their corners.
const DOOR_JAMB: f64 = 2.0;

/// [`rasterize`], with `door_gaps` opening every door (its wall pixels become free). Inside
/// and outside are still decided with the doors closed, so an open entrance does not flood
/// the apartment with outside; the gaps are what a robot's sensor sees in a real building.
pub fn rasterize_with(
    plan: &Plan,
    furniture: bool,
    door_gaps: bool,
    path: &Path,
) -> Result<Rasterized, DatasetError> {
    let mut r = rasterize_closed(plan, furniture, path)?;
    if door_gaps {
        let n = MAP_SIZE;
        let frame = Frame::of(plan, path)?;
        let mut gap = vec![false; n * n];
        for d in &plan.doors {
            let (a, b) = (frame.point(d.x0, d.y0), frame.point(d.x1, d.y1));
            let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
            if len <= 2.0 * DOOR_JAMB + 1.0 {
                continue;
            }
            let t = DOOR_JAMB / len;
            let at = |f: f64| {
                let x = a.0 + (b.0 - a.0) * f;
                let y = a.1 + (b.1 - a.1) * f;
                frame.clamp(x, y)
            };
            draw_wall(&mut gap, at(t), at(1.0 - t));
        }
        for (c, g) in r.map.data.iter_mut().zip(gap) {
            if g && *c == Class::Occupied {
                *c = Class::Free;
            }
        }
    }
    Ok(r)
}

fn rasterize_closed(plan: &Plan, furniture: bool, path: &Path) -> Result<Rasterized, DatasetError> {
    let n = MAP_SIZE;
    let frame = Frame::of(plan, path)?;
    let mut wall = vec![false; n * n];
    for w in &plan.walls {
        draw_wall(&mut wall, frame.pixel(w.x0, w.y0), frame.pixel(w.x1, w.y1));
    }
    let seeds: Vec<usize> = plan
        .rooms
        .iter()
        .map(|r| {
            let (x, y) = frame.pixel((r.x0 + r.x1) / 2.0, (r.y0 + r.y1) / 2.0);
            y as usize * n + x as usize
        })
        .filter(|&i| !wall[i])
        .collect();
    let open: Vec<bool> = wall.iter().map(|&w| !w).collect();
    let mut outside = flood_from_border(&open, n, n);
    let leaking: Vec<usize> = seeds.iter().copied().filter(|&s| outside[s]).collect();
    if !leaking.is_empty() {
        let hits = enclosure(&wall, n);
        let pocket: Vec<bool> = (0..n * n)
            .map(|i| outside[i] && hits[i] >= ENCLOSED_SIDES)
            .collect();
        for (o, f) in outside.iter_mut().zip(flood(&pocket, n, n, &leaking)) {
            *o &= !f;
        }
    }
    let unresolved_seeds = leaking.iter().filter(|&&s| outside[s]).count();
    let mut map = ClassMap::filled(n, n, Class::Free);
    for (i, c) in map.data.iter_mut().enumerate() {
        if wall[i] {
            *c = Class::Occupied;
        } else if outside[i] {
            *c = Class::Outside;
        }
    }
    if furniture {
        for r in &plan.icons {
            let (ax, ay) = frame.pixel(r.x0.min(r.x1), r.y0.min(r.y1));
            let (bx, by) = frame.pixel(r.x0.max(r.x1), r.y0.max(r.y1));
            for y in ay..=by {
                for x in ax..=bx {
                    map.set(x as usize, y as usize, Class::Occupied);
                }
            }
        }
    }
    Ok(Rasterized {
        map,
        leaking_seeds: leaking.len(),
        unresolved_seeds,
    })
}

/// One row of `manifest.csv`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ManifestRow {
    pub file: String,
    pub outer_wall_leak: bool,
}

/// Reads `manifest.csv` (`file,original_path,outer_wall_leak_flag,sha256_16`).
pub fn parse_manifest(text: &str, path: &Path) -> Result<Vec<ManifestRow>, DatasetError> {
    let mut rows = Vec::new();
    let mut lines = text.lines().enumerate();
    let (file_col, flag_col) = match lines.next() {
        Some((_, header)) => {
            let cols: Vec<&str> = header.split(',').map(str::trim).collect();
            let find = |name: &str| {
                cols.iter()
                    .position(|c| *c == name)
                    .ok_or_else(|| DatasetError::Manifest {
                        path: path.to_path_buf(),
                        line: 1,
                        reason: format!("no {name} column"),
                    })
            };
            (find("file")?, find("outer_wall_leak_flag")?)
        }
        None => return Ok(rows),
    };
    for (i, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let cols: Vec<&str> = line.split(',').map(str::trim).collect();
        let err = |reason: &str| DatasetError::Manifest {
            path: path.to_path_buf(),
            line: i + 1,
            reason: reason.into(),
        };
        let file = cols.get(file_col).ok_or_else(|| err("missing file"))?;
        let flag = match cols.get(flag_col) {
            Some(&"0") => false,
            Some(&"1") => true,
            _ => return Err(err("outer_wall_leak_flag is not 0 or 1")),
        };
        if file.is_empty() || file.contains('/') || file.contains('\\') {
            return Err(err("bad file name"));
        }
        rows.push(ManifestRow {
            file: file.to_string(),
            outer_wall_leak: flag,
        });
    }
    Ok(rows)
}

/// Building and plan number of an annotation file `<xx>_<yy>_<hash>_<nnnn>.txt`: the plans
/// that share the hash are floors/variants of one dwelling, so they share a building.
pub fn building_of(file: &str) -> (String, String) {
    let stem = file.strip_suffix(".txt").unwrap_or(file);
    match stem.rsplit_once('_') {
        Some((b, n)) if !b.is_empty() => (b.to_string(), n.to_string()),
        _ => (stem.to_string(), "0".to_string()),
    }
}

/// Statistics of one R2V load, for reports.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LeakStats {
    /// Plans the manifest flags as leaking.
    pub flagged: usize,
    /// Plans with a room seed in outside after the border fill.
    pub detected: usize,
    /// Detected plans whose seeds all ended inside after the pocket fill.
    pub resolved: usize,
}

/// Loads every plan of `dir` (= `r2v-floorplans/`) that `opts` accepts, in manifest order (or
/// file-name order when there is no manifest).
pub fn load(dir: &Path, opts: &LoadOptions) -> Result<Vec<MapSample>, DatasetError> {
    load_with_stats(dir, opts).map(|(s, _)| s)
}

/// [`load`] plus leak statistics.
pub fn load_with_stats(
    dir: &Path,
    opts: &LoadOptions,
) -> Result<(Vec<MapSample>, LeakStats), DatasetError> {
    let ann = dir.join("annotations");
    let manifest = dir.join("manifest.csv");
    let rows = if manifest.is_file() {
        let text =
            std::fs::read_to_string(&manifest).map_err(|e| DatasetError::io(&manifest, e))?;
        parse_manifest(&text, &manifest)?
    } else {
        if !ann.is_dir() {
            return Err(DatasetError::MissingSource { path: ann });
        }
        sorted_entries(&ann)?
            .into_iter()
            .filter(|p| p.extension().is_some_and(|e| e == "txt"))
            .filter_map(|p| p.file_name().map(|f| f.to_string_lossy().into_owned()))
            .map(|file| ManifestRow {
                file,
                outer_wall_leak: false,
            })
            .collect()
    };
    let mut out = Vec::new();
    let mut stats = LeakStats::default();
    for row in rows {
        if opts.full(out.len()) {
            break;
        }
        let (building, plan_no) = building_of(&row.file);
        if !opts.accepts(Source::R2v, &building, Licence::Mit) {
            continue;
        }
        let path = ann.join(&row.file);
        let text = std::fs::read_to_string(&path).map_err(|e| DatasetError::io(&path, e))?;
        let plan = parse_plan(&text, &path)?;
        let r = rasterize_with(&plan, opts.r2v_furniture, opts.r2v_door_gaps, &path)?;
        stats.flagged += row.outer_wall_leak as usize;
        stats.detected += (r.leaking_seeds > 0) as usize;
        stats.resolved += (r.leaking_seeds > 0 && r.unresolved_seeds == 0) as usize;
        let variant = match (opts.r2v_furniture, opts.r2v_door_gaps) {
            (false, false) => "",
            (true, false) => "/furniture",
            (false, true) => "/doors",
            (true, true) => "/furniture/doors",
        };
        out.push(MapSample {
            id: format!("r2v/{building}/{plan_no}{variant}"),
            source: Source::R2v,
            building,
            licence: Licence::Mit,
            map: r.map,
        });
    }
    Ok((out, stats))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square_plan() -> String {
        // One square room, walls given in both directions, a door, a room label, one icon.
        [
            "0\t0\t100\t0\twall\t1\t1\t",
            "100\t100\t100\t0\twall\t1\t1\t",
            "0\t100\t100\t100\twall\t1\t1",
            "0\t0\t0\t100\twall\t1\t1\t",
            "40\t0\t60\t0\tdoor\t1\t1\t",
            "45\t45\t55\t55\tbedroom\t1\t1\t",
            "10\t10\t19.9\t19.9\ttoilet\t1\t2\t",
        ]
        .join("\n")
    }

    #[test]
    fn square_room_counts_follow_from_the_geometry() {
        let p = Path::new("square.txt");
        let plan = parse_plan(&square_plan(), p).unwrap();
        assert_eq!((plan.walls.len(), plan.doors.len()), (4, 1));
        assert_eq!((plan.icons.len(), plan.rooms.len()), (1, 1));
        let r = rasterize(&plan, false, p).unwrap();
        // Scale 208/100: the wall centre lines land on pixels 8 and 216, and the 3x3 stamp
        // makes a ring from 7 to 217 (211 px) around an interior 10..=214 (205 px).
        let outer = 211 * 211;
        let inner = 205 * 205;
        assert_eq!(r.map.counts(), [inner, outer - inner, 224 * 224 - outer]);
        assert_eq!(r.map.get(8, 100), Class::Occupied);
        assert_eq!(r.map.get(6, 100), Class::Outside);
        assert_eq!(r.map.get(10, 100), Class::Free);
        assert_eq!((r.leaking_seeds, r.unresolved_seeds), (0, 0));
        // Furniture: the toilet spans plan 10..19.9 -> pixels 28..=49 (22 px square).
        let f = rasterize(&plan, true, p).unwrap();
        // The door (40..60 on the top wall) opens a gap there and nowhere else; inside and
        // outside stay as with the door closed.
        let d = rasterize_with(&plan, false, true, p).unwrap();
        let opened: Vec<usize> = (0..r.map.data.len())
            .filter(|&i| r.map.data[i] != d.map.data[i])
            .collect();
        assert!(!opened.is_empty());
        assert!(opened
            .iter()
            .all(|&i| r.map.data[i] == Class::Occupied && d.map.data[i] == Class::Free));
        let rows: Vec<usize> = opened.iter().map(|&i| i / MAP_SIZE).collect();
        assert!(
            rows.iter().max().unwrap() - rows.iter().min().unwrap() <= 2,
            "{rows:?}"
        );
        assert_eq!(f.map.counts()[1], outer - inner + 22 * 22);
        assert_eq!(f.map.get(28, 49), Class::Occupied);
        assert_eq!(f.map.get(50, 50), Class::Free);
    }

    #[test]
    fn a_room_behind_a_wall_gap_is_refilled_from_its_seed() {
        // The top wall stops at plan x = 94 (pixel 203, stamp to 204), leaving a gap of
        // columns 205..=214 in rows 7..=9 before the right wall's stamp (215..=217).
        let text = square_plan().replace("0\t0\t100\t0\twall", "0\t0\t94\t0\twall");
        let p = Path::new("gap.txt");
        let plan = parse_plan(&text, p).unwrap();
        let r = rasterize(&plan, false, p).unwrap();
        assert_eq!((r.leaking_seeds, r.unresolved_seeds), (1, 0));
        // Every gap pixel sees walls left, right and below: enclosed, so it joins the room;
        // one pixel above the gap sees a wall only below and stays outside.
        let gap = 10 * 3;
        let ring = 211 * 211 - 205 * 205;
        assert_eq!(
            r.map.counts(),
            [205 * 205 + gap, ring - gap, 224 * 224 - 205 * 205 - ring]
        );
        assert_eq!(r.map.get(209, 8), Class::Free);
        assert_eq!(r.map.get(209, 6), Class::Outside);
    }

    #[test]
    fn a_three_sided_balcony_fills_but_an_open_one_does_not() {
        // Room 0..100 plus a balcony below it: side walls down to y = 130, no bottom wall.
        let mut text = square_plan();
        text.push_str("\n0\t100\t0\t130\twall\t1\t1\n100\t100\t100\t130\twall\t1\t1\n");
        let pocket = format!("{text}40\t110\t60\t120\tbalcony\t1\t1\n");
        let p = Path::new("balcony.txt");
        let r = rasterize(&parse_plan(&pocket, p).unwrap(), false, p).unwrap();
        assert_eq!((r.leaking_seeds, r.unresolved_seeds), (1, 0));
        // Scale 208/130 = 1.6; the pocket spans x 10..=166 (between the side-wall stamps)
        // and y from below the room's bottom wall stamp to the side walls' last row.
        let y_wall = (8.0 + 100.0 * 1.6f64).floor() as usize; // 168
        let y_end = (8.0 + 130.0 * 1.6f64 + 1e-9).floor() as usize + 1; // 217
        let x0 = (8.0 + (208.0 - 160.0) / 2.0) as usize; // 32: plan centred horizontally
        let x1 = x0 + 160;
        for y in y_wall + 2..=y_end {
            assert_eq!(r.map.get(x0 + 2, y), Class::Free, "y {y}");
            assert_eq!(r.map.get(x1 - 2, y), Class::Free, "y {y}");
        }
        assert_eq!(r.map.get((x0 + x1) / 2, y_end + 1), Class::Outside);
        assert_eq!(r.map.get(x0 - 2, y_end - 5), Class::Outside);
        let free = r.map.counts()[0];
        let room = (x1 - x0 - 3) * (y_wall - 1 - (8 + 2));
        let pocket_area = (x1 - x0 - 3) * (y_end - (y_wall + 1));
        assert_eq!(free, room + pocket_area);
        // The same balcony label far from any wall stays outside.
        let open = format!("{}\n40\t300\t60\t310\tbalcony\t1\t1\n", square_plan());
        let r = rasterize(&parse_plan(&open, p).unwrap(), false, p).unwrap();
        assert_eq!((r.leaking_seeds, r.unresolved_seeds), (1, 1));
    }

    #[test]
    fn bad_annotations_are_errors() {
        let p = Path::new("bad.txt");
        assert!(parse_plan("1\t2\t3\twall", p).is_err());
        assert!(parse_plan("1\t2\tx\t4\twall\t1\t1", p).is_err());
        assert!(parse_plan("1\t2\t3\t4\tsofa\t1\t1", p).is_err());
        assert!(parse_plan("1\t2\t3\t4\tbedroom\t1\t1", p).is_err());
        let plan = parse_plan("5\t5\t5\t5\twall\t1\t1", p).unwrap();
        assert!(rasterize(&plan, false, p).is_err());
    }

    #[test]
    fn manifest_and_building_names() {
        let m = "file,original_path,outer_wall_leak_flag,sha256_16\n\
                 00_02_aa_0001.txt,data/x,1,ff\n00_02_aa_0002.txt,data/y,0,ee\n";
        let rows = parse_manifest(m, Path::new("m.csv")).unwrap();
        assert_eq!(rows.len(), 2);
        assert!(rows[0].outer_wall_leak && !rows[1].outer_wall_leak);
        assert_eq!(
            building_of(&rows[1].file),
            ("00_02_aa".to_string(), "0002".to_string())
        );
        assert!(parse_manifest("file,outer_wall_leak_flag\na.txt,2\n", Path::new("m")).is_err());
        assert!(parse_manifest("file,x\n", Path::new("m")).is_err());
        assert!(parse_manifest("file,outer_wall_leak_flag\n../a.txt,0\n", Path::new("m")).is_err());
    }
}
