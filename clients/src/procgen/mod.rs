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

use bsp::{adjacencies, connected, shape_footprint, subdivide, Adjacency};
use doors::place_doors;
use furniture::furnish;

mod bsp;
mod doors;
mod furniture;
#[cfg(test)]
mod tests;

/// Wall left on each side of a door, so a door never merges into a wall junction.
const DOOR_MARGIN: usize = 2;
/// Largest map side accepted; bounds the allocation a caller can request.
const MAX_MAP_SIZE: usize = 4096;
/// Whole-plan retries when the room graph cannot be connected by doors; each retry draws new
/// random numbers from the same seeded stream, so the result stays deterministic.
const MAX_ATTEMPTS: usize = 64;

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

pub(super) fn draw(rng: &mut ChaCha8Rng, (lo, hi): (usize, usize)) -> usize {
    rng.random_range(lo..=hi.max(lo))
}

/// An integer in `lo..=hi` biased towards the middle (mean of two uniforms), so splits rarely
/// make one sliver room and one huge one.
pub(super) fn middling(rng: &mut ChaCha8Rng, lo: usize, hi: usize) -> usize {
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

pub(super) fn fill(map: &mut ClassMap, r: &Rect, c: Class) {
    for y in r.y0..r.y1.min(map.height) {
        for x in r.x0..r.x1.min(map.width) {
            map.set(x, y, c);
        }
    }
}
