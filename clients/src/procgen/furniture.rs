//! Step 6 of the generator: furniture that never blocks a door or cuts a room in two.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use mapmae::grid::{Class, ClassMap};

use super::doors::door_mouths;
use super::{fill, Door, GeneratorParams, Rect, Space, SpaceKind};

/// Placement tries per room for furniture.
const FURNITURE_TRIES: usize = 40;

/// Places furniture in every room (not corridors) and returns the pieces.
pub(super) fn furnish(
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
