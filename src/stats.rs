//! Summary statistics, with the convention in the name.
//!
//! Every mean, variance, standard deviation, standard error and quantile the library, its figures
//! and its tables report comes from here, so that a table's "± std" always says which one it is:
//!
//! | function | formula |
//! |---|---|
//! | [`mean`] | `x̄ = Σ xᵢ / n` |
//! | [`variance_sample`] | `s² = Σ (xᵢ − x̄)² / (n − 1)` (unbiased; Bessel's correction) |
//! | [`variance_population`] | `σ² = Σ (xᵢ − x̄)² / n` (numpy's default `ddof = 0`) |
//! | [`std_sample`], [`std_population`] | their square roots |
//! | [`standard_error`] | `s / √n`, the standard deviation of the sample mean |
//! | [`quantile`] | linear interpolation between order statistics (numpy's default) |
//!
//! The sums run left to right over the slice, so a result is bitwise the same wherever it is
//! computed from the same numbers.
//!
//! ```
//! use rlbook::stats;
//! let x = [1.0, 2.0, 3.0, 4.0];
//! assert_eq!(stats::mean(&x), 2.5);
//! assert_eq!(stats::variance_population(&x), 1.25);
//! assert!((stats::variance_sample(&x) - 5.0 / 3.0).abs() < 1e-15);
//! assert_eq!(stats::median(&x), 2.5);
//! ```

/// The mean `Σ xᵢ / n`; NaN for an empty slice.
pub fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

/// The mean, or `None` for an empty slice.
pub fn mean_opt(x: &[f64]) -> Option<f64> {
    (!x.is_empty()).then(|| mean(x))
}

/// `Σ (xᵢ − x̄)²`, the sum of squared deviations from the mean (two passes).
fn squared_deviations(x: &[f64]) -> f64 {
    let m = mean(x);
    x.iter().map(|v| (v - m).powi(2)).sum::<f64>()
}

/// The unbiased sample variance `s² = Σ (xᵢ − x̄)² / (n − 1)`; 0 for a single value, NaN for none.
pub fn variance_sample(x: &[f64]) -> f64 {
    match x.len() {
        0 => f64::NAN,
        1 => 0.0,
        n => squared_deviations(x) / (n - 1) as f64,
    }
}

/// The population variance `σ² = Σ (xᵢ − x̄)² / n`; NaN for an empty slice.
pub fn variance_population(x: &[f64]) -> f64 {
    squared_deviations(x) / x.len() as f64
}

/// The sample standard deviation `s = √(Σ (xᵢ − x̄)² / (n − 1))`; 0 for a single value.
pub fn std_sample(x: &[f64]) -> f64 {
    variance_sample(x).sqrt()
}

/// The population standard deviation `σ = √(Σ (xᵢ − x̄)² / n)`.
pub fn std_population(x: &[f64]) -> f64 {
    variance_population(x).sqrt()
}

/// The standard error of the mean, `s / √n` with the sample standard deviation `s`; 0 for a
/// single value.
pub fn standard_error(x: &[f64]) -> f64 {
    (variance_sample(x) / x.len() as f64).sqrt()
}

/// The mean and its standard error `(x̄, s/√n)`.
pub fn mean_se(x: &[f64]) -> (f64, f64) {
    (mean(x), standard_error(x))
}

/// The mean and the sample standard deviation `(x̄, s)`.
pub fn mean_std_sample(x: &[f64]) -> (f64, f64) {
    (mean(x), std_sample(x))
}

/// The `q`-quantile, `0 ≤ q ≤ 1`, by linear interpolation between the order statistics at
/// positions `⌊h⌋` and `⌈h⌉`, `h = q (n − 1)` (numpy's default method). NaN for an empty slice or
/// a `q` outside `[0, 1]`; NaN values sort last.
pub fn quantile(x: &[f64], q: f64) -> f64 {
    if x.is_empty() || !(0.0..=1.0).contains(&q) {
        return f64::NAN;
    }
    let mut sorted = x.to_vec();
    sorted.sort_by(f64::total_cmp);
    let h = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// The median, [`quantile`] at 0.5.
pub fn median(x: &[f64]) -> f64 {
    quantile(x, 0.5)
}

/// The fraction of variance explained, `1 − Var(y − ŷ) / Var(y)` (population variances), NaN when
/// the targets `y` are constant. 1 is a perfect fit; 0 is no better than predicting the mean.
pub fn explained_variance(predicted: &[f64], target: &[f64]) -> f64 {
    let residual: Vec<f64> = target.iter().zip(predicted).map(|(t, p)| t - p).collect();
    let vt = variance_population(target);
    if vt == 0.0 {
        f64::NAN
    } else {
        1.0 - variance_population(&residual) / vt
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conventions_differ_by_bessel_factor() {
        let x = [2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0];
        assert_eq!(mean(&x), 5.0);
        assert_eq!(std_population(&x), 2.0);
        let n = x.len() as f64;
        assert!((variance_sample(&x) - 4.0 * n / (n - 1.0)).abs() < 1e-12);
        assert!((standard_error(&x) - (variance_sample(&x) / n).sqrt()).abs() < 1e-15);
    }

    #[test]
    fn edge_cases() {
        assert!(mean(&[]).is_nan());
        assert_eq!(mean_opt(&[]), None);
        assert_eq!(variance_sample(&[3.0]), 0.0);
        assert_eq!(standard_error(&[3.0]), 0.0);
        assert!(variance_sample(&[]).is_nan());
        assert!(quantile(&[], 0.5).is_nan());
        assert!(quantile(&[1.0], 1.5).is_nan());
    }

    #[test]
    fn quantiles_interpolate_like_numpy() {
        // numpy.quantile([1, 2, 3, 4, 10], [0, .25, .5, .9, 1]) = [1, 2, 3, 7.6, 10]
        let x = [4.0, 1.0, 10.0, 3.0, 2.0];
        assert_eq!(quantile(&x, 0.0), 1.0);
        assert_eq!(quantile(&x, 0.25), 2.0);
        assert_eq!(median(&x), 3.0);
        assert!((quantile(&x, 0.9) - 7.6).abs() < 1e-12);
        assert_eq!(quantile(&x, 1.0), 10.0);
    }

    #[test]
    fn explained_variance_of_perfect_and_mean_predictions() {
        let y = [1.0, 2.0, 3.0];
        assert_eq!(explained_variance(&y, &y), 1.0);
        assert_eq!(explained_variance(&[2.0; 3], &y), 0.0);
        assert!(explained_variance(&[0.0; 3], &[1.0; 3]).is_nan());
    }
}
