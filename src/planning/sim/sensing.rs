//! What a robot knows and how it learns more: the known map, the sensor footprint and sensing.

use crate::grid::{footprint_window, Class, ClassMap};
use crate::planning::cell::{check_len, check_map, Cell};
use crate::planning::costmap::CostmapInput;
use crate::planning::error::PlanError;

/// Default sensor footprint side, pixels: 3x3 patches of 16 px.
pub const DEFAULT_FOOTPRINT: usize = 48;

/// What has been observed: classes where `known` is true (elsewhere `map` holds Free and means
/// nothing).
#[derive(Debug, Clone, PartialEq)]
pub struct KnownMap {
    pub map: ClassMap,
    pub known: Vec<bool>,
}

impl KnownMap {
    /// Nothing observed yet.
    pub fn unknown(width: usize, height: usize) -> Self {
        KnownMap {
            map: ClassMap::filled(width, height, Class::Free),
            known: vec![false; width * height],
        }
    }

    pub fn new(map: ClassMap, known: Vec<bool>) -> Result<Self, PlanError> {
        check_map("known map", &map)?;
        check_len("known mask", known.len(), map.data.len())?;
        Ok(KnownMap { map, known })
    }

    pub fn width(&self) -> usize {
        self.map.width
    }

    pub fn height(&self) -> usize {
        self.map.height
    }

    pub fn is_known(&self, c: Cell) -> bool {
        c.in_bounds(self.width(), self.height()) && self.known[c.index(self.width())]
    }

    /// Observed class of `c`, `None` when unobserved or outside the map.
    pub fn class(&self, c: Cell) -> Option<Class> {
        self.is_known(c).then(|| self.map.get(c.x, c.y))
    }

    pub fn observed(&self) -> usize {
        self.known.iter().filter(|&&k| k).count()
    }

    /// The costmap input this knowledge gives, with an optional prediction.
    pub fn input<'a>(
        &'a self,
        predicted: Option<&'a ClassMap>,
        uncertainty: Option<&'a [f32]>,
    ) -> CostmapInput<'a> {
        CostmapInput {
            map: &self.map,
            known: Some(&self.known),
            predicted,
            uncertainty,
        }
    }
}

/// Rejects a true map that is malformed or of another size than the knowledge about it.
pub(super) fn check_truth(truth: &ClassMap, known: &KnownMap) -> Result<(), PlanError> {
    check_map("true map", truth)?;
    if truth.width != known.width()
        || truth.height != known.height()
        || known.known.len() != truth.data.len()
    {
        return Err(PlanError::invalid(format!(
            "true map is {}x{} but the known map is {}x{}",
            truth.width,
            truth.height,
            known.width(),
            known.height()
        )));
    }
    Ok(())
}

/// The footprints a simulated robot may have on a `width` x `height` map.
pub(super) fn check_footprint(
    footprint: usize,
    width: usize,
    height: usize,
) -> Result<(), PlanError> {
    // 3 px at least, so a robot always sees its 8 neighbours and can leave its cell.
    if footprint < 3 || footprint > width.min(height) {
        return Err(PlanError::invalid(format!(
            "footprint must be 3..={} pixels for a {width}x{height} map, got {footprint}",
            width.min(height)
        )));
    }
    Ok(())
}

/// Reveals the true map in the footprint around `robot` ([`footprint_window`]); returns how many
/// pixels were new.
pub fn sense(
    truth: &ClassMap,
    known: &mut KnownMap,
    robot: Cell,
    footprint: usize,
) -> Result<usize, PlanError> {
    check_truth(truth, known)?;
    let (w, h) = (truth.width, truth.height);
    check_footprint(footprint, w, h)?;
    robot.check("robot", w, h)?;
    let (x0, y0, x1, y1) = footprint_window(robot.x, robot.y, footprint, w, h);
    let mut new = 0;
    for y in y0..y1 {
        for x in x0..x1 {
            let i = y * w + x;
            if !known.known[i] {
                known.known[i] = true;
                new += 1;
            }
            known.map.data[i] = truth.data[i];
        }
    }
    Ok(new)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::sim::test_maps::rooms_and_corridor;

    #[test]
    fn sensing_reveals_the_true_window() {
        let truth = rooms_and_corridor();
        let mut k = KnownMap::unknown(224, 224);
        assert_eq!(
            sense(&truth, &mut k, Cell::new(100, 100), 48).unwrap(),
            48 * 48
        );
        assert!(k.is_known(Cell::new(76, 76)) && k.is_known(Cell::new(123, 123)));
        assert!(!k.is_known(Cell::new(124, 100)) && !k.is_known(Cell::new(75, 100)));
        assert_eq!(k.class(Cell::new(100, 110)), Some(Class::Occupied));
        assert_eq!(sense(&truth, &mut k, Cell::new(100, 100), 48).unwrap(), 0);
        // At the near corner the window slides inward and keeps its size.
        let mut c = KnownMap::unknown(224, 224);
        assert_eq!(sense(&truth, &mut c, Cell::new(0, 0), 48).unwrap(), 48 * 48);
        assert!(c.is_known(Cell::new(47, 47)) && !c.is_known(Cell::new(48, 0)));
        // At the far corner it is clipped.
        let mut far = KnownMap::unknown(224, 224);
        assert_eq!(
            sense(&truth, &mut far, Cell::new(223, 223), 48).unwrap(),
            25 * 25
        );
        assert!(sense(&truth, &mut c, Cell::new(0, 0), 225).is_err());
        assert!(sense(&truth, &mut c, Cell::new(0, 0), 2).is_err());
        assert!(sense(&truth, &mut c, Cell::new(224, 0), 48).is_err());
    }
}
