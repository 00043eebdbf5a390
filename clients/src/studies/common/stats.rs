//! Paired comparisons of two methods over the same runs: the mean paired difference with a
//! percentile-bootstrap 95 % confidence interval, and the two-sided Wilcoxon signed-rank test,
//! so the studies can say whether a difference is larger than its run-to-run spread.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use statrs::distribution::{ContinuousCDF, Normal};

/// Bootstrap resamples behind every interval: enough that the 2.5 % and 97.5 % percentiles move
/// by well under the table's last digit between seeds.
pub const BOOTSTRAP_RESAMPLES: usize = 10_000;

/// Largest sample for which the signed-rank p-value is exact (without ties); above it, and
/// with ties, the normal approximation is used, as statistics packages do.
const EXACT_MAX_N: usize = 50;

/// A paired comparison `a - b`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Paired {
    pub n: usize,
    pub mean_diff: f64,
    /// Percentile-bootstrap 95 % interval of the mean difference.
    pub ci: (f64, f64),
    /// Two-sided Wilcoxon signed-rank p-value; `None` when every difference is zero.
    pub p_value: Option<f64>,
}

/// Compares paired samples; `None` when there are no pairs or their lengths differ. `seed`
/// fixes the bootstrap, so a rerun prints the same interval.
pub fn paired(a: &[f64], b: &[f64], seed: u64) -> Option<Paired> {
    if a.is_empty() || a.len() != b.len() {
        return None;
    }
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    let n = d.len();
    Some(Paired {
        n,
        mean_diff: d.iter().sum::<f64>() / n as f64,
        ci: bootstrap_mean_ci(&d, BOOTSTRAP_RESAMPLES, seed),
        p_value: wilcoxon_signed_rank(&d),
    })
}

/// Percentile bootstrap 95 % interval of the mean of `x` (resampling with replacement).
pub fn bootstrap_mean_ci(x: &[f64], resamples: usize, seed: u64) -> (f64, f64) {
    if x.is_empty() || resamples == 0 {
        return (f64::NAN, f64::NAN);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut means: Vec<f64> = (0..resamples)
        .map(|_| {
            (0..x.len())
                .map(|_| x[rng.random_range(0..x.len())])
                .sum::<f64>()
                / x.len() as f64
        })
        .collect();
    means.sort_by(f64::total_cmp);
    let at = |q: f64| means[((resamples - 1) as f64 * q).round() as usize];
    (at(0.025), at(0.975))
}

/// Two-sided p-value of the Wilcoxon signed-rank test of "the differences are symmetric about
/// zero". Zero differences are dropped (Wilcoxon's convention); tied magnitudes share their
/// mean rank. Exact for up to 50 untied differences, else the normal approximation with the
/// tie-corrected variance and a continuity correction.
pub fn wilcoxon_signed_rank(d: &[f64]) -> Option<f64> {
    let mut nz: Vec<f64> = d
        .iter()
        .copied()
        .filter(|x| *x != 0.0 && x.is_finite())
        .collect();
    let n = nz.len();
    if n == 0 {
        return None;
    }
    nz.sort_by(|a, b| a.abs().total_cmp(&b.abs()));
    let mut ranks = vec![0.0; n];
    let mut ties = false;
    let mut tie_term = 0.0;
    let mut i = 0;
    while i < n {
        let mut j = i;
        while j + 1 < n && nz[j + 1].abs() == nz[i].abs() {
            j += 1;
        }
        let t = (j - i + 1) as f64;
        if j > i {
            ties = true;
            tie_term += t * t * t - t;
        }
        let mean_rank = (i + j) as f64 / 2.0 + 1.0;
        ranks[i..=j].iter_mut().for_each(|r| *r = mean_rank);
        i = j + 1;
    }
    let w_plus: f64 = nz
        .iter()
        .zip(&ranks)
        .filter(|(x, _)| **x > 0.0)
        .map(|(_, r)| r)
        .sum();
    let nf = n as f64;
    let mean = nf * (nf + 1.0) / 4.0;
    if !ties && n <= EXACT_MAX_N {
        return Some(exact_two_sided(n, w_plus.round() as usize));
    }
    let var = nf * (nf + 1.0) * (2.0 * nf + 1.0) / 24.0 - tie_term / 48.0;
    if var <= 0.0 {
        return Some(1.0);
    }
    let z = ((w_plus - mean).abs() - 0.5).max(0.0) / var.sqrt();
    let normal = Normal::standard();
    Some((2.0 * (1.0 - normal.cdf(z))).min(1.0))
}

/// Exact two-sided p of W+ = `w` among `n` untied ranks: the count of the 2^n sign patterns
/// at least as far from the mean, from the distribution of rank sums built one rank at a time.
fn exact_two_sided(n: usize, w: usize) -> f64 {
    let max = n * (n + 1) / 2;
    let mut counts = vec![0f64; max + 1];
    counts[0] = 1.0;
    for r in 1..=n {
        for s in (r..=max).rev() {
            counts[s] += counts[s - r];
        }
    }
    let total: f64 = counts.iter().sum();
    let lo = w.min(max - w);
    let tail: f64 = counts[..=lo].iter().sum();
    (2.0 * tail / total).min(1.0)
}

/// A p-value as tables print it: three significant digits, or an upper bound when tiny.
pub fn format_p(p: f64) -> String {
    if p < 1e-4 {
        "< 0.0001".into()
    } else {
        format!("{p:.4}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_p_values_match_the_enumerated_distribution() {
        // n = 5, all positive: W+ = 15, the single most extreme of 32 patterns on each side.
        let p = wilcoxon_signed_rank(&[1.0, 2.0, 3.0, 4.0, 5.0]).unwrap();
        assert!((p - 2.0 / 32.0).abs() < 1e-12, "{p}");
        // n = 4 with W+ = 3 (ranks 1 + 2 positive, 3 and 4 negative): P(W+ <= 3) = 5/16.
        let p = wilcoxon_signed_rank(&[1.0, 2.0, -3.0, -4.0]).unwrap();
        assert!((p - 10.0 / 16.0).abs() < 1e-12, "{p}");
        // Symmetric about zero: no evidence at all.
        let p = wilcoxon_signed_rank(&[1.0, -1.5, 2.0, -2.5]).unwrap();
        assert!(p > 0.6, "{p}");
        assert_eq!(wilcoxon_signed_rank(&[0.0, 0.0]), None);
    }

    #[test]
    fn the_normal_approximation_is_close_to_the_exact_test_and_handles_ties() {
        // 60 untied differences, 45 positive: beyond the exact range, strongly significant.
        let d: Vec<f64> = (1..=60)
            .map(|i| if i % 4 == 0 { -(i as f64) } else { i as f64 })
            .collect();
        let p = wilcoxon_signed_rank(&d).unwrap();
        assert!(p < 0.01, "{p}");
        // Steps differences are small integers: many ties, still a p-value in (0, 1].
        let tied = [-2.0, -1.0, -1.0, -3.0, 0.0, -1.0, 1.0, -2.0, -2.0, -1.0];
        let p = wilcoxon_signed_rank(&tied).unwrap();
        assert!(p > 0.0 && p < 0.05, "{p}");
        let even = [-1.0, 1.0, -1.0, 1.0, -2.0, 2.0];
        assert!(wilcoxon_signed_rank(&even).unwrap() > 0.9);
    }

    #[test]
    fn bootstrap_intervals_cover_the_mean_and_shrink_with_more_data() {
        let small: Vec<f64> = (0..10).map(|i| (i % 5) as f64 - 2.0 + 1.0).collect();
        let large: Vec<f64> = (0..400).map(|i| (i % 5) as f64 - 2.0 + 1.0).collect();
        let (a, b) = bootstrap_mean_ci(&small, 4000, 1);
        let (c, d) = bootstrap_mean_ci(&large, 4000, 1);
        assert!(a < 1.0 && 1.0 < b, "{a} {b}");
        assert!(c < 1.0 && 1.0 < d, "{c} {d}");
        assert!(d - c < (b - a) / 3.0, "{c}..{d} not narrower than {a}..{b}");
        assert_eq!(bootstrap_mean_ci(&small, 4000, 1), (a, b), "seeded");
        let p = paired(&[3.0, 4.0, 5.0], &[1.0, 1.0, 1.0], 0).unwrap();
        assert_eq!((p.n, p.mean_diff), (3, 3.0));
        assert!(paired(&[1.0], &[], 0).is_none());
    }
}
