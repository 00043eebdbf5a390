//! Run-level measures: how much of the map has been seen, and how right a map is.

use super::sensing::{check_truth, KnownMap};
use crate::grid::{Class, ClassMap};
use crate::planning::cell::{check_len, check_map};
use crate::planning::error::PlanError;

/// Observed non-outside pixels over non-outside pixels of the true map (1 when the map has none):
/// what exploration has seen of the space that matters.
pub fn coverage(truth: &ClassMap, known: &KnownMap) -> Result<f64, PlanError> {
    check_truth(truth, known)?;
    let mut inside = 0usize;
    let mut seen = 0usize;
    for (i, &c) in truth.data.iter().enumerate() {
        if c != Class::Outside {
            inside += 1;
            seen += known.known[i] as usize;
        }
    }
    Ok(if inside == 0 {
        1.0
    } else {
        seen as f64 / inside as f64
    })
}

/// Pixel accuracy of `predicted` against `truth`, over `region` (all pixels when `None`). An
/// empty region has accuracy 1.
pub fn map_accuracy(
    predicted: &ClassMap,
    truth: &ClassMap,
    region: Option<&[bool]>,
) -> Result<f64, PlanError> {
    check_map("predicted map", predicted)?;
    check_map("true map", truth)?;
    if predicted.width != truth.width || predicted.height != truth.height {
        return Err(PlanError::invalid("predicted and true maps differ in size"));
    }
    if let Some(r) = region {
        check_len("accuracy region", r.len(), truth.data.len())?;
    }
    let mut n = 0usize;
    let mut hit = 0usize;
    for (i, (&p, &t)) in predicted.data.iter().zip(&truth.data).enumerate() {
        if region.is_none_or(|r| r[i]) {
            n += 1;
            hit += (p == t) as usize;
        }
    }
    Ok(if n == 0 { 1.0 } else { hit as f64 / n as f64 })
}

/// Observed pixels as observed, the rest from the prediction: the map the accuracy is taken on.
pub fn composite(known: &KnownMap, predicted: &ClassMap) -> Result<ClassMap, PlanError> {
    check_map("predicted map", predicted)?;
    if predicted.width != known.width() || predicted.height != known.height() {
        return Err(PlanError::invalid(
            "predicted and known maps differ in size",
        ));
    }
    let mut out = predicted.clone();
    for (i, &k) in known.known.iter().enumerate() {
        if k {
            out.data[i] = known.map.data[i];
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metrics_follow_their_definitions() {
        let mut truth = ClassMap::filled(4, 2, Class::Free);
        truth.set(3, 0, Class::Outside);
        truth.set(3, 1, Class::Outside);
        let mut k = KnownMap::unknown(4, 2);
        k.known[0] = true;
        k.known[3] = true; // an outside pixel: not counted
        assert!((coverage(&truth, &k).unwrap() - 1.0 / 6.0).abs() < 1e-12);
        let pred = ClassMap::filled(4, 2, Class::Free);
        assert!((map_accuracy(&pred, &truth, None).unwrap() - 0.75).abs() < 1e-12);
        let region = [false, false, false, true, false, false, false, true];
        assert_eq!(map_accuracy(&pred, &truth, Some(&region)).unwrap(), 0.0);
        k.map.data[3] = Class::Outside;
        let c = composite(&k, &pred).unwrap();
        assert_eq!(c.data[3], Class::Outside);
        assert_eq!(c.data[7], Class::Free);
        assert!(map_accuracy(&ClassMap::filled(2, 2, Class::Free), &truth, None).is_err());
    }
}
