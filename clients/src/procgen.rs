//! Seeded procedural floor plans at the model's 224x224 scale, drawn as 3-class [`ClassMap`]s.
//!
//! Why: the real map sets in `shared/data` are small (tens of buildings) and some are
//! non-commercial, so experiments and tests need an unlimited, licence-free, reproducible supply
//! of maps that *look like* indoor plans — a building footprint with outside around it, rooms off
//! corridors, thin walls with door gaps, furniture — and whose invariants (one connected free
//! space, walls closing the building) hold by construction, so a planner or metric test can rely
//! on them.
//!
//! How, in order:
//! 1. The building's bounding box is the map minus a random outside margin per side.
//! 2. Its interior is split recursively (a guillotine BSP): large regions sometimes get a corridor
//!    strip along their long axis, other regions are split by a wall across their long side until
//!    every room fits [`GeneratorParams::max_room_size`]. Each split wall has its own thickness.
//! 3. The footprint is made non-rectangular by deleting whole BSP subtrees that touch the outline
//!    (L-, T-, U-shapes; the outline then follows existing walls, as in real buildings), and a
//!    courtyard by deleting an interior subtree. A deletion is only kept if the remaining rooms
//!    stay connected through walls long enough for a door.
//! 4. Each kept room is drawn as its interior (free) inside a frame of its own walls (occupied),
//!    so free space can never touch outside — not even diagonally.
//! 5. Doors: a random spanning tree over the door-capable room adjacencies (biased towards
//!    corridor doors), plus corridor doors for rooms that lack one and a few loop-closing doors.
//! 6. Furniture: rectangles, mostly flush against walls, kept clear of door mouths and spaced so
//!    that they never cut a room's free space in two (checked by flood fill per piece).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use thiserror::Error;

use mapmae::grid::{Class, ClassMap, MAP_SIZE};

/// Wall left on each side of a door, so a door never merges into a wall junction.
const DOOR_MARGIN: usize = 2;
/// Largest map side accepted; bounds the allocation a caller can request.
const MAX_MAP_SIZE: usize = 4096;
/// A region gets a corridor only if it holds at least this share of the building's interior:
/// corridors are a building-scale feature, not a room-scale one.
const CORRIDOR_MIN_SHARE: f64 = 0.25;
/// Share of the building interior that a footprint notch may take, and that must remain.
const NOTCH_SHARE: (f64, f64) = (0.05, 0.35);
const MIN_KEPT_SHARE: f64 = 0.5;
/// Share of the building interior a courtyard may take.
const COURTYARD_SHARE: (f64, f64) = (0.02, 0.14);
/// Whole-plan retries when the room graph cannot be connected by doors; each retry draws new
/// random numbers from the same seeded stream, so the result stays deterministic.
const MAX_ATTEMPTS: usize = 64;
/// Placement tries per room for furniture.
const FURNITURE_TRIES: usize = 40;

/// Knobs of the generator. All lengths are in pixels of the output map; `(lo, hi)` pairs are
/// inclusive ranges from which each instance draws uniformly.
#[derive(Debug, Clone, PartialEq)]
pub struct GeneratorParams {
    /// Side of the square output map. Default 224, the model's input.
    pub size: usize,
    /// Outside band between the map border and the building's bounding box, drawn per side.
    /// Default (4, 28): buildings fill most of the view, as in the letterboxed real plans.
    pub outside_margin: (usize, usize),
    /// Thickness of interior walls. Default (2, 3), what 1–3 px native walls become at 224.
    pub wall_thickness: (usize, usize),
    /// Thickness of the building's outline walls. Default (3, 3): exterior walls are thicker.
    pub outer_wall_thickness: (usize, usize),
    /// Smallest interior side of a room; no split makes a smaller room. Default 20.
    pub min_room_size: usize,
    /// Regions with a longer side are always split further. Must be at least
    /// `2 * min_room_size + wall_thickness.1` so that such a split is always possible.
    /// Default 64.
    pub max_room_size: usize,
    /// Chance that a region small enough to be a room stops splitting; higher gives fewer,
    /// larger rooms. Default 0.35.
    pub stop_prob: f64,
    /// Chance that a building-scale region gets a corridor along its long axis. Default 0.7.
    pub corridor_prob: f64,
    /// Width of corridors. Default (10, 16).
    pub corridor_width: (usize, usize),
    /// Width of door gaps; a door is narrowed (never below `door_width.0`) to fit a short wall.
    /// Default (7, 11).
    pub door_width: (usize, usize),
    /// Chance that a wall between two rooms not needed for connectivity still gets a door,
    /// creating loops. Default 0.15.
    pub extra_door_prob: f64,
    /// Target share of each room's floor covered by furniture (0 disables it). Each room draws
    /// its own share between 0.5x and 1.5x this. Default 0.07.
    pub furniture_density: f64,
    /// Side lengths of furniture rectangles. Default (4, 14).
    pub furniture_size: (usize, usize),
    /// Minimum free gap between furniture pieces, and between free-standing pieces and walls,
    /// so that a robot-sized path always remains. Default 4.
    pub furniture_clearance: usize,
    /// Chance that the footprint gets one or two notches (L/T/U shapes). Default 0.6.
    pub shape_prob: f64,
    /// Chance of an internal courtyard (outside) where the plan allows one. Default 0.2.
    pub courtyard_prob: f64,
}

impl Default for GeneratorParams {
    fn default() -> Self {
        GeneratorParams {
            size: MAP_SIZE,
            outside_margin: (4, 28),
            wall_thickness: (2, 3),
            outer_wall_thickness: (3, 3),
            min_room_size: 20,
            max_room_size: 64,
            stop_prob: 0.35,
            corridor_prob: 0.7,
            corridor_width: (10, 16),
            door_width: (7, 11),
            extra_door_prob: 0.15,
            furniture_density: 0.07,
            furniture_size: (4, 14),
            furniture_clearance: 4,
            shape_prob: 0.6,
            courtyard_prob: 0.2,
        }
    }
}

/// Why parameters were refused or a plan could not be made.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ProcgenError {
    #[error("{field}: range ({lo}, {hi}) is empty or starts below {min}")]
    BadRange {
        field: &'static str,
        lo: usize,
        hi: usize,
        min: usize,
    },
    #[error("{field}: {value} is not a probability in [0, 1]")]
    BadProbability { field: &'static str, value: f64 },
    #[error("size {size} is outside {min}..={max}")]
    BadSize { size: usize, min: usize, max: usize },
    #[error("{0}")]
    Inconsistent(String),
    #[error("no connected plan after {0} attempts; loosen the room/door sizes")]
    Exhausted(usize),
}

/// What a room-like space is used for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpaceKind {
    Room,
    Corridor,
}

/// An axis-aligned pixel rectangle, half-open: `x0 <= x < x1`, `y0 <= y < y1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rect {
    pub x0: usize,
    pub y0: usize,
    pub x1: usize,
    pub y1: usize,
}

impl Rect {
    pub fn width(&self) -> usize {
        self.x1 - self.x0
    }
    pub fn height(&self) -> usize {
        self.y1 - self.y0
    }
    pub fn area(&self) -> usize {
        self.width() * self.height()
    }
    pub fn contains(&self, x: usize, y: usize) -> bool {
        x >= self.x0 && x < self.x1 && y >= self.y0 && y < self.y1
    }
    fn intersects(&self, o: &Rect) -> bool {
        self.x0 < o.x1 && o.x0 < self.x1 && self.y0 < o.y1 && o.y0 < self.y1
    }
    fn grown(&self, d: usize) -> Rect {
        Rect {
            x0: self.x0.saturating_sub(d),
            y0: self.y0.saturating_sub(d),
            x1: self.x1 + d,
            y1: self.y1 + d,
        }
    }
    fn clipped(&self, o: &Rect) -> Rect {
        let x0 = self.x0.max(o.x0);
        let y0 = self.y0.max(o.y0);
        Rect {
            x0,
            y0,
            x1: self.x1.min(o.x1).max(x0),
            y1: self.y1.min(o.y1).max(y0),
        }
    }
}

/// One room or corridor of a plan: its free interior (walls excluded).
#[derive(Debug, Clone, PartialEq)]
pub struct Space {
    pub interior: Rect,
    pub kind: SpaceKind,
}

/// A door: the gap cut through the wall between `spaces.0` and `spaces.1` (indices into
/// [`FloorPlan::spaces`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Door {
    pub gap: Rect,
    pub spaces: (usize, usize),
}

/// A generated plan: the map plus the structure it was drawn from, so experiments can pick
/// start/goal rooms or doorways without re-segmenting the map.
#[derive(Debug, Clone, PartialEq)]
pub struct FloorPlan {
    pub map: ClassMap,
    pub spaces: Vec<Space>,
    pub doors: Vec<Door>,
    /// Furniture rectangles (occupied), inside room interiors.
    pub furniture: Vec<Rect>,
}

impl GeneratorParams {
    /// Checks every field and their mutual consistency, so that [`generate`] cannot fail or
    /// loop on a split that is impossible.
    pub fn validate(&self) -> Result<(), ProcgenError> {
        let range = |field, (lo, hi): (usize, usize), min| {
            if lo > hi || lo < min {
                Err(ProcgenError::BadRange { field, lo, hi, min })
            } else {
                Ok(())
            }
        };
        range("outside_margin", self.outside_margin, 0)?;
        range("wall_thickness", self.wall_thickness, 1)?;
        range("outer_wall_thickness", self.outer_wall_thickness, 1)?;
        range("corridor_width", self.corridor_width, 1)?;
        range("door_width", self.door_width, 1)?;
        range("furniture_size", self.furniture_size, 1)?;
        for (field, value) in [
            ("stop_prob", self.stop_prob),
            ("corridor_prob", self.corridor_prob),
            ("extra_door_prob", self.extra_door_prob),
            ("furniture_density", self.furniture_density),
            ("shape_prob", self.shape_prob),
            ("courtyard_prob", self.courtyard_prob),
        ] {
            if !(0.0..=1.0).contains(&value) {
                return Err(ProcgenError::BadProbability { field, value });
            }
        }
        if !(32..=MAX_MAP_SIZE).contains(&self.size) {
            return Err(ProcgenError::BadSize {
                size: self.size,
                min: 32,
                max: MAX_MAP_SIZE,
            });
        }
        let door_min = self.door_width.0 + 2 * DOOR_MARGIN;
        if self.min_room_size < door_min {
            return Err(ProcgenError::Inconsistent(format!(
                "min_room_size {} cannot hold a door of {} plus {} px wall each side",
                self.min_room_size, self.door_width.0, DOOR_MARGIN
            )));
        }
        if self.max_room_size < 2 * self.min_room_size + self.wall_thickness.1 {
            return Err(ProcgenError::Inconsistent(format!(
                "max_room_size {} must be >= 2 * min_room_size + wall_thickness.1 = {}",
                self.max_room_size,
                2 * self.min_room_size + self.wall_thickness.1
            )));
        }
        let interior = self
            .size
            .checked_sub(2 * (self.outside_margin.1 + self.outer_wall_thickness.1));
        let need = 2 * self.min_room_size + self.wall_thickness.1;
        if interior.is_none_or(|i| i < need) {
            return Err(ProcgenError::Inconsistent(format!(
                "a {} px map with margins up to {} and outline walls up to {} leaves less than \
                 the {need} px two rooms need",
                self.size, self.outside_margin.1, self.outer_wall_thickness.1
            )));
        }
        Ok(())
    }
}

/// The map of [`generate_plan`].
pub fn generate(params: &GeneratorParams, seed: u64) -> Result<ClassMap, ProcgenError> {
    generate_plan(params, seed).map(|p| p.map)
}

/// A floor plan drawn from `seed`: the same seed and parameters always give the same plan.
pub fn generate_plan(params: &GeneratorParams, seed: u64) -> Result<FloorPlan, ProcgenError> {
    params.validate()?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for _ in 0..MAX_ATTEMPTS {
        if let Some(plan) = attempt(params, &mut rng) {
            return Ok(plan);
        }
    }
    Err(ProcgenError::Exhausted(MAX_ATTEMPTS))
}

/// A BSP node: a region's interior and the thickness of the wall on each side
/// (left, top, right, bottom).
#[derive(Debug, Clone)]
struct Node {
    rect: Rect,
    walls: [usize; 4],
    children: Vec<usize>,
    kind: SpaceKind,
    /// Direction (`true` = along x) of the corridor this region borders, inherited down the
    /// tree, so that a room band beside a corridor is never split by a parallel one — that
    /// would leave a band of sliver rooms between two corridors.
    corridor_along_x: Option<bool>,
}

/// Two leaves sharing a wall: the wall strip between them over their common extent.
#[derive(Debug, Clone)]
struct Adjacency {
    a: usize,
    b: usize,
    /// The wall pixels between the two interiors over the overlap of their extents.
    strip: Rect,
    /// True when the wall is vertical (the leaves are left/right of each other).
    vertical: bool,
}

impl Adjacency {
    /// Length of the shared wall along its run.
    fn run(&self) -> usize {
        if self.vertical {
            self.strip.height()
        } else {
            self.strip.width()
        }
    }
}

fn draw(rng: &mut ChaCha8Rng, (lo, hi): (usize, usize)) -> usize {
    rng.random_range(lo..=hi.max(lo))
}

/// An integer in `lo..=hi` biased towards the middle (mean of two uniforms), so splits rarely
/// make one sliver room and one huge one.
fn middling(rng: &mut ChaCha8Rng, lo: usize, hi: usize) -> usize {
    let u = (rng.random::<f64>() + rng.random::<f64>()) / 2.0;
    lo + (u * (hi.saturating_sub(lo)) as f64).round() as usize
}

fn attempt(p: &GeneratorParams, rng: &mut ChaCha8Rng) -> Option<FloorPlan> {
    let outer = draw(rng, p.outer_wall_thickness);
    let margins: Vec<usize> = (0..4).map(|_| draw(rng, p.outside_margin)).collect();
    let root = Rect {
        x0: margins[0] + outer,
        y0: margins[1] + outer,
        x1: p.size - margins[2] - outer,
        y1: p.size - margins[3] - outer,
    };
    let nodes = subdivide(p, rng, root, outer);
    let leaves: Vec<usize> = (0..nodes.len())
        .filter(|&i| nodes[i].children.is_empty())
        .collect();
    let adjacency = adjacencies(&nodes, &leaves);
    let door_min = p.door_width.0 + 2 * DOOR_MARGIN;
    let doorable: Vec<&Adjacency> = adjacency.iter().filter(|e| e.run() >= door_min).collect();
    let mut kept = vec![true; leaves.len()];
    if !connected(&kept, &doorable) {
        return None;
    }
    shape_footprint(
        p, rng, &nodes, &leaves, &adjacency, &doorable, root, &mut kept,
    );

    let spaces_of_leaf: Vec<Option<usize>> = {
        let mut next = 0;
        kept.iter()
            .map(|&k| {
                k.then(|| {
                    next += 1;
                    next - 1
                })
            })
            .collect()
    };
    let spaces: Vec<Space> = leaves
        .iter()
        .zip(&kept)
        .filter(|(_, &k)| k)
        .map(|(&n, _)| Space {
            interior: nodes[n].rect,
            kind: nodes[n].kind,
        })
        .collect();
    let mut map = ClassMap::filled(p.size, p.size, Class::Outside);
    for (&n, _) in leaves.iter().zip(&kept).filter(|(_, &k)| k) {
        let node = &nodes[n];
        let frame = Rect {
            x0: node.rect.x0 - node.walls[0],
            y0: node.rect.y0 - node.walls[1],
            x1: node.rect.x1 + node.walls[2],
            y1: node.rect.y1 + node.walls[3],
        };
        fill(&mut map, &frame, Class::Occupied);
    }
    for s in &spaces {
        fill(&mut map, &s.interior, Class::Free);
    }
    let doors = place_doors(p, rng, &nodes, &leaves, &doorable, &kept, &spaces_of_leaf);
    for d in &doors {
        fill(&mut map, &d.gap, Class::Free);
    }
    let furniture = furnish(p, rng, &mut map, &spaces, &doors);
    Some(FloorPlan {
        map,
        spaces,
        doors,
        furniture,
    })
}

fn fill(map: &mut ClassMap, r: &Rect, c: Class) {
    for y in r.y0..r.y1.min(map.height) {
        for x in r.x0..r.x1.min(map.width) {
            map.set(x, y, c);
        }
    }
}

/// Guillotine split of the building interior into rooms and corridors.
fn subdivide(p: &GeneratorParams, rng: &mut ChaCha8Rng, root: Rect, outer: usize) -> Vec<Node> {
    let mut nodes = vec![Node {
        rect: root,
        walls: [outer; 4],
        children: Vec::new(),
        kind: SpaceKind::Room,
        corridor_along_x: None,
    }];
    let root_area = root.area() as f64;
    let min = p.min_room_size;
    let mut stack = vec![0usize];
    while let Some(i) = stack.pop() {
        let Node {
            rect,
            walls,
            corridor_along_x,
            ..
        } = nodes[i].clone();
        let (w, h) = (rect.width(), rect.height());
        let t = draw(rng, p.wall_thickness);

        // A corridor runs along the long axis and splits the short one into two room bands.
        if rect.area() as f64 >= CORRIDOR_MIN_SHARE * root_area && rng.random_bool(p.corridor_prob)
        {
            let cw = draw(rng, p.corridor_width);
            let along_x = w >= h;
            let short = if along_x { h } else { w };
            if short >= 2 * min + 2 * t + cw && corridor_along_x != Some(along_x) {
                let a = middling(rng, min, short - min - cw - 2 * t);
                let cuts = [a, a + t + cw];
                let kids = split_at(&rect, &walls, along_x, &cuts, t);
                for (k, (r, wl)) in kids.into_iter().enumerate() {
                    let kind = if k == 1 {
                        SpaceKind::Corridor
                    } else {
                        SpaceKind::Room
                    };
                    push_child(&mut nodes, &mut stack, i, (r, wl), kind, Some(along_x));
                }
                continue;
            }
        }

        let can_x = w >= 2 * min + t;
        let can_y = h >= 2 * min + t;
        let must = w > p.max_room_size || h > p.max_room_size;
        if !(can_x || can_y) || (!must && rng.random_bool(p.stop_prob)) {
            continue;
        }
        // A vertical wall (split along x) for wide regions, horizontal for tall ones.
        let split_x = match (can_x, can_y) {
            (true, false) => true,
            (false, true) => false,
            _ if w * 4 > h * 5 => true,
            _ if h * 4 > w * 5 => false,
            _ => rng.random_bool(0.5),
        };
        let len = if split_x { w } else { h };
        let s = middling(rng, min, len - min - t);
        // `split_at` with along_x = false cuts the x extent: a vertical wall.
        for (r, wl) in split_at(&rect, &walls, !split_x, &[s], t) {
            push_child(
                &mut nodes,
                &mut stack,
                i,
                (r, wl),
                SpaceKind::Room,
                corridor_along_x,
            );
        }
    }
    nodes
}

fn push_child(
    nodes: &mut Vec<Node>,
    stack: &mut Vec<usize>,
    parent: usize,
    (rect, walls): (Rect, [usize; 4]),
    kind: SpaceKind,
    corridor_along_x: Option<bool>,
) {
    let id = nodes.len();
    nodes.push(Node {
        rect,
        walls,
        children: Vec::new(),
        kind,
        corridor_along_x,
    });
    nodes[parent].children.push(id);
    if kind == SpaceKind::Room {
        stack.push(id);
    }
}

/// Cuts `rect` by walls of thickness `t` that start at offsets `cuts` (ascending, relative to
/// the start of the cut axis). `along_x` walls run along x, i.e. they cut the y extent.
fn split_at(
    rect: &Rect,
    walls: &[usize; 4],
    along_x: bool,
    cuts: &[usize],
    t: usize,
) -> Vec<(Rect, [usize; 4])> {
    let (start, end) = if along_x {
        (rect.y0, rect.y1)
    } else {
        (rect.x0, rect.x1)
    };
    let mut out = Vec::new();
    let mut lo = start;
    let mut lo_wall = if along_x { walls[1] } else { walls[0] };
    for (k, &c) in cuts
        .iter()
        .chain(std::iter::once(&(end - start)))
        .enumerate()
    {
        let hi = start + c;
        let last = k == cuts.len();
        let hi_wall = if last {
            if along_x {
                walls[3]
            } else {
                walls[2]
            }
        } else {
            t
        };
        let (r, wl) = if along_x {
            (
                Rect {
                    x0: rect.x0,
                    y0: lo,
                    x1: rect.x1,
                    y1: hi,
                },
                [walls[0], lo_wall, walls[2], hi_wall],
            )
        } else {
            (
                Rect {
                    x0: lo,
                    y0: rect.y0,
                    x1: hi,
                    y1: rect.y1,
                },
                [lo_wall, walls[1], hi_wall, walls[3]],
            )
        };
        out.push((r, wl));
        lo = hi + t;
        lo_wall = t;
    }
    out
}

/// Every pair of leaves separated by exactly one wall, with the shared wall strip.
fn adjacencies(nodes: &[Node], leaves: &[usize]) -> Vec<Adjacency> {
    let mut out = Vec::new();
    for (a, &na) in leaves.iter().enumerate() {
        for (b, &nb) in leaves.iter().enumerate() {
            let (ra, rb) = (&nodes[na].rect, &nodes[nb].rect);
            let wall_right = nodes[na].walls[2];
            if ra.x1 + wall_right == rb.x0 && nodes[nb].walls[0] == wall_right {
                let (y0, y1) = (ra.y0.max(rb.y0), ra.y1.min(rb.y1));
                if y1 > y0 {
                    out.push(Adjacency {
                        a,
                        b,
                        strip: Rect {
                            x0: ra.x1,
                            y0,
                            x1: rb.x0,
                            y1,
                        },
                        vertical: true,
                    });
                }
            }
            let wall_below = nodes[na].walls[3];
            if ra.y1 + wall_below == rb.y0 && nodes[nb].walls[1] == wall_below {
                let (x0, x1) = (ra.x0.max(rb.x0), ra.x1.min(rb.x1));
                if x1 > x0 {
                    out.push(Adjacency {
                        a,
                        b,
                        strip: Rect {
                            x0,
                            y0: ra.y1,
                            x1,
                            y1: rb.y0,
                        },
                        vertical: false,
                    });
                }
            }
        }
    }
    out
}

fn find(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

/// Whether the kept leaves form one component over the given (door-capable) adjacencies.
fn connected(kept: &[bool], edges: &[&Adjacency]) -> bool {
    let mut parent: Vec<usize> = (0..kept.len()).collect();
    for e in edges {
        if kept[e.a] && kept[e.b] {
            let (ra, rb) = (find(&mut parent, e.a), find(&mut parent, e.b));
            parent[ra] = rb;
        }
    }
    let mut roots = (0..kept.len())
        .filter(|&i| kept[i])
        .map(|i| find(&mut parent, i));
    match roots.next() {
        None => false,
        Some(r) => roots.all(|x| x == r),
    }
}

/// Notches and courtyards: deletes BSP subtrees (sets their leaves to not kept).
#[allow(clippy::too_many_arguments)]
fn shape_footprint(
    p: &GeneratorParams,
    rng: &mut ChaCha8Rng,
    nodes: &[Node],
    leaves: &[usize],
    adjacency: &[Adjacency],
    doorable: &[&Adjacency],
    root: Rect,
    kept: &mut [bool],
) {
    // Leaf positions (into `leaves`) of each node's subtree; children have larger ids than
    // their parent, so one reverse pass accumulates them.
    let mut below: Vec<Vec<usize>> = vec![Vec::new(); nodes.len()];
    for (li, &n) in leaves.iter().enumerate() {
        below[n].push(li);
    }
    for i in (0..nodes.len()).rev() {
        for &c in &nodes[i].children {
            let kids = below[c].clone();
            below[i].extend(kids);
        }
    }
    let root_area = root.area() as f64;
    let has_corridor = |i: usize| {
        below[i]
            .iter()
            .any(|&li| nodes[leaves[li]].kind == SpaceKind::Corridor)
    };
    let share = |i: usize| nodes[i].rect.area() as f64 / root_area;
    let kept_share = |kept: &[bool]| {
        leaves
            .iter()
            .zip(kept.iter())
            .filter(|(_, &k)| k)
            .map(|(&n, _)| nodes[n].rect.area() as f64)
            .sum::<f64>()
            / root_area
    };
    let sides_on_outline = |r: &Rect| {
        [
            r.x0 == root.x0,
            r.y0 == root.y0,
            r.x1 == root.x1,
            r.y1 == root.y1,
        ]
        .iter()
        .filter(|&&b| b)
        .count()
    };

    if rng.random_bool(p.shape_prob) {
        let cuts = rng.random_range(1..=2usize);
        for _ in 0..cuts {
            // Corner subtrees (two outline sides) make L-shapes and are preferred 3:1 over
            // edge subtrees (U/T notches).
            let mut candidates: Vec<(f64, usize)> = (1..nodes.len())
                .filter(|&i| {
                    sides_on_outline(&nodes[i].rect) >= 1
                        && (NOTCH_SHARE.0..=NOTCH_SHARE.1).contains(&share(i))
                        && !has_corridor(i)
                        && below[i].iter().all(|&li| kept[li])
                })
                .map(|i| {
                    let weight = if sides_on_outline(&nodes[i].rect) >= 2 {
                        3.0
                    } else {
                        1.0
                    };
                    (rng.random::<f64>().powf(1.0 / weight), i)
                })
                .collect();
            // Weighted random order (Efraimidis–Spirakis keys), best first.
            candidates.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
            for &(_, i) in &candidates {
                let mut trial = kept.to_vec();
                below[i].iter().for_each(|&li| trial[li] = false);
                if trial.iter().filter(|&&k| k).count() >= 3
                    && kept_share(&trial) >= MIN_KEPT_SHARE
                    && connected(&trial, doorable)
                {
                    kept.copy_from_slice(&trial);
                    break;
                }
            }
        }
    }

    if rng.random_bool(p.courtyard_prob) {
        let mut candidates: Vec<(f64, usize)> = (1..nodes.len())
            .filter(|&i| {
                let r = nodes[i].rect;
                sides_on_outline(&r) == 0
                    && (COURTYARD_SHARE.0..=COURTYARD_SHARE.1).contains(&share(i))
                    && !has_corridor(i)
                    && below[i].iter().all(|&li| kept[li])
            })
            .map(|i| (rng.random::<f64>(), i))
            .collect();
        candidates.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        for &(_, i) in &candidates {
            let inside = &below[i];
            // Every neighbour must stay a room, so the courtyard is walled in on all sides.
            let touches_removed = adjacency.iter().any(|e| {
                (inside.contains(&e.a) && !inside.contains(&e.b) && !kept[e.b])
                    || (inside.contains(&e.b) && !inside.contains(&e.a) && !kept[e.a])
            });
            if touches_removed {
                continue;
            }
            let mut trial = kept.to_vec();
            inside.iter().for_each(|&li| trial[li] = false);
            if trial.iter().filter(|&&k| k).count() >= 3
                && kept_share(&trial) >= MIN_KEPT_SHARE
                && connected(&trial, doorable)
            {
                kept.copy_from_slice(&trial);
                break;
            }
        }
    }
}

/// Chooses which walls get doors and where, returning the gaps in space indices.
fn place_doors(
    p: &GeneratorParams,
    rng: &mut ChaCha8Rng,
    nodes: &[Node],
    leaves: &[usize],
    doorable: &[&Adjacency],
    kept: &[bool],
    space_of_leaf: &[Option<usize>],
) -> Vec<Door> {
    let is_corridor = |li: usize| nodes[leaves[li]].kind == SpaceKind::Corridor;
    let edges: Vec<&Adjacency> = doorable
        .iter()
        .copied()
        .filter(|e| kept[e.a] && kept[e.b])
        .collect();
    // Kruskal over random weights; corridor edges get lighter weights so most rooms open onto
    // a corridor, as offices do, instead of chaining through each other.
    let mut order: Vec<(f64, usize)> = edges
        .iter()
        .enumerate()
        .map(|(k, e)| {
            let bias = if is_corridor(e.a) || is_corridor(e.b) {
                0.0
            } else {
                0.6
            };
            (rng.random::<f64>() + bias, k)
        })
        .collect();
    order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut parent: Vec<usize> = (0..kept.len()).collect();
    let mut chosen = vec![false; edges.len()];
    for &(_, k) in &order {
        let (ra, rb) = (find(&mut parent, edges[k].a), find(&mut parent, edges[k].b));
        if ra != rb {
            parent[ra] = rb;
            chosen[k] = true;
        }
    }
    let mut has_corridor_door = vec![false; kept.len()];
    for (k, e) in edges.iter().enumerate() {
        if chosen[k] && (is_corridor(e.a) || is_corridor(e.b)) {
            has_corridor_door[e.a] = true;
            has_corridor_door[e.b] = true;
        }
    }
    for (k, e) in edges.iter().enumerate() {
        if chosen[k] {
            continue;
        }
        let corridor_edge = is_corridor(e.a) != is_corridor(e.b);
        let room = if is_corridor(e.a) { e.b } else { e.a };
        if corridor_edge && !has_corridor_door[room] {
            if rng.random_bool(0.7) {
                chosen[k] = true;
                has_corridor_door[room] = true;
            }
        } else if rng.random_bool(p.extra_door_prob) {
            chosen[k] = true;
        }
    }

    let mut doors = Vec::new();
    for (k, e) in edges.iter().enumerate() {
        if !chosen[k] {
            continue;
        }
        let room_for_door = e.run() - 2 * DOOR_MARGIN;
        let width = draw(rng, p.door_width).min(room_for_door);
        let (lo, hi) = if e.vertical {
            (e.strip.y0, e.strip.y1)
        } else {
            (e.strip.x0, e.strip.x1)
        };
        let start = rng.random_range(lo + DOOR_MARGIN..=hi - DOOR_MARGIN - width);
        let gap = if e.vertical {
            Rect {
                y0: start,
                y1: start + width,
                ..e.strip
            }
        } else {
            Rect {
                x0: start,
                x1: start + width,
                ..e.strip
            }
        };
        if let (Some(a), Some(b)) = (space_of_leaf[e.a], space_of_leaf[e.b]) {
            doors.push(Door {
                gap,
                spaces: (a, b),
            });
        }
    }
    doors
}

/// The area just inside `room` in front of each of its doors, where nothing may stand.
fn door_mouths(room: &Rect, doors: &[Door], depth: usize) -> Vec<Rect> {
    doors
        .iter()
        .filter_map(|d| {
            let g = d.gap;
            let mouth = if g.x1 == room.x0 || g.x0 == room.x1 {
                // Vertical wall: the mouth extends in x into the room.
                let (x0, x1) = if g.x1 == room.x0 {
                    (room.x0, room.x0 + depth)
                } else {
                    (room.x1.saturating_sub(depth), room.x1)
                };
                Rect {
                    x0,
                    x1,
                    y0: g.y0.saturating_sub(2),
                    y1: g.y1 + 2,
                }
            } else if g.y1 == room.y0 || g.y0 == room.y1 {
                let (y0, y1) = if g.y1 == room.y0 {
                    (room.y0, room.y0 + depth)
                } else {
                    (room.y1.saturating_sub(depth), room.y1)
                };
                Rect {
                    y0,
                    y1,
                    x0: g.x0.saturating_sub(2),
                    x1: g.x1 + 2,
                }
            } else {
                return None;
            };
            let clipped = mouth.clipped(room);
            (clipped.area() > 0 && mouth.intersects(room)).then_some(clipped)
        })
        .collect()
}

/// Places furniture in every room (not corridors) and returns the pieces.
fn furnish(
    p: &GeneratorParams,
    rng: &mut ChaCha8Rng,
    map: &mut ClassMap,
    spaces: &[Space],
    doors: &[Door],
) -> Vec<Rect> {
    let mut placed = Vec::new();
    if p.furniture_density == 0.0 {
        return placed;
    }
    let c = p.furniture_clearance;
    let (lo, hi) = p.furniture_size;
    for (si, space) in spaces.iter().enumerate() {
        if space.kind != SpaceKind::Room {
            continue;
        }
        let room = space.interior;
        let own_doors: Vec<Door> = doors
            .iter()
            .filter(|d| d.spaces.0 == si || d.spaces.1 == si)
            .cloned()
            .collect();
        let mouths = door_mouths(&room, &own_doors, p.door_width.1 + 2);
        let target = p.furniture_density * rng.random_range(0.5..=1.5) * room.area() as f64;
        let mut covered = 0usize;
        let mut pieces: Vec<Rect> = Vec::new();
        for _ in 0..FURNITURE_TRIES {
            if covered as f64 >= target {
                break;
            }
            let long = rng.random_range(lo..=hi);
            let short = rng.random_range(lo..=(lo + hi).div_ceil(2).min(long).max(lo));
            let Some(piece) = propose_piece(rng, &room, long, short, c) else {
                continue;
            };
            let blocked = mouths.iter().any(|m| m.intersects(&piece))
                || pieces.iter().any(|q| q.grown(c).intersects(&piece));
            if blocked {
                continue;
            }
            fill(map, &piece, Class::Occupied);
            if room_free_connected(map, &room) {
                covered += piece.area();
                pieces.push(piece);
            } else {
                fill(map, &piece, Class::Free);
            }
        }
        placed.extend(pieces);
    }
    placed
}

/// A candidate piece: flush against a random wall (70 %, long side along it, snapped into the
/// corner when it would leave a gap narrower than the clearance) or free-standing at least `c`
/// from every wall.
fn propose_piece(
    rng: &mut ChaCha8Rng,
    room: &Rect,
    long: usize,
    short: usize,
    c: usize,
) -> Option<Rect> {
    let (rw, rh) = (room.width(), room.height());
    // Position along a side of length `side` for a piece of length `len`, snapped to the ends
    // when the leftover gap would be too narrow to pass.
    let along = |rng: &mut ChaCha8Rng, side: usize, len: usize| -> Option<usize> {
        let slack = side.checked_sub(len + c)?;
        let mut off = rng.random_range(0..=slack + c);
        if off < c {
            off = 0;
        } else if side - len - off < c {
            off = side - len;
        }
        Some(off)
    };
    if rng.random_bool(0.7) {
        let wall = rng.random_range(0..4u8);
        let horizontal = wall % 2 == 1; // top/bottom walls run along x
        let (pw, ph) = if horizontal {
            (long, short)
        } else {
            (short, long)
        };
        if pw + c > rw || ph + c > rh {
            return None;
        }
        let (x, y) = match wall {
            0 => (room.x0, room.y0 + along(rng, rh, ph)?),
            2 => (room.x1 - pw, room.y0 + along(rng, rh, ph)?),
            1 => (room.x0 + along(rng, rw, pw)?, room.y0),
            _ => (room.x0 + along(rng, rw, pw)?, room.y1 - ph),
        };
        Some(Rect {
            x0: x,
            y0: y,
            x1: x + pw,
            y1: y + ph,
        })
    } else {
        let (pw, ph) = if rng.random_bool(0.5) {
            (long, short)
        } else {
            (short, long)
        };
        let free_x = rw.checked_sub(pw + 2 * c)?;
        let free_y = rh.checked_sub(ph + 2 * c)?;
        let x = room.x0 + c + rng.random_range(0..=free_x);
        let y = room.y0 + c + rng.random_range(0..=free_y);
        Some(Rect {
            x0: x,
            y0: y,
            x1: x + pw,
            y1: y + ph,
        })
    }
}

/// Whether the free pixels of `room` form one 4-connected component.
fn room_free_connected(map: &ClassMap, room: &Rect) -> bool {
    let (w, h) = (room.width(), room.height());
    let free = |x: usize, y: usize| map.get(room.x0 + x, room.y0 + y) == Class::Free;
    let total = (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .filter(|&(x, y)| free(x, y))
        .count();
    let Some(start) = (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .find(|&(x, y)| free(x, y))
    else {
        return false;
    };
    let mut seen = vec![false; w * h];
    let mut stack = vec![start];
    seen[start.1 * w + start.0] = true;
    let mut reached = 0;
    while let Some((x, y)) = stack.pop() {
        reached += 1;
        let mut visit = |nx: usize, ny: usize| {
            if !seen[ny * w + nx] && free(nx, ny) {
                seen[ny * w + nx] = true;
                stack.push((nx, ny));
            }
        };
        if x > 0 {
            visit(x - 1, y);
        }
        if x + 1 < w {
            visit(x + 1, y);
        }
        if y > 0 {
            visit(x, y - 1);
        }
        if y + 1 < h {
            visit(x, y + 1);
        }
    }
    reached == total
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 4-connected components of the pixels of class `c`: (component id per pixel, count).
    fn components(map: &ClassMap, c: Class) -> (Vec<Option<usize>>, usize) {
        let (w, h) = (map.width, map.height);
        let mut label = vec![None; w * h];
        let mut n = 0;
        for start in 0..w * h {
            if map.data[start] != c || label[start].is_some() {
                continue;
            }
            let mut stack = vec![start];
            label[start] = Some(n);
            while let Some(i) = stack.pop() {
                let (x, y) = (i % w, i / w);
                let mut next = Vec::with_capacity(4);
                if x > 0 {
                    next.push(i - 1);
                }
                if x + 1 < w {
                    next.push(i + 1);
                }
                if y > 0 {
                    next.push(i - w);
                }
                if y + 1 < h {
                    next.push(i + w);
                }
                for j in next {
                    if map.data[j] == c && label[j].is_none() {
                        label[j] = Some(n);
                        stack.push(j);
                    }
                }
            }
            n += 1;
        }
        (label, n)
    }

    fn plan(seed: u64) -> FloorPlan {
        generate_plan(&GeneratorParams::default(), seed).unwrap()
    }

    #[test]
    fn same_seed_same_map_and_different_seeds_differ() {
        let p = GeneratorParams::default();
        assert_eq!(generate(&p, 42).unwrap(), generate(&p, 42).unwrap());
        assert_eq!(plan(7), plan(7));
        let maps: Vec<ClassMap> = (0..12).map(|s| generate(&p, s).unwrap()).collect();
        for i in 0..maps.len() {
            for j in i + 1..maps.len() {
                assert_ne!(maps[i], maps[j], "seeds {i} and {j} gave the same map");
            }
        }
        let m = &maps[0];
        assert_eq!((m.width, m.height, m.data.len()), (224, 224, 224 * 224));
    }

    #[test]
    fn all_free_space_is_one_component() {
        for seed in 0..150 {
            let p = plan(seed);
            let (_, n) = components(&p.map, Class::Free);
            assert_eq!(n, 1, "seed {seed}: free space has {n} components");
        }
    }

    #[test]
    fn walls_close_the_building_free_never_touches_outside() {
        for seed in 0..100 {
            let m = plan(seed).map;
            for y in 0..m.height {
                for x in 0..m.width {
                    if m.get(x, y) != Class::Free {
                        continue;
                    }
                    assert!(x > 0 && y > 0 && x + 1 < m.width && y + 1 < m.height);
                    for (dx, dy) in [
                        (-1i64, -1i64),
                        (0, -1),
                        (1, -1),
                        (-1, 0),
                        (1, 0),
                        (-1, 1),
                        (0, 1),
                        (1, 1),
                    ] {
                        let (nx, ny) = ((x as i64 + dx) as usize, (y as i64 + dy) as usize);
                        assert_ne!(
                            m.get(nx, ny),
                            Class::Outside,
                            "seed {seed}: free ({x},{y}) touches outside at ({nx},{ny})"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn class_fractions_are_plausible_for_indoor_maps() {
        let mut mean = [0.0f64; 3];
        let seeds = 80;
        for seed in 0..seeds {
            let n = plan(seed).map.counts();
            let f: Vec<f64> = n.iter().map(|&c| c as f64 / (224.0 * 224.0)).collect();
            // Margins >= 4 px per side leave at least 1 - (216/224)^2 = 7 % outside.
            assert!(f[2] >= 0.07, "seed {seed}: outside {:.3}", f[2]);
            // Walls 2-3 px around >= 20 px rooms plus ~7 % furniture cannot exceed ~40 %.
            assert!(
                (0.04..0.40).contains(&f[1]),
                "seed {seed}: occupied {:.3}",
                f[1]
            );
            // A footprint keeps >= half the bbox, the bbox >= (224-56)^2 / 224^2 = 56 % of the map.
            assert!(f[0] >= 0.15, "seed {seed}: free {:.3}", f[0]);
            for c in 0..3 {
                mean[c] += f[c] / seeds as f64;
            }
        }
        // Free dominates, as in every real plan in shared/data.
        assert!(
            mean[0] > mean[1] && mean[0] > mean[2],
            "mean fractions {mean:?}"
        );
    }

    #[test]
    fn doors_are_gaps_in_walls_between_their_two_spaces() {
        let params = GeneratorParams::default();
        for seed in 0..40 {
            let p = plan(seed);
            assert!(
                p.doors.len() + 1 >= p.spaces.len(),
                "seed {seed}: too few doors"
            );
            for d in &p.doors {
                let g = d.gap;
                let vertical = p.spaces[d.spaces.0].interior.x1 == g.x0
                    || p.spaces[d.spaces.1].interior.x1 == g.x0;
                let (thick, width) = if vertical {
                    (g.width(), g.height())
                } else {
                    (g.height(), g.width())
                };
                assert!(
                    (params.wall_thickness.0..=params.wall_thickness.1).contains(&thick),
                    "seed {seed}: wall {thick} px"
                );
                assert!(
                    (params.door_width.0..=params.door_width.1).contains(&width),
                    "seed {seed}: door {width} px"
                );
                for y in g.y0..g.y1 {
                    for x in g.x0..g.x1 {
                        assert_eq!(p.map.get(x, y), Class::Free);
                    }
                }
                // The wall continues on both sides of the gap.
                let flanks = if vertical {
                    [(g.x0, g.y0 - 1), (g.x0, g.y1)]
                } else {
                    [(g.x0 - 1, g.y0), (g.x1, g.y0)]
                };
                for (x, y) in flanks {
                    assert_eq!(p.map.get(x, y), Class::Occupied, "seed {seed}: door flank");
                }
                // The pixels just past each end of the gap are free interior of the two spaces.
                let ends = if vertical {
                    [(g.x0 - 1, g.y0), (g.x1, g.y0)]
                } else {
                    [(g.x0, g.y0 - 1), (g.x0, g.y1)]
                };
                let (a, b) = (
                    &p.spaces[d.spaces.0].interior,
                    &p.spaces[d.spaces.1].interior,
                );
                for (x, y) in ends {
                    assert_eq!(p.map.get(x, y), Class::Free);
                    assert!(a.contains(x, y) || b.contains(x, y));
                }
            }
        }
    }

    #[test]
    fn furniture_stays_inside_rooms_and_off_door_mouths() {
        let mut pieces = 0;
        for seed in 0..40 {
            let p = plan(seed);
            pieces += p.furniture.len();
            for f in &p.furniture {
                let room = p
                    .spaces
                    .iter()
                    .find(|s| s.interior.contains(f.x0, f.y0))
                    .expect("furniture outside every space");
                assert_eq!(room.kind, SpaceKind::Room);
                assert!(f.x1 <= room.interior.x1 && f.y1 <= room.interior.y1);
                for d in &p.doors {
                    assert!(
                        !f.grown(1).intersects(&d.gap),
                        "seed {seed}: furniture at a door"
                    );
                }
            }
        }
        assert!(
            pieces > 40 * 3,
            "only {pieces} furniture pieces in 40 plans"
        );

        let bare = GeneratorParams {
            furniture_density: 0.0,
            ..GeneratorParams::default()
        };
        let p = generate_plan(&bare, 3).unwrap();
        assert!(p.furniture.is_empty());
        for s in &p.spaces {
            let r = s.interior;
            for y in r.y0..r.y1 {
                for x in r.x0..r.x1 {
                    assert_eq!(p.map.get(x, y), Class::Free);
                }
            }
        }
    }

    #[test]
    fn rectangular_footprint_when_shapes_and_courtyards_are_off() {
        let p = GeneratorParams {
            shape_prob: 0.0,
            courtyard_prob: 0.0,
            ..GeneratorParams::default()
        };
        for seed in 0..20 {
            let m = generate(&p, seed).unwrap();
            let inside: Vec<(usize, usize)> = (0..224 * 224)
                .map(|i| (i % 224, i / 224))
                .filter(|&(x, y)| m.get(x, y) != Class::Outside)
                .collect();
            let x0 = inside.iter().map(|p| p.0).min().unwrap();
            let x1 = inside.iter().map(|p| p.0).max().unwrap();
            let y0 = inside.iter().map(|p| p.1).min().unwrap();
            let y1 = inside.iter().map(|p| p.1).max().unwrap();
            assert_eq!(inside.len(), (x1 - x0 + 1) * (y1 - y0 + 1), "seed {seed}");
        }
    }

    #[test]
    fn shapes_and_courtyards_appear_when_asked() {
        let p = GeneratorParams {
            shape_prob: 1.0,
            courtyard_prob: 1.0,
            ..GeneratorParams::default()
        };
        let (mut notched, mut courtyards) = (0, 0);
        for seed in 0..30 {
            let m = generate(&p, seed).unwrap();
            let inside = m.data.iter().filter(|&&c| c != Class::Outside).count();
            let (x0, x1, y0, y1) = (0..224 * 224)
                .filter(|&i| m.data[i] != Class::Outside)
                .fold((224, 0, 224, 0), |(a, b, c, d), i| {
                    (
                        a.min(i % 224),
                        b.max(i % 224),
                        c.min(i / 224),
                        d.max(i / 224),
                    )
                });
            if inside < (x1 - x0 + 1) * (y1 - y0 + 1) {
                notched += 1;
            }
            // A courtyard is outside space not connected to the map border.
            let (label, n) = components(&m, Class::Outside);
            let border: std::collections::BTreeSet<usize> = (0..224)
                .flat_map(|k| [k, 223 * 224 + k, k * 224, k * 224 + 223])
                .filter_map(|i| label[i])
                .collect();
            if n > border.len() {
                courtyards += 1;
            }
        }
        assert!(
            notched >= 20,
            "only {notched}/30 footprints were non-rectangular"
        );
        assert!(
            courtyards >= 5,
            "only {courtyards}/30 plans had a courtyard"
        );
    }

    #[test]
    fn corridors_are_long_and_rooms_respect_sizes() {
        let params = GeneratorParams::default();
        let mut corridors = 0;
        for seed in 0..40 {
            for s in &plan(seed).spaces {
                let (w, h) = (s.interior.width(), s.interior.height());
                match s.kind {
                    SpaceKind::Corridor => {
                        corridors += 1;
                        let (short, long) = (w.min(h), w.max(h));
                        assert!(
                            (params.corridor_width.0..=params.corridor_width.1).contains(&short)
                        );
                        assert!(long >= 2 * params.min_room_size, "corridor {w}x{h}");
                    }
                    SpaceKind::Room => {
                        assert!(w >= params.min_room_size && h >= params.min_room_size);
                        assert!(w <= params.max_room_size && h <= params.max_room_size);
                    }
                }
            }
        }
        assert!(corridors >= 20, "only {corridors} corridors in 40 plans");
    }

    #[test]
    fn invalid_parameters_are_errors_not_panics() {
        let d = GeneratorParams::default();
        let cases = [
            GeneratorParams {
                wall_thickness: (3, 2),
                ..d.clone()
            },
            GeneratorParams {
                wall_thickness: (0, 2),
                ..d.clone()
            },
            GeneratorParams {
                stop_prob: 1.5,
                ..d.clone()
            },
            GeneratorParams {
                furniture_density: f64::NAN,
                ..d.clone()
            },
            GeneratorParams {
                size: 16,
                ..d.clone()
            },
            GeneratorParams {
                size: 1 << 20,
                ..d.clone()
            },
            GeneratorParams {
                min_room_size: 8,
                ..d.clone()
            },
            GeneratorParams {
                max_room_size: 30,
                ..d.clone()
            },
            GeneratorParams {
                outside_margin: (0, 100),
                ..d.clone()
            },
        ];
        for (k, p) in cases.iter().enumerate() {
            assert!(p.validate().is_err(), "case {k} accepted");
            assert!(generate(p, 1).is_err(), "case {k} generated");
        }
        assert_eq!(d.validate(), Ok(()));
        // A small but valid map still works.
        let small = GeneratorParams {
            size: 64,
            outside_margin: (2, 4),
            ..d
        };
        let m = generate(&small, 5).unwrap();
        assert_eq!(m.data.len(), 64 * 64);
        assert_eq!(components(&m, Class::Free).1, 1);
    }
}
