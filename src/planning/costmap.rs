//! Traversal costs from a 3-class map: what the planner pays per cell, and the Nav2 bytes a ROS
//! stack expects.
//!
//! Rules, in the order they apply to each cell:
//! 1. An observed cell keeps its observed class: Occupied and Outside are **lethal** (254).
//! 2. An unobserved cell follows [`UnknownPolicy`]:
//!    - `Free`: traversable at no extra cost (the optimistic planner of most exploration code);
//!    - `Lethal`: not traversable (the pessimistic planner);
//!    - `Predicted`: takes the predicted class (predicted Occupied/Outside is lethal);
//!    - `PredictedWithPenalty { threshold, penalty }`: like `Predicted` where the uncertainty is
//!      at most `threshold`; where it is above, the prediction is not trusted either way and the
//!      cell is traversable at `penalty` extra cost factor, whatever class was predicted.
//! 3. Inflation around lethal cells (observed or predicted; unknown cells are never a source,
//!    as in Nav2's inflation layer): a non-lethal cell at Euclidean distance `d` (pixel centres)
//!    from the nearest lethal cell is **inscribed** (253, not traversable) when
//!    `d <= inscribed_radius`, and gets an extra cost factor
//!    `inflation_weight * exp(-cost_scaling * (d - inscribed_radius))` when
//!    `inscribed_radius < d <= inflation_radius` (Nav2's decay curve).
//!
//! A move into a cell costs `step_length * (1 + factor)`, so factors are >= 0 and the octile
//! distance stays an admissible A* heuristic.
//!
//! Nav2 export ([`Costmap::to_nav2`]): 254 lethal, 253 inscribed, 255 for every unobserved cell
//! the policy did not resolve from a prediction (`Free` and `Lethal` alike: the export says what is
//! known, the policy only steers the planner; an uncertain cell under `PredictedWithPenalty` is
//! also 255), and `round(252 * min(1, factor / inflation_weight))` for the rest, which is exactly
//! Nav2's `252 * exp(-k (d - r))` on inflated cells (with `inflation_weight == 0`, factors are
//! scaled by 1 instead).

use super::cell::{check_len, check_map, Cell};
use super::error::PlanError;
use crate::grid::{Class, ClassMap};
use serde::{Deserialize, Serialize};

/// Nav2 `FREE_SPACE`.
pub const NAV2_FREE: u8 = 0;
/// Nav2 `MAX_NON_OBSTACLE`: the top of the traversable scale.
pub const NAV2_MAX_NON_OBSTACLE: u8 = 252;
/// Nav2 `INSCRIBED_INFLATED_OBSTACLE`.
pub const NAV2_INSCRIBED: u8 = 253;
/// Nav2 `LETHAL_OBSTACLE`.
pub const NAV2_LETHAL: u8 = 254;
/// Nav2 `NO_INFORMATION`.
pub const NAV2_UNKNOWN: u8 = 255;

/// Largest inflation radius accepted, in pixels: it bounds the cost of building a costmap.
pub const MAX_INFLATION_RADIUS: f32 = 32.0;
/// Largest cost factor accepted (inflation weight or penalty): keeps path costs far from the
/// fixed-point range of the assignment solver.
pub const MAX_COST_FACTOR: f32 = 1000.0;

/// How the planner treats cells nobody has observed. This choice decides results like "48 %
/// fewer steps", so it is always explicit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum UnknownPolicy {
    #[default]
    Free,
    Lethal,
    Predicted,
    PredictedWithPenalty {
        threshold: f32,
        penalty: f32,
    },
}

impl UnknownPolicy {
    pub fn uses_prediction(self) -> bool {
        matches!(
            self,
            UnknownPolicy::Predicted | UnknownPolicy::PredictedWithPenalty { .. }
        )
    }
}

/// Costmap shape; radii in pixels. The defaults treat the robot as a point (no inscribed ring)
/// that prefers to keep 2-3 px away from walls.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CostmapParams {
    pub inscribed_radius: f32,
    pub inflation_radius: f32,
    pub inflation_weight: f32,
    pub cost_scaling: f32,
    pub unknown: UnknownPolicy,
}

impl Default for CostmapParams {
    fn default() -> Self {
        CostmapParams {
            inscribed_radius: 0.0,
            inflation_radius: 3.0,
            inflation_weight: 1.0,
            cost_scaling: 1.0,
            unknown: UnknownPolicy::Free,
        }
    }
}

impl CostmapParams {
    pub fn validate(&self) -> Result<(), PlanError> {
        let radius = |name: &str, v: f32| {
            if v.is_finite() && (0.0..=MAX_INFLATION_RADIUS).contains(&v) {
                Ok(())
            } else {
                Err(PlanError::invalid(format!(
                    "{name} must be in 0..={MAX_INFLATION_RADIUS} pixels, got {v}"
                )))
            }
        };
        let factor = |name: &str, v: f32| {
            if v.is_finite() && (0.0..=MAX_COST_FACTOR).contains(&v) {
                Ok(())
            } else {
                Err(PlanError::invalid(format!(
                    "{name} must be in 0..={MAX_COST_FACTOR}, got {v}"
                )))
            }
        };
        radius("inscribed_radius", self.inscribed_radius)?;
        radius("inflation_radius", self.inflation_radius)?;
        factor("inflation_weight", self.inflation_weight)?;
        if !(self.cost_scaling.is_finite() && self.cost_scaling >= 0.0) {
            return Err(PlanError::invalid(format!(
                "cost_scaling must be finite and >= 0, got {}",
                self.cost_scaling
            )));
        }
        if let UnknownPolicy::PredictedWithPenalty { threshold, penalty } = self.unknown {
            if !threshold.is_finite() {
                return Err(PlanError::invalid(format!(
                    "uncertainty threshold must be finite, got {threshold}"
                )));
            }
            factor("uncertainty penalty", penalty)?;
        }
        Ok(())
    }
}

/// What a costmap is built from. `known = None` means every pixel is observed; `predicted` and
/// `uncertainty` are only read on unobserved pixels and only by the policies that need them.
#[derive(Debug, Clone, Copy)]
pub struct CostmapInput<'a> {
    pub map: &'a ClassMap,
    pub known: Option<&'a [bool]>,
    pub predicted: Option<&'a ClassMap>,
    pub uncertainty: Option<&'a [f32]>,
}

impl<'a> CostmapInput<'a> {
    /// A fully observed map.
    pub fn observed(map: &'a ClassMap) -> Self {
        CostmapInput {
            map,
            known: None,
            predicted: None,
            uncertainty: None,
        }
    }

    /// Checks sizes and values, and that the policy has the inputs it needs.
    pub fn validate(&self, policy: UnknownPolicy) -> Result<(), PlanError> {
        check_map("map", self.map)?;
        let n = self.map.data.len();
        if let Some(k) = self.known {
            check_len("known mask", k.len(), n)?;
        }
        if let Some(p) = self.predicted {
            check_map("predicted map", p)?;
            if p.width != self.map.width || p.height != self.map.height {
                return Err(PlanError::invalid(format!(
                    "predicted map is {}x{} but the map is {}x{}",
                    p.width, p.height, self.map.width, self.map.height
                )));
            }
        }
        if let Some(u) = self.uncertainty {
            check_len("uncertainty", u.len(), n)?;
            if let Some(i) = u.iter().position(|v| !v.is_finite()) {
                return Err(PlanError::invalid(format!(
                    "uncertainty at pixel {i} is {} (must be finite)",
                    u[i]
                )));
            }
        }
        if policy.uses_prediction() && self.predicted.is_none() {
            return Err(PlanError::invalid(
                "unknown policy 'predicted' needs a predicted map",
            ));
        }
        if matches!(policy, UnknownPolicy::PredictedWithPenalty { .. })
            && self.uncertainty.is_none()
        {
            return Err(PlanError::invalid(
                "unknown policy 'predicted_with_penalty' needs a per-pixel uncertainty",
            ));
        }
        Ok(())
    }

    pub(crate) fn is_known(&self, i: usize) -> bool {
        self.known
            .is_none_or(|k| k.get(i).copied().unwrap_or(false))
    }
}

/// Per-cell traversal cost on the planner's terms plus the Nav2 view of the same map.
#[derive(Debug, Clone, PartialEq)]
pub struct Costmap {
    width: usize,
    height: usize,
    passable: Vec<bool>,
    factor: Vec<f32>,
    nav2: Vec<u8>,
    observed_lethal: Vec<bool>,
}

#[derive(Clone, Copy, PartialEq)]
enum Base {
    Free,
    Lethal,
    UnknownFree,
    UnknownBlocked,
    Uncertain,
}

impl Costmap {
    pub fn build(input: &CostmapInput<'_>, params: &CostmapParams) -> Result<Costmap, PlanError> {
        params.validate()?;
        input.validate(params.unknown)?;
        let (w, h) = (input.map.width, input.map.height);
        let n = w * h;
        let mut base = Vec::with_capacity(n);
        let mut observed_lethal = vec![false; n];
        for (i, &class) in input.map.data.iter().enumerate() {
            let b = if input.is_known(i) {
                let blocked = class != Class::Free;
                observed_lethal[i] = blocked;
                if blocked {
                    Base::Lethal
                } else {
                    Base::Free
                }
            } else {
                let predicted_class = || {
                    input
                        .predicted
                        .and_then(|p| p.data.get(i).copied())
                        .unwrap_or(Class::Free)
                };
                match params.unknown {
                    UnknownPolicy::Free => Base::UnknownFree,
                    UnknownPolicy::Lethal => Base::UnknownBlocked,
                    UnknownPolicy::Predicted => match predicted_class() {
                        Class::Free => Base::Free,
                        _ => Base::Lethal,
                    },
                    UnknownPolicy::PredictedWithPenalty { threshold, .. } => {
                        let u = input
                            .uncertainty
                            .and_then(|u| u.get(i).copied())
                            .unwrap_or(0.0);
                        if u > threshold {
                            Base::Uncertain
                        } else {
                            match predicted_class() {
                                Class::Free => Base::Free,
                                _ => Base::Lethal,
                            }
                        }
                    }
                }
            };
            base.push(b);
        }
        let lethal: Vec<bool> = base.iter().map(|b| *b == Base::Lethal).collect();
        let dist = lethal_distance(
            &lethal,
            w,
            h,
            params.inflation_radius.max(params.inscribed_radius),
        );
        let penalty = match params.unknown {
            UnknownPolicy::PredictedWithPenalty { penalty, .. } => penalty,
            _ => 0.0,
        };
        let scale = if params.inflation_weight > 0.0 {
            params.inflation_weight
        } else {
            1.0
        };
        let mut passable = vec![false; n];
        let mut factor = vec![0.0f32; n];
        let mut nav2 = vec![NAV2_FREE; n];
        for i in 0..n {
            if base[i] == Base::Lethal {
                nav2[i] = NAV2_LETHAL;
                factor[i] = params.inflation_weight;
                continue;
            }
            let d = dist[i];
            let inscribed = d <= params.inscribed_radius;
            let mut f = if inscribed {
                params.inflation_weight
            } else if d <= params.inflation_radius {
                params.inflation_weight
                    * (-params.cost_scaling * (d - params.inscribed_radius)).exp()
            } else {
                0.0
            };
            if base[i] == Base::Uncertain {
                f += penalty;
            }
            factor[i] = f;
            passable[i] = !inscribed && base[i] != Base::UnknownBlocked;
            nav2[i] = match base[i] {
                Base::UnknownFree | Base::UnknownBlocked | Base::Uncertain => NAV2_UNKNOWN,
                _ if inscribed => NAV2_INSCRIBED,
                _ => ((f / scale).min(1.0) * NAV2_MAX_NON_OBSTACLE as f32).round() as u8,
            };
        }
        Ok(Costmap {
            width: w,
            height: h,
            passable,
            factor,
            nav2,
            observed_lethal,
        })
    }

    /// Costmap of a fully observed map.
    pub fn from_observed(map: &ClassMap, params: &CostmapParams) -> Result<Costmap, PlanError> {
        Costmap::build(&CostmapInput::observed(map), params)
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    pub fn contains(&self, c: Cell) -> bool {
        c.in_bounds(self.width, self.height)
    }

    /// Whether a path may pass through `c` (false outside the map).
    pub fn is_passable(&self, c: Cell) -> bool {
        self.contains(c) && self.passable[c.index(self.width)]
    }

    /// Extra cost factor of entering `c`, if it is inside the map.
    pub fn factor(&self, c: Cell) -> Option<f32> {
        self.contains(c).then(|| self.factor[c.index(self.width)])
    }

    /// Nav2 cost byte of `c`, if it is inside the map.
    pub fn nav2_cost(&self, c: Cell) -> Option<u8> {
        self.contains(c).then(|| self.nav2[c.index(self.width)])
    }

    /// Whether `c` was observed as occupied or outside: the only cells a path may never start or
    /// end on.
    pub fn is_observed_lethal(&self, c: Cell) -> bool {
        self.contains(c) && self.observed_lethal[c.index(self.width)]
    }

    /// Nav2 costs, row-major from the top-left like the map (flip rows for an OccupancyGrid).
    pub fn to_nav2(&self) -> Vec<u8> {
        self.nav2.clone()
    }

    pub(crate) fn passable_slice(&self) -> &[bool] {
        &self.passable
    }

    pub(crate) fn factor_slice(&self) -> &[f32] {
        &self.factor
    }
}

/// Distance from each cell to the nearest lethal cell, exact within `radius` and `INFINITY`
/// beyond. Only lethal cells with a non-lethal 4-neighbour can be nearest to a non-lethal cell,
/// so only they are stamped: this keeps walls cheap.
fn lethal_distance(lethal: &[bool], w: usize, h: usize, radius: f32) -> Vec<f32> {
    let n = w * h;
    let mut d2 = vec![u64::MAX; n];
    let r = radius.floor() as i64;
    let r2 = (radius as f64 * radius as f64).floor() as u64;
    for i in 0..n {
        if !lethal[i] {
            continue;
        }
        d2[i] = 0;
        let (x, y) = ((i % w) as i64, (i / w) as i64);
        let border = [(1, 0), (-1, 0), (0, 1), (0, -1)].iter().any(|&(dx, dy)| {
            let (nx, ny) = (x + dx, y + dy);
            nx >= 0
                && ny >= 0
                && nx < w as i64
                && ny < h as i64
                && !lethal[ny as usize * w + nx as usize]
        });
        if !border || r == 0 {
            continue;
        }
        for yy in (y - r).max(0)..=(y + r).min(h as i64 - 1) {
            for xx in (x - r).max(0)..=(x + r).min(w as i64 - 1) {
                let dd = ((xx - x).pow(2) + (yy - y).pow(2)) as u64;
                if dd <= r2 {
                    let j = yy as usize * w + xx as usize;
                    if dd < d2[j] {
                        d2[j] = dd;
                    }
                }
            }
        }
    }
    d2.into_iter()
        .map(|v| {
            if v == u64::MAX {
                f32::INFINITY
            } else {
                (v as f32).sqrt()
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map_with_wall() -> ClassMap {
        // 9x5, an occupied column at x = 4.
        let mut m = ClassMap::filled(9, 5, Class::Free);
        for y in 0..5 {
            m.set(4, y, Class::Occupied);
        }
        m
    }

    #[test]
    fn nav2_bytes_follow_the_decay_curve() {
        let m = map_with_wall();
        let p = CostmapParams {
            inscribed_radius: 1.0,
            inflation_radius: 3.0,
            inflation_weight: 2.0,
            cost_scaling: 0.5,
            unknown: UnknownPolicy::Free,
        };
        let cm = Costmap::from_observed(&m, &p).unwrap();
        assert_eq!(cm.nav2_cost(Cell::new(4, 2)), Some(NAV2_LETHAL));
        assert_eq!(cm.nav2_cost(Cell::new(3, 2)), Some(NAV2_INSCRIBED));
        assert!(!cm.is_passable(Cell::new(5, 2)));
        // d = 2: 252 * exp(-0.5 * (2 - 1)).
        let expect = (252.0f32 * (-0.5f32).exp()).round() as u8;
        assert_eq!(cm.nav2_cost(Cell::new(2, 2)), Some(expect));
        assert_eq!(cm.nav2_cost(Cell::new(6, 2)), Some(expect));
        let f = cm.factor(Cell::new(2, 2)).unwrap();
        assert!((f - 2.0 * (-0.5f32).exp()).abs() < 1e-6);
        // d = 4 > inflation radius: free.
        assert_eq!(cm.nav2_cost(Cell::new(0, 2)), Some(NAV2_FREE));
        assert_eq!(cm.factor(Cell::new(0, 2)), Some(0.0));
        assert!(cm.is_passable(Cell::new(2, 2)));
    }

    #[test]
    fn diagonal_distance_is_euclidean() {
        let mut m = ClassMap::filled(7, 7, Class::Free);
        m.set(3, 3, Class::Outside);
        let p = CostmapParams {
            inscribed_radius: 1.5,
            inflation_radius: 3.0,
            ..Default::default()
        };
        let cm = Costmap::from_observed(&m, &p).unwrap();
        // sqrt(2) <= 1.5: inscribed; 2 > 1.5: inflated.
        assert_eq!(cm.nav2_cost(Cell::new(4, 4)), Some(NAV2_INSCRIBED));
        assert_ne!(cm.nav2_cost(Cell::new(5, 3)), Some(NAV2_INSCRIBED));
        assert!(cm.is_passable(Cell::new(5, 3)));
        // Distance sqrt(8) ~ 2.83 is inside the 3 px radius, sqrt(10) is outside.
        assert!(cm.factor(Cell::new(5, 5)).unwrap() > 0.0);
        assert_eq!(cm.factor(Cell::new(6, 4)).unwrap(), 0.0);
    }

    #[test]
    fn unknown_policies_mark_cells_as_documented() {
        let m = ClassMap::filled(4, 1, Class::Free);
        let known = [true, false, false, false];
        let mut pred = ClassMap::filled(4, 1, Class::Free);
        pred.set(2, 0, Class::Occupied);
        let unc = [0.0, 0.9, 0.1, 0.9];
        let input = CostmapInput {
            map: &m,
            known: Some(&known),
            predicted: Some(&pred),
            uncertainty: Some(&unc),
        };
        let none = CostmapParams {
            inflation_radius: 0.0,
            ..Default::default()
        };
        let with = |unknown| Costmap::build(&input, &CostmapParams { unknown, ..none }).unwrap();
        let free = with(UnknownPolicy::Free);
        assert!(free.is_passable(Cell::new(2, 0)));
        assert_eq!(free.to_nav2(), vec![0, 255, 255, 255]);
        let lethal = with(UnknownPolicy::Lethal);
        assert!(!lethal.is_passable(Cell::new(1, 0)));
        assert_eq!(lethal.to_nav2(), vec![0, 255, 255, 255]);
        let predicted = with(UnknownPolicy::Predicted);
        assert_eq!(predicted.to_nav2(), vec![0, 0, 254, 0]);
        assert!(!predicted.is_passable(Cell::new(2, 0)));
        assert!(!predicted.is_observed_lethal(Cell::new(2, 0)));
        let pen = with(UnknownPolicy::PredictedWithPenalty {
            threshold: 0.5,
            penalty: 3.0,
        });
        // Cells 1 and 3 are uncertain (0.9 > 0.5): traversable at factor 3, exported unknown.
        assert_eq!(pen.to_nav2(), vec![0, 255, 254, 255]);
        assert_eq!(pen.factor(Cell::new(1, 0)), Some(3.0));
        assert_eq!(pen.factor(Cell::new(0, 0)), Some(0.0));
        assert!(pen.is_passable(Cell::new(3, 0)));
    }

    #[test]
    fn bad_inputs_are_rejected() {
        let m = ClassMap::filled(4, 4, Class::Free);
        let short = [true; 3];
        let input = CostmapInput {
            known: Some(&short),
            ..CostmapInput::observed(&m)
        };
        assert!(matches!(
            Costmap::build(&input, &CostmapParams::default()),
            Err(PlanError::SizeMismatch { .. })
        ));
        let nan = CostmapParams {
            inflation_radius: f32::NAN,
            ..Default::default()
        };
        assert!(Costmap::from_observed(&m, &nan).is_err());
        let pen = CostmapParams {
            unknown: UnknownPolicy::PredictedWithPenalty {
                threshold: f32::NAN,
                penalty: 1.0,
            },
            ..Default::default()
        };
        assert!(Costmap::from_observed(&m, &pen).is_err());
        let needs_pred = CostmapParams {
            unknown: UnknownPolicy::Predicted,
            ..Default::default()
        };
        let err = Costmap::from_observed(&m, &needs_pred).unwrap_err();
        assert!(err.to_string().contains("predicted map"), "{err}");
        let bad_unc = [f32::NAN; 16];
        let pred = m.clone();
        let input = CostmapInput {
            map: &m,
            known: None,
            predicted: Some(&pred),
            uncertainty: Some(&bad_unc),
        };
        assert!(Costmap::build(&input, &CostmapParams::default()).is_err());
        let broken = ClassMap {
            width: 3,
            height: 3,
            data: vec![Class::Free; 4],
        };
        assert!(Costmap::from_observed(&broken, &CostmapParams::default()).is_err());
    }

    #[test]
    fn policy_round_trips_through_json() {
        let p = UnknownPolicy::PredictedWithPenalty {
            threshold: 0.25,
            penalty: 2.0,
        };
        let s = serde_json::to_string(&p).unwrap();
        assert_eq!(
            s,
            r#"{"kind":"predicted_with_penalty","threshold":0.25,"penalty":2.0}"#
        );
        assert_eq!(serde_json::from_str::<UnknownPolicy>(&s).unwrap(), p);
        let params: CostmapParams = serde_json::from_str(r#"{"inflation_radius": 5}"#).unwrap();
        assert_eq!(params.inflation_radius, 5.0);
        assert_eq!(params.unknown, UnknownPolicy::Free);
    }
}
