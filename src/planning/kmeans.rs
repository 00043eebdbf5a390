//! Seeded k-means over cell coordinates, the clustering step of the KMeans-U/R/U2 explorers.
//!
//! Seeding is k-means++ (first centre uniform, each next one drawn with probability proportional
//! to the squared distance to the nearest centre so far) from `ChaCha8Rng::seed_from_u64(seed)`;
//! Lloyd iterations follow until no centre moves more than `tol` pixels or `max_iter` runs out.
//! The only random draws are in the seeding, so one seed and one point list give one answer.
//!
//! [`kmeans_weighted`] gives each point a weight (KMeans-U2 weights unexplored cells by their
//! uncertainty): the seeding draws with probability proportional to weight times squared
//! distance and the centres are weighted means. With equal weights it is [`kmeans`].
//!
//! Fewer points than clusters is not an error: with `d` distinct points and `k > d`, the result
//! has `d` clusters, one per distinct point. An empty point list gives no clusters. A cluster that
//! empties during Lloyd iterations is re-seeded on the point farthest from its centre; one that is
//! empty at the end (its centre coincides with another's) is dropped, so every returned centre
//! owns at least one point.

use super::cell::{Cell, Point};
use super::error::PlanError;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Largest `k` accepted: far above any robot team, low enough to bound the work per step.
pub const MAX_CLUSTERS: usize = 256;
/// Largest `max_iter` accepted, for the same reason.
pub const MAX_ITERATIONS: usize = 1000;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct KMeansParams {
    pub k: usize,
    pub seed: u64,
    pub max_iter: usize,
    /// Convergence threshold on the largest centre move, in pixels.
    pub tol: f64,
}

impl Default for KMeansParams {
    fn default() -> Self {
        KMeansParams {
            k: 3,
            seed: 0,
            max_iter: 100,
            tol: 1e-3,
        }
    }
}

impl KMeansParams {
    pub fn validate(&self) -> Result<(), PlanError> {
        if self.k == 0 || self.k > MAX_CLUSTERS {
            return Err(PlanError::invalid(format!(
                "k must be in 1..={MAX_CLUSTERS}, got {}",
                self.k
            )));
        }
        if self.max_iter == 0 || self.max_iter > MAX_ITERATIONS {
            return Err(PlanError::invalid(format!(
                "max_iter must be in 1..={MAX_ITERATIONS}, got {}",
                self.max_iter
            )));
        }
        if !(self.tol.is_finite() && self.tol >= 0.0) {
            return Err(PlanError::invalid(format!(
                "k-means tolerance must be finite and >= 0, got {}",
                self.tol
            )));
        }
        Ok(())
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Clustering {
    pub centres: Vec<Point>,
    /// Cluster index of each input point, nearest centre (ties to the lower index).
    pub labels: Vec<usize>,
    pub iterations: usize,
    pub converged: bool,
}

impl Clustering {
    /// The member of each cluster nearest its centre: a centre is a mean and may fall in a wall,
    /// a member is a cell the caller chose to cluster. Distinct clusters give distinct cells.
    pub fn medoid_cells(&self, points: &[Cell]) -> Vec<Cell> {
        let mut best: Vec<Option<(f64, Cell)>> = vec![None; self.centres.len()];
        for (&p, &l) in points.iter().zip(&self.labels) {
            let Some(centre) = self.centres.get(l) else {
                continue;
            };
            let d = p.to_point().dist(*centre);
            let slot = &mut best[l];
            if slot.is_none_or(|(bd, bc)| d < bd || (d == bd && p < bc)) {
                *slot = Some((d, p));
            }
        }
        best.into_iter()
            .zip(&self.centres)
            .map(|(b, c)| {
                b.map_or(
                    Cell::new(c.x.round() as usize, c.y.round() as usize),
                    |(_, p)| p,
                )
            })
            .collect()
    }
}

fn d2(p: Point, c: Point) -> f64 {
    (p.x - c.x).powi(2) + (p.y - c.y).powi(2)
}

fn nearest(p: Point, centres: &[Point]) -> (usize, f64) {
    let mut best = (0, f64::INFINITY);
    for (j, &c) in centres.iter().enumerate() {
        let d = d2(p, c);
        if d < best.1 {
            best = (j, d);
        }
    }
    best
}

pub fn kmeans(points: &[Cell], params: &KMeansParams) -> Result<Clustering, PlanError> {
    cluster(points, None, params)
}

/// k-means with one weight per point; weights must be finite and non-negative, and a point of
/// weight 0 still belongs to its nearest cluster but pulls nothing.
pub fn kmeans_weighted(
    points: &[Cell],
    weights: &[f64],
    params: &KMeansParams,
) -> Result<Clustering, PlanError> {
    if weights.len() != points.len() {
        return Err(PlanError::invalid(format!(
            "{} weights for {} points",
            weights.len(),
            points.len()
        )));
    }
    if let Some(w) = weights.iter().find(|w| !(w.is_finite() && **w >= 0.0)) {
        return Err(PlanError::invalid(format!(
            "k-means weights must be finite and >= 0, got {w}"
        )));
    }
    cluster(points, Some(weights), params)
}

fn cluster(
    points: &[Cell],
    weights: Option<&[f64]>,
    params: &KMeansParams,
) -> Result<Clustering, PlanError> {
    params.validate()?;
    let weight = |i: usize| weights.map_or(1.0, |w| w[i]);
    if points.is_empty() {
        return Ok(Clustering {
            centres: vec![],
            labels: vec![],
            iterations: 0,
            converged: true,
        });
    }
    let pts: Vec<Point> = points.iter().map(|c| c.to_point()).collect();
    let mut distinct = points.to_vec();
    distinct.sort_unstable();
    distinct.dedup();
    let k = params.k.min(distinct.len());
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);

    // k-means++ seeding. While fewer than `distinct` centres exist some point has d > 0, so
    // the weighted draw always finds one.
    let mut centres = vec![pts[rng.random_range(0..pts.len())]];
    let mut dmin: Vec<f64> = pts.iter().map(|&p| d2(p, centres[0])).collect();
    while centres.len() < k {
        // Points of weight 0 are drawn as if their weight were tiny, so k distinct centres
        // exist whenever k distinct points do.
        let share = |i: usize, d: f64| d * weight(i).max(1e-12);
        let total: f64 = dmin.iter().enumerate().map(|(i, &d)| share(i, d)).sum();
        let r = rng.random::<f64>() * total;
        let mut acc = 0.0;
        let mut pick = None;
        for (i, &d) in dmin.iter().enumerate() {
            if d > 0.0 {
                acc += share(i, d);
                pick = Some(i);
                if acc > r {
                    break;
                }
            }
        }
        let Some(i) = pick else { break };
        let c = pts[i];
        centres.push(c);
        for (dm, &p) in dmin.iter_mut().zip(&pts) {
            *dm = dm.min(d2(p, c));
        }
    }

    let mut labels = vec![0usize; pts.len()];
    let mut iterations = 0;
    let mut converged = false;
    while iterations < params.max_iter {
        iterations += 1;
        for (l, &p) in labels.iter_mut().zip(&pts) {
            *l = nearest(p, &centres).0;
        }
        let mut sum = vec![(0.0f64, 0.0f64, 0.0f64); centres.len()];
        for (i, (&l, &p)) in labels.iter().zip(&pts).enumerate() {
            let w = weight(i);
            sum[l].0 += w * p.x;
            sum[l].1 += w * p.y;
            sum[l].2 += w;
        }
        let mut shift = 0.0f64;
        for j in 0..centres.len() {
            let new = if sum[j].2 > 0.0 {
                Point {
                    x: sum[j].0 / sum[j].2,
                    y: sum[j].1 / sum[j].2,
                }
            } else {
                // Re-seed an empty cluster on the worst-served point (lowest index on ties).
                let mut far = (0, -1.0);
                for (i, (&p, &l)) in pts.iter().zip(&labels).enumerate() {
                    let d = d2(p, centres[l]);
                    if d > far.1 {
                        far = (i, d);
                    }
                }
                labels[far.0] = j;
                pts[far.0]
            };
            shift = shift.max(new.dist(centres[j]));
            centres[j] = new;
        }
        if shift <= params.tol {
            converged = true;
            break;
        }
    }
    for (l, &p) in labels.iter_mut().zip(&pts) {
        *l = nearest(p, &centres).0;
    }
    // Two disjoint clusters can share a mean; the second then has no members. Drop such
    // clusters so every centre owns at least one point and medoids are distinct.
    let mut used = vec![false; centres.len()];
    for &l in &labels {
        used[l] = true;
    }
    if used.iter().any(|u| !u) {
        let mut remap = vec![0usize; centres.len()];
        let mut kept = vec![];
        for (j, &c) in centres.iter().enumerate() {
            if used[j] {
                remap[j] = kept.len();
                kept.push(c);
            }
        }
        centres = kept;
        for l in labels.iter_mut() {
            *l = remap[*l];
        }
    }
    Ok(Clustering {
        centres,
        labels,
        iterations,
        converged,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn blobs(seed: u64) -> (Vec<Cell>, Vec<Point>) {
        let truth = vec![
            Point { x: 20.0, y: 20.0 },
            Point { x: 150.0, y: 40.0 },
            Point { x: 80.0, y: 180.0 },
        ];
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut pts = vec![];
        for c in &truth {
            for _ in 0..200 {
                let x = c.x + rng.random_range(-10.0..10.0);
                let y = c.y + rng.random_range(-10.0..10.0);
                pts.push(Cell::new(x as usize, y as usize));
            }
        }
        (pts, truth)
    }

    #[test]
    fn weights_pull_the_centres_and_equal_weights_change_nothing() {
        let (pts, _) = blobs(4);
        let p = KMeansParams {
            k: 3,
            seed: 2,
            ..Default::default()
        };
        let ones = vec![1.0; pts.len()];
        assert_eq!(
            kmeans_weighted(&pts, &ones, &p).unwrap(),
            kmeans(&pts, &p).unwrap()
        );
        // One cluster over a line of points, all the weight on its right end.
        let line: Vec<Cell> = (0..11).map(|x| Cell::new(x * 10, 0)).collect();
        let mut w = vec![0.0; 11];
        w[10] = 1.0;
        let one = KMeansParams { k: 1, ..p };
        let c = kmeans_weighted(&line, &w, &one).unwrap();
        assert_eq!(c.centres, vec![Point { x: 100.0, y: 0.0 }]);
        assert_eq!(
            kmeans(&line, &one).unwrap().centres,
            vec![Point { x: 50.0, y: 0.0 }]
        );
        assert!(kmeans_weighted(&line, &w[..3], &one).is_err());
        let mut bad = w.clone();
        bad[0] = f64::NAN;
        assert!(kmeans_weighted(&line, &bad, &one).is_err());
        bad[0] = -1.0;
        assert!(kmeans_weighted(&line, &bad, &one).is_err());
    }

    #[test]
    fn deterministic_per_seed_and_finds_blobs() {
        let (pts, truth) = blobs(1);
        let p = KMeansParams {
            k: 3,
            seed: 42,
            ..Default::default()
        };
        let a = kmeans(&pts, &p).unwrap();
        let b = kmeans(&pts, &p).unwrap();
        assert_eq!(a, b);
        assert!(a.converged);
        for t in &truth {
            let best = a
                .centres
                .iter()
                .map(|c| c.dist(*t))
                .fold(f64::INFINITY, f64::min);
            assert!(best < 3.0, "no centre near {t:?}: {:?}", a.centres);
        }
        // Each label is the nearest centre.
        for (&c, &l) in pts.iter().zip(&a.labels) {
            assert_eq!(nearest(c.to_point(), &a.centres).0, l);
        }
        // Another seed may order centres differently, but the partition is the same here.
        let c = kmeans(&pts, &KMeansParams { seed: 7, ..p }).unwrap();
        let mut sa: Vec<_> = a
            .centres
            .iter()
            .map(|c| (c.x.round() as i64, c.y.round() as i64))
            .collect();
        let mut sc: Vec<_> = c
            .centres
            .iter()
            .map(|c| (c.x.round() as i64, c.y.round() as i64))
            .collect();
        sa.sort();
        sc.sort();
        assert_eq!(sa, sc);
    }

    #[test]
    fn seeds_change_the_result_on_ambiguous_data() {
        // A uniform square has many local optima: different seeds must not all agree.
        let pts: Vec<Cell> = (0..40)
            .flat_map(|y| (0..40).map(move |x| Cell::new(x, y)))
            .collect();
        let runs: Vec<_> = (0..6)
            .map(|s| {
                kmeans(
                    &pts,
                    &KMeansParams {
                        k: 5,
                        seed: s,
                        max_iter: 3,
                        tol: 0.0,
                    },
                )
                .unwrap()
                .centres
            })
            .collect();
        assert!(runs.windows(2).any(|w| w[0] != w[1]));
        assert_eq!(
            runs[2],
            kmeans(
                &pts,
                &KMeansParams {
                    k: 5,
                    seed: 2,
                    max_iter: 3,
                    tol: 0.0
                }
            )
            .unwrap()
            .centres
        );
    }

    #[test]
    fn more_clusters_than_points_gives_one_per_distinct_point() {
        let pts = vec![Cell::new(1, 1), Cell::new(5, 5), Cell::new(1, 1)];
        let r = kmeans(
            &pts,
            &KMeansParams {
                k: 4,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(r.centres.len(), 2);
        let mut cells = r.medoid_cells(&pts);
        cells.sort();
        assert_eq!(cells, vec![Cell::new(1, 1), Cell::new(5, 5)]);
        let empty = kmeans(&[], &KMeansParams::default()).unwrap();
        assert!(empty.centres.is_empty());
    }

    #[test]
    fn rejects_bad_parameters() {
        let pts = vec![Cell::new(0, 0)];
        assert!(kmeans(
            &pts,
            &KMeansParams {
                k: 0,
                ..Default::default()
            }
        )
        .is_err());
        assert!(kmeans(
            &pts,
            &KMeansParams {
                k: 10_000,
                ..Default::default()
            }
        )
        .is_err());
        assert!(kmeans(
            &pts,
            &KMeansParams {
                tol: f64::NAN,
                ..Default::default()
            }
        )
        .is_err());
        assert!(kmeans(
            &pts,
            &KMeansParams {
                max_iter: 0,
                ..Default::default()
            }
        )
        .is_err());
    }

    #[test]
    fn medoids_are_members_nearest_the_mean() {
        // An L shape: its mean lies off the shape, the medoid on it.
        let mut pts: Vec<Cell> = (0..20).map(|x| Cell::new(x, 0)).collect();
        pts.extend((1..20).map(|y| Cell::new(0, y)));
        let r = kmeans(
            &pts,
            &KMeansParams {
                k: 1,
                ..Default::default()
            },
        )
        .unwrap();
        let m = r.medoid_cells(&pts)[0];
        assert!(pts.contains(&m));
        let best = pts
            .iter()
            .map(|p| p.to_point().dist(r.centres[0]))
            .fold(f64::INFINITY, f64::min);
        assert!((m.to_point().dist(r.centres[0]) - best).abs() < 1e-12);
    }

    #[test]
    fn every_centre_owns_a_point() {
        // Symmetric sets invite clusters with equal means.
        let pts = vec![
            Cell::new(0, 0),
            Cell::new(2, 2),
            Cell::new(0, 2),
            Cell::new(2, 0),
            Cell::new(1, 1),
        ];
        for seed in 0..200 {
            for k in 1..=5 {
                let r = kmeans(
                    &pts,
                    &KMeansParams {
                        k,
                        seed,
                        ..Default::default()
                    },
                )
                .unwrap();
                let mut owned = vec![0; r.centres.len()];
                for &l in &r.labels {
                    owned[l] += 1;
                }
                assert!(owned.iter().all(|&o| o > 0), "seed {seed} k {k}: {r:?}");
                let mut m = r.medoid_cells(&pts);
                let n = m.len();
                m.sort();
                m.dedup();
                assert_eq!(m.len(), n);
            }
        }
    }
}
