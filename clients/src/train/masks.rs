//! Which patches a sample shows the encoder. Training mixes the three ways a robot's map is
//! partial — patches missing at random (MAE's own objective), a border ring beyond the sensor's
//! field of view (the paper's FoV expansion), and the trail of sensor footprints an exploring
//! robot leaves — so the model is trained on the masks it is graded and used on. The evaluator
//! draws its masks from the same functions, with fixed seeds.

use std::collections::BTreeSet;

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::error::{Result, TrainError};
use mapmae::grid::PatchGrid;

/// How exploring robots uncover a map: each robot walks the patch lattice and sees the 3x3
/// (by default) patch block around itself at every step, until the union covers the drawn
/// share of the map.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FootprintWalk {
    /// Robots exploring at once, drawn uniformly from `1..=max_robots`.
    pub max_robots: usize,
    /// Side of the square sensor footprint, in patches (odd, so the robot is at its centre).
    pub footprint_patches: usize,
    /// Share of patches visible when the walk stops, drawn uniformly from this range.
    pub min_visible: f64,
    pub max_visible: f64,
    /// Probability that a robot changes heading at a step; low values give corridors of
    /// footprints, high values blobs.
    pub turn_probability: f64,
}

impl Default for FootprintWalk {
    fn default() -> Self {
        FootprintWalk {
            max_robots: 3,
            footprint_patches: 3,
            min_visible: 0.15,
            max_visible: 0.5,
            turn_probability: 0.3,
        }
    }
}

/// One masking rule.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum MaskScheme {
    /// `floor(L * (1 - ratio))` patches kept, uniformly at random (He et al.'s masking).
    Random { ratio: f64 },
    /// The `rings` outermost patch rings hidden: 1, 2, 3 rings on 14x14 are the paper's 1.17x,
    /// 1.40x and 1.75x field-of-view expansions.
    FovRings { rings: usize },
    /// Union of robot sensor footprints along random walks.
    Footprints(FootprintWalk),
}

impl MaskScheme {
    /// Short stable name for tables and CSV files.
    pub fn name(&self) -> String {
        match self {
            MaskScheme::Random { ratio } => format!("random_{:.0}", ratio * 100.0),
            MaskScheme::FovRings { rings } => format!("fov_rings_{rings}"),
            MaskScheme::Footprints(_) => "footprints".to_string(),
        }
    }

    /// The sorted visible patch indices of one sample.
    pub fn visible<R: Rng>(&self, grid: &PatchGrid, rng: &mut R) -> Result<Vec<usize>> {
        let l = grid.len();
        if l == 0 {
            return Err(TrainError::Invalid("the patch grid is empty".into()));
        }
        match *self {
            MaskScheme::Random { ratio } => {
                if !(0.0..=1.0).contains(&ratio) {
                    return Err(TrainError::Invalid(format!(
                        "mask ratio {ratio} is not in [0, 1]"
                    )));
                }
                let keep = (l as f64 * (1.0 - ratio)).floor() as usize;
                let mut v = rand::seq::index::sample(rng, l, keep).into_vec();
                v.sort_unstable();
                Ok(v)
            }
            MaskScheme::FovRings { rings } => Ok(grid.fov_visible(rings).into_iter().collect()),
            MaskScheme::Footprints(walk) => footprint_union(grid, &walk, rng),
        }
    }
}

/// The visible set left by a few robots walking the lattice of patch centres.
fn footprint_union<R: Rng>(
    grid: &PatchGrid,
    walk: &FootprintWalk,
    rng: &mut R,
) -> Result<Vec<usize>> {
    if walk.max_robots == 0 || walk.footprint_patches.is_multiple_of(2) {
        return Err(TrainError::Invalid(
            "footprint walks need at least one robot and an odd footprint side".into(),
        ));
    }
    let ok = |v: f64| (0.0..=1.0).contains(&v);
    let valid = ok(walk.min_visible)
        && ok(walk.max_visible)
        && walk.min_visible <= walk.max_visible
        && ok(walk.turn_probability);
    if !valid {
        return Err(TrainError::Invalid(
            "footprint visible shares and turn probability must lie in [0, 1], min <= max".into(),
        ));
    }
    let l = grid.len();
    let share = rng.random_range(walk.min_visible..=walk.max_visible);
    let target = ((share * l as f64).round() as usize).clamp(1, l);
    let robots = rng.random_range(1..=walk.max_robots);
    const DIRS: [(i64, i64); 8] = [
        (0, 1),
        (1, 1),
        (1, 0),
        (1, -1),
        (0, -1),
        (-1, -1),
        (-1, 0),
        (-1, 1),
    ];
    let (rows, cols) = (grid.rows as i64, grid.cols as i64);
    let mut pos: Vec<(i64, i64, usize)> = (0..robots)
        .map(|_| {
            (
                rng.random_range(0..rows),
                rng.random_range(0..cols),
                rng.random_range(0..DIRS.len()),
            )
        })
        .collect();
    let size_px = walk.footprint_patches * grid.patch;
    let mut seen = BTreeSet::new();
    // Each round adds at most one footprint per robot; the cap only matters for a walk that
    // cannot reach its target (it always can: robots bounce off borders and turn at random).
    for _ in 0..(8 * l) {
        for (r, c, h) in pos.iter_mut() {
            let (x, y) = (
                *c as usize * grid.patch + grid.patch / 2,
                *r as usize * grid.patch + grid.patch / 2,
            );
            seen.extend(grid.footprint(x, y, size_px));
            if seen.len() >= target {
                break;
            }
            if rng.random_bool(walk.turn_probability) {
                // Turn by 45 or 90 degrees either way.
                let turn = [1usize, 2, 6, 7][rng.random_range(0..4)];
                *h = (*h + turn) % DIRS.len();
            }
            let (mut dr, mut dc) = DIRS[*h];
            if !(0..rows).contains(&(*r + dr)) {
                dr = -dr;
            }
            if !(0..cols).contains(&(*c + dc)) {
                dc = -dc;
            }
            *h = DIRS.iter().position(|&d| d == (dr, dc)).unwrap_or(*h);
            *r = (*r + dr).clamp(0, rows - 1);
            *c = (*c + dc).clamp(0, cols - 1);
        }
        if seen.len() >= target {
            break;
        }
    }
    Ok(seen.into_iter().collect())
}

/// The training mix: relative weights of the three kinds of mask. FoV rings are drawn uniformly
/// from `1..=max_rings` (clipped so the centre block keeps at least one patch).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MaskMix {
    pub random_weight: f64,
    pub random_ratio: f64,
    pub fov_weight: f64,
    pub max_rings: usize,
    pub footprint_weight: f64,
    pub footprints: FootprintWalk,
}

impl Default for MaskMix {
    fn default() -> Self {
        MaskMix {
            random_weight: 1.0,
            random_ratio: 0.75,
            fov_weight: 1.0,
            max_rings: 3,
            footprint_weight: 1.0,
            footprints: FootprintWalk::default(),
        }
    }
}

impl MaskMix {
    pub fn validate(&self) -> Result<()> {
        let w = [self.random_weight, self.fov_weight, self.footprint_weight];
        if w.iter().any(|v| !v.is_finite() || *v < 0.0) || w.iter().sum::<f64>() <= 0.0 {
            return Err(TrainError::Invalid(
                "mask weights must be non-negative with a positive sum".into(),
            ));
        }
        if !(0.0..1.0).contains(&self.random_ratio) || self.random_ratio == 0.0 {
            return Err(TrainError::Invalid(format!(
                "random mask ratio {} must be in (0, 1)",
                self.random_ratio
            )));
        }
        if self.fov_weight > 0.0 && self.max_rings == 0 {
            return Err(TrainError::Invalid("max_rings must be at least 1".into()));
        }
        Ok(())
    }

    /// Draws a scheme for one sample.
    pub fn draw<R: Rng>(&self, grid: &PatchGrid, rng: &mut R) -> MaskScheme {
        let total = self.random_weight + self.fov_weight + self.footprint_weight;
        let u = rng.random_range(0.0..total);
        if u < self.random_weight {
            MaskScheme::Random {
                ratio: self.random_ratio,
            }
        } else if u < self.random_weight + self.fov_weight {
            let most = (grid.rows.min(grid.cols).saturating_sub(1) / 2).max(1);
            let rings = rng.random_range(1..=self.max_rings.clamp(1, most));
            MaskScheme::FovRings { rings }
        } else {
            MaskScheme::Footprints(self.footprints)
        }
    }

    /// A sample's visible set, redrawn (up to a few times) when it would hide nothing: the
    /// MAE loss is defined on masked patches only.
    pub fn draw_visible<R: Rng>(&self, grid: &PatchGrid, rng: &mut R) -> Result<Vec<usize>> {
        for _ in 0..16 {
            let v = self.draw(grid, rng).visible(grid, rng)?;
            if v.len() < grid.len() {
                return Ok(v);
            }
        }
        MaskScheme::Random {
            ratio: self.random_ratio,
        }
        .visible(grid, rng)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn random_mask_keeps_a_quarter_and_is_seeded() {
        let g = PatchGrid::default();
        let s = MaskScheme::Random { ratio: 0.75 };
        let a = s.visible(&g, &mut ChaCha8Rng::seed_from_u64(3)).unwrap();
        let b = s.visible(&g, &mut ChaCha8Rng::seed_from_u64(3)).unwrap();
        let c = s.visible(&g, &mut ChaCha8Rng::seed_from_u64(4)).unwrap();
        assert_eq!(a.len(), 49);
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert!(a.windows(2).all(|w| w[0] < w[1]) && a[48] < 196);
        assert!(MaskScheme::Random { ratio: 1.5 }
            .visible(&g, &mut ChaCha8Rng::seed_from_u64(0))
            .is_err());
    }

    #[test]
    fn fov_rings_match_the_grid_helper() {
        let g = PatchGrid::default();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        for rings in 1..=3 {
            let v = MaskScheme::FovRings { rings }
                .visible(&g, &mut rng)
                .unwrap();
            assert_eq!(v.len(), (14 - 2 * rings) * (14 - 2 * rings));
            assert_eq!(v, g.fov_visible(rings).into_iter().collect::<Vec<_>>());
        }
    }

    #[test]
    fn footprint_walks_are_unions_of_3x3_blocks_within_the_share() {
        let g = PatchGrid::default();
        let walk = FootprintWalk::default();
        for seed in 0..30 {
            let v = MaskScheme::Footprints(walk)
                .visible(&g, &mut ChaCha8Rng::seed_from_u64(seed))
                .unwrap();
            // The last footprint may overshoot the target by at most 9 patches.
            assert!(
                v.len() as f64 >= 0.15 * 196.0 - 0.5,
                "seed {seed}: {}",
                v.len()
            );
            assert!(
                v.len() as f64 <= 0.5 * 196.0 + 9.5,
                "seed {seed}: {}",
                v.len()
            );
            // Every visible patch lies in some fully visible 3x3 block (clipped at the border).
            let set: BTreeSet<usize> = v.iter().copied().collect();
            for &p in &v {
                let (r, c) = g.row_col(p);
                let covered = (r.saturating_sub(1)..=(r + 1).min(13)).any(|cr| {
                    (c.saturating_sub(1)..=(c + 1).min(13)).any(|cc| {
                        g.rect(cr.saturating_sub(1), cc.saturating_sub(1), cr + 2, cc + 2)
                            .iter()
                            .all(|q| set.contains(q))
                    })
                });
                assert!(
                    covered,
                    "seed {seed}: patch {p} is not inside a seen footprint"
                );
            }
        }
    }

    #[test]
    fn mix_draws_every_kind_and_always_hides_something() {
        let g = PatchGrid {
            cols: 4,
            rows: 4,
            patch: 8,
        };
        let mix = MaskMix::default();
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut kinds = [0usize; 3];
        for _ in 0..300 {
            match mix.draw(&g, &mut rng) {
                MaskScheme::Random { .. } => kinds[0] += 1,
                MaskScheme::FovRings { rings } => {
                    assert_eq!(rings, 1, "a 4x4 grid only has room for one ring");
                    kinds[1] += 1
                }
                MaskScheme::Footprints(_) => kinds[2] += 1,
            }
            let v = mix.draw_visible(&g, &mut rng).unwrap();
            assert!(v.len() < 16);
        }
        assert!(kinds.iter().all(|&k| k > 60), "{kinds:?}");
    }
}
