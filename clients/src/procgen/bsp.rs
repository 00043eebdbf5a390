//! Steps 2 and 3 of the generator: the guillotine split of the building interior into rooms
//! and corridors, the walls the rooms share, and the footprint shaping that deletes subtrees
//! (notches, courtyards) only while the remaining rooms stay connected.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::{draw, middling, GeneratorParams, Rect, SpaceKind};

/// A region gets a corridor only if it holds at least this share of the building's interior:
/// corridors are a building-scale feature, not a room-scale one.
const CORRIDOR_MIN_SHARE: f64 = 0.25;
/// Share of the building interior that a footprint notch may take, and that must remain.
const NOTCH_SHARE: (f64, f64) = (0.05, 0.35);
const MIN_KEPT_SHARE: f64 = 0.5;
/// Share of the building interior a courtyard may take.
const COURTYARD_SHARE: (f64, f64) = (0.02, 0.14);

/// A BSP node: a region's interior and the thickness of the wall on each side
/// (left, top, right, bottom).
#[derive(Debug, Clone)]
pub(super) struct Node {
    pub(super) rect: Rect,
    pub(super) walls: [usize; 4],
    pub(super) children: Vec<usize>,
    pub(super) kind: SpaceKind,
    /// Direction (`true` = along x) of the corridor this region borders, inherited down the
    /// tree, so that a room band beside a corridor is never split by a parallel one — that
    /// would leave a band of sliver rooms between two corridors.
    pub(super) corridor_along_x: Option<bool>,
}

/// Two leaves sharing a wall: the wall strip between them over their common extent.
#[derive(Debug, Clone)]
pub(super) struct Adjacency {
    pub(super) a: usize,
    pub(super) b: usize,
    /// The wall pixels between the two interiors over the overlap of their extents.
    pub(super) strip: Rect,
    /// True when the wall is vertical (the leaves are left/right of each other).
    pub(super) vertical: bool,
}

impl Adjacency {
    /// Length of the shared wall along its run.
    pub(super) fn run(&self) -> usize {
        if self.vertical {
            self.strip.height()
        } else {
            self.strip.width()
        }
    }
}

/// Guillotine split of the building interior into rooms and corridors.
pub(super) fn subdivide(
    p: &GeneratorParams,
    rng: &mut ChaCha8Rng,
    root: Rect,
    outer: usize,
) -> Vec<Node> {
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
pub(super) fn adjacencies(nodes: &[Node], leaves: &[usize]) -> Vec<Adjacency> {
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

pub(super) fn find(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

/// Whether the kept leaves form one component over the given (door-capable) adjacencies.
pub(super) fn connected(kept: &[bool], edges: &[&Adjacency]) -> bool {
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
pub(super) fn shape_footprint(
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
