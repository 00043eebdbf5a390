//! Step 5 of the generator: which shared walls get a door, and where along the wall.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::bsp::{find, Adjacency, Node};
use super::{draw, Door, GeneratorParams, Rect, SpaceKind, DOOR_MARGIN};

/// Chooses which walls get doors and where, returning the gaps in space indices.
pub(super) fn place_doors(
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
pub(super) fn door_mouths(room: &Rect, doors: &[Door], depth: usize) -> Vec<Rect> {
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
