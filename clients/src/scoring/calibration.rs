//! How far a model's class probabilities can be taken at their word, and how well an
//! uncertainty ranks its mistakes.
//!
//! - Calibration: the top class's probability (its *confidence*) of every scored pixel goes into
//!   one of [`BINS`] equal-width bins on [0, 1]. The expected calibration error is
//!   `ECE = sum_b (n_b / N) |acc_b - conf_b|`, with `acc_b` the share of the bin's pixels whose
//!   top class is right and `conf_b` their mean confidence; the reliability diagram draws
//!   `acc_b` against the bin. A calibrated model has `acc_b = conf_b` in every bin.
//! - Ranking: the AUROC of an uncertainty score against pixel error is the probability that a
//!   wrong pixel scores higher than a right one, ties counting one half (the Mann-Whitney U
//!   over the two groups' sizes): 0.5 is no better than chance, 1 ranks every mistake first.

use image::{Rgb, RgbImage};

use super::ScoringError;

/// Bins of the reliability diagram and the ECE.
pub const BINS: usize = 15;

/// Confidence and correctness counts of many pixels, per confidence bin.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Reliability {
    pub count: [u64; BINS],
    pub correct: [u64; BINS],
    pub confidence_sum: [f64; BINS],
}

impl Reliability {
    /// Adds one pixel: the probability of its top class and whether that class is the truth.
    pub fn add(&mut self, confidence: f32, correct: bool) {
        let c = if confidence.is_finite() {
            confidence.clamp(0.0, 1.0)
        } else {
            0.0
        };
        let b = ((c * BINS as f32) as usize).min(BINS - 1);
        self.count[b] += 1;
        self.correct[b] += correct as u64;
        self.confidence_sum[b] += c as f64;
    }

    pub fn merge(&mut self, other: &Reliability) {
        for b in 0..BINS {
            self.count[b] += other.count[b];
            self.correct[b] += other.correct[b];
            self.confidence_sum[b] += other.confidence_sum[b];
        }
    }

    pub fn total(&self) -> u64 {
        self.count.iter().sum()
    }

    /// Share of right pixels among all counted.
    pub fn accuracy(&self) -> f64 {
        self.correct.iter().sum::<u64>() as f64 / self.total().max(1) as f64
    }

    /// The expected calibration error (module docs); an error when nothing was counted.
    pub fn ece(&self) -> Result<f64, ScoringError> {
        let n = self.total();
        if n == 0 {
            return Err(ScoringError::EmptySample);
        }
        Ok((0..BINS)
            .filter(|&b| self.count[b] > 0)
            .map(|b| {
                let k = self.count[b] as f64;
                let acc = self.correct[b] as f64 / k;
                let conf = self.confidence_sum[b] / k;
                k / n as f64 * (acc - conf).abs()
            })
            .sum())
    }

    /// The reliability diagram, `size` px square: per bin a bar up to its accuracy (blue, a
    /// shade lighter for bins with under 0.1 % of the pixels), over a grey diagonal (perfect
    /// calibration) and red ticks at the bins' mean confidence.
    pub fn diagram(&self, size: u32) -> RgbImage {
        let size = size.max(BINS as u32 * 4);
        let mut img = RgbImage::from_pixel(size, size, Rgb([255, 255, 255]));
        let n = self.total().max(1) as f64;
        let bar = size / BINS as u32;
        let y_of = |v: f64| size - 1 - ((v.clamp(0.0, 1.0) * (size - 1) as f64) as u32);
        for b in 0..BINS {
            if self.count[b] == 0 {
                continue;
            }
            let k = self.count[b] as f64;
            let acc = self.correct[b] as f64 / k;
            let colour = if k / n < 1e-3 {
                Rgb([150, 170, 230])
            } else {
                Rgb([40, 80, 200])
            };
            let x0 = b as u32 * bar;
            for x in x0 + 1..(x0 + bar).min(size) {
                for y in y_of(acc)..size {
                    img.put_pixel(x, y, colour);
                }
            }
            let yc = y_of(self.confidence_sum[b] / k);
            for x in x0..(x0 + bar).min(size) {
                img.put_pixel(x, yc, Rgb([220, 30, 30]));
            }
        }
        for x in 0..size {
            let y = size - 1 - x;
            img.put_pixel(x, y, Rgb([120, 120, 120]));
        }
        img
    }
}

/// AUROC of `score` against `wrong` (module docs); an error when either group is empty or a
/// score is not finite.
pub fn auroc(scores: &[f32], wrong: &[bool]) -> Result<f64, ScoringError> {
    if scores.len() != wrong.len() {
        return Err(ScoringError::LengthMismatch {
            pred: scores.len(),
            truth: wrong.len(),
        });
    }
    if let Some((index, &v)) = scores.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(ScoringError::NonFinite {
            index,
            value: v as f64,
        });
    }
    let positives = wrong.iter().filter(|&&w| w).count();
    let negatives = wrong.len() - positives;
    if positives == 0 || negatives == 0 {
        return Err(ScoringError::EmptySample);
    }
    let mut order: Vec<usize> = (0..scores.len()).collect();
    order.sort_unstable_by(|&a, &b| scores[a].total_cmp(&scores[b]));
    // Sum of the wrong pixels' ranks, tied scores sharing their mean rank.
    let mut rank_sum = 0f64;
    let mut i = 0;
    while i < order.len() {
        let mut j = i;
        while j + 1 < order.len() && scores[order[j + 1]] == scores[order[i]] {
            j += 1;
        }
        let mean_rank = (i + j) as f64 / 2.0 + 1.0;
        let wrong_here = order[i..=j].iter().filter(|&&k| wrong[k]).count();
        rank_sum += mean_rank * wrong_here as f64;
        i = j + 1;
    }
    let (p, n) = (positives as f64, negatives as f64);
    Ok((rank_sum - p * (p + 1.0) / 2.0) / (p * n))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ece_by_hand() {
        let mut r = Reliability::default();
        // 10 pixels at confidence 0.95, 9 right: |0.9 - 0.95| = 0.05, weight 10/20.
        for i in 0..10 {
            r.add(0.95, i < 9);
        }
        // 10 pixels at 0.55, 8 right: |0.8 - 0.55| = 0.25, weight 10/20.
        for i in 0..10 {
            r.add(0.55, i < 8);
        }
        let ece = r.ece().unwrap();
        assert!((ece - 0.15).abs() < 1e-6, "{ece}");
        assert!((r.accuracy() - 0.85).abs() < 1e-12);
        let mut perfect = Reliability::default();
        for i in 0..4 {
            perfect.add(0.5, i % 2 == 0);
        }
        assert!(perfect.ece().unwrap() < 1e-9);
        perfect.merge(&r);
        assert_eq!(perfect.total(), 24);
        assert!(Reliability::default().ece().is_err());
        let img = r.diagram(150);
        assert_eq!(img.dimensions(), (150, 150));
        // The 0.95 bin's bar reaches 90 % of the height: blue near the bottom right.
        assert_eq!(img.get_pixel(145, 140).0, [40, 80, 200]);
    }

    #[test]
    fn auroc_by_hand() {
        // Perfect ranking, reversed, and ties.
        let s = [0.1, 0.2, 0.8, 0.9];
        assert_eq!(auroc(&s, &[false, false, true, true]).unwrap(), 1.0);
        assert_eq!(auroc(&s, &[true, true, false, false]).unwrap(), 0.0);
        assert_eq!(auroc(&[0.5; 4], &[true, false, true, false]).unwrap(), 0.5);
        // One of the four (wrong, right) pairs is misordered: 3/4.
        let a = auroc(&[0.3, 0.9, 0.5, 0.1], &[true, true, false, false]).unwrap();
        assert!((a - 0.75).abs() < 1e-12, "{a}");
        assert!(auroc(&s, &[true; 4]).is_err());
        assert!(auroc(&[f32::NAN, 0.0], &[true, false]).is_err());
        assert!(auroc(&s, &[true]).is_err());
    }
}
