//! Sample summaries (mean, std, quantiles) that the experiment tables print.

use serde::Serialize;

use super::ScoringError;

/// Summary statistics of one sample, e.g. a metric over the maps of a test set.
///
/// - `mean = sum x / n`; `std = sqrt(sum (x - mean)^2 / n)` (population, numpy's default
///   `ddof=0`); `std_sample` divides by `n - 1` instead and is `None` for `n = 1`.
/// - Quantiles use linear interpolation between order statistics (numpy's default `'linear'`,
///   Hyndman–Fan type 7): the q-quantile of the sorted `x` sits at position `q (n - 1)`.
///   `median` is q = 0.5, `q1`/`q3` are 0.25/0.75, and `iqr = q3 - q1`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    pub n: usize,
    pub mean: f64,
    pub std: f64,
    pub std_sample: Option<f64>,
    pub min: f64,
    pub q1: f64,
    pub median: f64,
    pub q3: f64,
    pub max: f64,
    pub iqr: f64,
}

/// [`Summary`] of `values`; refuses an empty sample and non-finite values (a NaN would silently
/// turn every statistic into NaN).
pub fn summarize(values: &[f64]) -> Result<Summary, ScoringError> {
    if values.is_empty() {
        return Err(ScoringError::EmptySample);
    }
    if let Some((index, &value)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(ScoringError::NonFinite { index, value });
    }
    let n = values.len();
    let mean = values.iter().sum::<f64>() / n as f64;
    let ss: f64 = values.iter().map(|v| (v - mean) * (v - mean)).sum();
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let quantile = |q: f64| {
        let pos = q * (n - 1) as f64;
        let lo = pos.floor() as usize;
        let hi = (lo + 1).min(n - 1);
        let frac = pos - lo as f64;
        sorted[lo] + frac * (sorted[hi] - sorted[lo])
    };
    let (q1, median, q3) = (quantile(0.25), quantile(0.5), quantile(0.75));
    Ok(Summary {
        n,
        mean,
        std: (ss / n as f64).sqrt(),
        std_sample: (n > 1).then(|| (ss / (n - 1) as f64).sqrt()),
        min: sorted[0],
        q1,
        median,
        q3,
        max: sorted[n - 1],
        iqr: q3 - q1,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scoring::close;

    #[test]
    fn summary_statistics_by_hand() {
        let s = summarize(&[4.0, 1.0, 3.0, 2.0]).unwrap();
        assert_eq!(s.n, 4);
        assert!(close(s.mean, 2.5, 1e-15));
        // Population variance: (2.25 + 0.25 + 0.25 + 2.25) / 4 = 1.25; sample: 5 / 3.
        assert!(close(s.std, 1.25f64.sqrt(), 1e-15));
        assert!(close(s.std_sample.unwrap(), (5.0f64 / 3.0).sqrt(), 1e-15));
        // Positions q(n-1): 0.75 -> 1.75, 1.5 -> 2.5, 2.25 -> 3.25.
        assert!(close(s.q1, 1.75, 1e-15));
        assert!(close(s.median, 2.5, 1e-15));
        assert!(close(s.q3, 3.25, 1e-15));
        assert!(close(s.iqr, 1.5, 1e-15));
        assert_eq!((s.min, s.max), (1.0, 4.0));

        let odd = summarize(&[10.0, 0.0, 5.0, 1.0, 7.0]).unwrap();
        assert_eq!(odd.median, 5.0);
        assert_eq!((odd.q1, odd.q3), (1.0, 7.0));

        let one = summarize(&[3.5]).unwrap();
        assert_eq!(
            (one.mean, one.std, one.median, one.iqr),
            (3.5, 0.0, 3.5, 0.0)
        );
        assert_eq!(one.std_sample, None);

        assert_eq!(summarize(&[]), Err(ScoringError::EmptySample));
        assert!(matches!(
            summarize(&[1.0, f64::NAN]),
            Err(ScoringError::NonFinite { index: 1, .. })
        ));
    }
}
