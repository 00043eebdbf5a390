//! Lawnmower (boustrophedon) coverage: the explorable area is cut into `n` contiguous vertical
//! strips of similar explorable-cell counts, one per robot, and each strip is swept lane by lane
//! in a serpentine, with lanes and waypoints `spacing` pixels apart (the sensor footprint, so
//! consecutive footprints tile the strip).
//!
//! Strips are whole columns: strip `i` owns columns `x0..x1`, the strips are ordered left to right,
//! they touch, and together they cover the map width, so every cell lies in exactly one strip.
//! Split points are chosen greedily: boundary `i` is the column whose prefix count is nearest
//! `i * total / n`, with each strip at least one column wide. Each strip's count is thus within
//! one column's count of `total / n`.

use super::cell::{check_len, Cell};
use super::error::PlanError;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Strip {
    pub x0: usize,
    pub x1: usize,
    /// Explorable cells in the strip.
    pub cells: usize,
}

impl Strip {
    pub fn contains(&self, c: Cell) -> bool {
        (self.x0..self.x1).contains(&c.x)
    }
}

/// Splits the columns of a `width x height` mask (`true` = explorable) into `n` strips.
pub fn split_strips(
    explorable: &[bool],
    width: usize,
    height: usize,
    n: usize,
) -> Result<Vec<Strip>, PlanError> {
    check_len("explorable mask", explorable.len(), width * height)?;
    if n == 0 || n > width {
        return Err(PlanError::invalid(format!(
            "lawnmower needs 1..={width} strips (one column each at least), got {n}"
        )));
    }
    let mut prefix = vec![0usize; width + 1];
    for x in 0..width {
        let col = (0..height).filter(|&y| explorable[y * width + x]).count();
        prefix[x + 1] = prefix[x] + col;
    }
    let total = prefix[width] as f64;
    let mut bounds = vec![0usize];
    for i in 1..n {
        let target = total * i as f64 / n as f64;
        let lo = bounds[i - 1] + 1;
        let hi = width - (n - i);
        let mut best = lo;
        for b in lo..=hi {
            if (prefix[b] as f64 - target).abs() < (prefix[best] as f64 - target).abs() {
                best = b;
            }
        }
        bounds.push(best);
    }
    bounds.push(width);
    Ok(bounds
        .windows(2)
        .map(|b| Strip {
            x0: b[0],
            x1: b[1],
            cells: prefix[b[1]] - prefix[b[0]],
        })
        .collect())
}

/// Half-open `[start, end)` spans of at most `spacing` covering `start..end`.
fn tiles(start: usize, end: usize, spacing: usize) -> Vec<(usize, usize)> {
    let mut v = vec![];
    let mut a = start;
    while a < end {
        let b = (a + spacing).min(end);
        v.push((a, b));
        a = b;
    }
    v
}

/// One tile of a strip's sweep: its waypoint (the tile centre) and its pixel rectangle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SweepTile {
    pub waypoint: Cell,
    pub x0: usize,
    pub y0: usize,
    pub x1: usize,
    pub y1: usize,
}

/// The strip's tiles in sweep order: lane 0 top to bottom, lane 1 bottom to top, and so on.
pub fn sweep(strip: &Strip, height: usize, spacing: usize) -> Result<Vec<SweepTile>, PlanError> {
    if spacing == 0 {
        return Err(PlanError::invalid("sweep spacing must be at least 1 pixel"));
    }
    let rows = tiles(0, height, spacing);
    let mut out = vec![];
    for (lane, &(x0, x1)) in tiles(strip.x0, strip.x1, spacing).iter().enumerate() {
        let order: Vec<&(usize, usize)> = if lane % 2 == 0 {
            rows.iter().collect()
        } else {
            rows.iter().rev().collect()
        };
        for &&(y0, y1) in &order {
            out.push(SweepTile {
                waypoint: Cell::new((x0 + x1 - 1) / 2, (y0 + y1 - 1) / 2),
                x0,
                y0,
                x1,
                y1,
            });
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn strips_partition_the_cells_exactly_once() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for _ in 0..50 {
            let (w, h) = (rng.random_range(1..60), rng.random_range(1..40));
            let p = rng.random_range(0.1..1.0);
            let mask: Vec<bool> = (0..w * h).map(|_| rng.random_bool(p)).collect();
            let n = rng.random_range(1..=w.min(8));
            let strips = split_strips(&mask, w, h, n).unwrap();
            assert_eq!(strips.len(), n);
            assert_eq!(strips[0].x0, 0);
            assert_eq!(strips[n - 1].x1, w);
            for s in strips.windows(2) {
                assert_eq!(s[0].x1, s[1].x0, "strips must touch");
            }
            let mut owner = vec![0usize; w * h];
            for s in &strips {
                assert!(s.x1 > s.x0);
                let mut count = 0;
                for y in 0..h {
                    for x in 0..w {
                        if s.contains(Cell::new(x, y)) {
                            owner[y * w + x] += 1;
                            count += mask[y * w + x] as usize;
                        }
                    }
                }
                assert_eq!(count, s.cells);
            }
            assert!(
                owner.iter().all(|&o| o == 1),
                "a cell is in zero or two strips"
            );
            let total: usize = mask.iter().filter(|&&b| b).count();
            assert_eq!(strips.iter().map(|s| s.cells).sum::<usize>(), total);
        }
    }

    #[test]
    fn strips_balance_counts_not_widths() {
        // Left half dense, right half one row: strips must be narrow on the left.
        let (w, h) = (40, 20);
        let mask: Vec<bool> = (0..w * h).map(|i| i % w < 20 || i / w == 0).collect();
        let strips = split_strips(&mask, w, h, 2).unwrap();
        let total = 20 * 20 + 20;
        for s in &strips {
            assert!(
                (s.cells as i64 - total as i64 / 2).abs() <= h as i64,
                "{strips:?}"
            );
        }
        assert!(strips[0].x1 - strips[0].x0 < strips[1].x1 - strips[1].x0);
    }

    #[test]
    fn sweep_is_a_serpentine_that_tiles_the_strip() {
        let s = Strip {
            x0: 10,
            x1: 110,
            cells: 0,
        };
        let t = sweep(&s, 100, 48).unwrap();
        // 3 lanes (48, 48, 4 wide) by 3 rows (48, 48, 4 high).
        assert_eq!(t.len(), 9);
        assert_eq!(t[0].waypoint, Cell::new(33, 23));
        assert_eq!(t[2].waypoint.y, 97);
        assert_eq!(t[3].waypoint.y, 97, "lane 1 starts at the bottom");
        assert_eq!(t[5].waypoint.y, 23);
        assert_eq!(t[6].waypoint.y, 23, "lane 2 starts at the top again");
        let mut hits = vec![0; 100 * 100];
        for tile in &t {
            assert!(tile.x1 - tile.x0 <= 48 && tile.y1 - tile.y0 <= 48);
            for y in tile.y0..tile.y1 {
                for x in tile.x0..tile.x1 {
                    hits[y * 100 + (x - 10)] += 1;
                }
            }
        }
        assert!(hits.iter().all(|&h| h == 1));
        // Consecutive waypoints are neighbours on the sweep: at most one spacing apart.
        for w in t.windows(2) {
            assert!(w[0].waypoint.dist(w[1].waypoint) <= 48.0);
        }
    }

    #[test]
    fn rejects_impossible_splits() {
        let mask = vec![true; 12];
        assert!(split_strips(&mask, 4, 3, 0).is_err());
        assert!(split_strips(&mask, 4, 3, 5).is_err());
        assert!(split_strips(&mask, 4, 2, 2).is_err());
        assert!(sweep(
            &Strip {
                x0: 0,
                x1: 4,
                cells: 0
            },
            3,
            0
        )
        .is_err());
    }
}

/// Where aerial Lawnmower robots start: robot `i` at the first waypoint of strip `i` of a map
/// whose every cell is explorable (an aerial team flies over walls, so its strips split the whole
/// map), i.e. at the start of its scanline.
pub fn scanline_starts(
    width: usize,
    height: usize,
    robots: usize,
    spacing: usize,
) -> Result<Vec<Cell>, PlanError> {
    let open = vec![true; width * height];
    split_strips(&open, width, height, robots)?
        .iter()
        .map(|s| {
            sweep(s, height, spacing)?
                .first()
                .map(|t| t.waypoint)
                .ok_or_else(|| PlanError::invalid("an empty map has no scanline"))
        })
        .collect()
}

#[cfg(test)]
mod scanline_tests {
    use super::*;

    #[test]
    fn aerial_lawnmower_robots_start_at_the_top_of_their_strips() {
        let starts = scanline_starts(224, 224, 3, 48).unwrap();
        // Strips of 75, 74, 75 columns; the first lane of each is 48 px wide from its left edge.
        assert_eq!(
            starts,
            vec![Cell::new(23, 23), Cell::new(98, 23), Cell::new(172, 23)]
        );
        assert!(scanline_starts(224, 224, 0, 48).is_err());
        assert!(scanline_starts(224, 224, 3, 0).is_err());
    }
}
