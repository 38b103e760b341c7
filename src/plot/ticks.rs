//! The one tick formatter every chart, panel and colour bar of [`crate::plot`] uses.

/// Axes spanning at least this much count things (environment steps, episodes, transitions):
/// their thousands and millions read `50k`, `1.5M`; a return axis from −1600 to −200 keeps
/// `−1400`.
const COUNT_SPAN: f64 = 1e4;

/// Below this tick step, values smaller than [`SMALL`] are written in scientific notation.
const FINE_STEP: f64 = 1e-3;

/// Values below this (in magnitude) on a fine axis read `5e-4`, `1.5e-3`, not `0.0015`.
const SMALL: f64 = 1e-2;

/// A tick label as people write numbers, for a value on an axis spanning `span`.
///
/// - integers without `.0` (`600`, `−1400`, `0`) and never `−0`;
/// - on an axis spanning 10⁴ or more (a count of steps or episodes), thousands and millions
///   with `k` and `M` (`50k`, `1.5M`, `1M`);
/// - small values on a fine axis (tick step below 10⁻³) in scientific notation (`1e-3`,
///   `2.5e-4`);
/// - otherwise one decimal more than a tenth of the span needs, trailing zeros dropped (`0.25`,
///   `0.5`), so that ticks down to a hundredth of the span apart stay distinct;
/// - a true minus sign (`−2`).
///
/// ```
/// use rlbook::plot::tick_label;
/// assert_eq!(tick_label(50_000.0, 200_000.0), "50k");
/// assert_eq!(tick_label(1_000_000.0, 2_000_000.0), "1M");
/// assert_eq!(tick_label(600.0, 1000.0), "600");
/// assert_eq!(tick_label(-1400.0, 1400.0), "−1400");
/// assert_eq!(tick_label(0.25, 1.0), "0.25");
/// assert_eq!(tick_label(0.001, 0.004), "1e-3");
/// assert_eq!(tick_label(-2.0, 10.0), "−2");
/// ```
pub fn tick_label(value: f64, span: f64) -> String {
    if !value.is_finite() {
        return value.to_string();
    }
    let span = if span.is_finite() { span.abs() } else { 0.0 };
    let step = (span / 10.0).max(f64::MIN_POSITIVE);
    // A tick that should be 0 often comes out as 1e-17 from summing steps.
    if value.abs() < step * 1e-6 {
        return "0".to_string();
    }
    let a = value.abs();
    let magnitude = if span >= COUNT_SPAN && a >= 1e6 {
        format!("{}M", fixed(a / 1e6, step / 1e6))
    } else if span >= COUNT_SPAN && a >= 1e3 {
        format!("{}k", fixed(a / 1e3, step / 1e3))
    } else if step < FINE_STEP && a < SMALL {
        scientific(a, step)
    } else {
        fixed(a, step)
    };
    // A value that rounds to zero is written without a sign.
    if value < 0.0 && magnitude.chars().any(|c| c.is_ascii_digit() && c != '0') {
        format!("−{magnitude}")
    } else {
        magnitude
    }
}

/// `v` with enough decimals for a tick step `step`, trailing zeros (and a bare point) dropped.
fn fixed(v: f64, step: f64) -> String {
    let decimals = ((-step.log10()).ceil() + 1.0).clamp(0.0, 12.0) as usize;
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// `a > 0` as `m e k` with `1 ≤ m < 10` and as many mantissa decimals as `step` needs: `5e-4`,
/// `1.5e-3`.
fn scientific(a: f64, step: f64) -> String {
    let mut e = a.log10().floor() as i32;
    let mut m = fixed(a / 10f64.powi(e), step / 10f64.powi(e));
    // 9.996e-4 rounds to a mantissa of 10: write it 1e-3.
    if m.starts_with("10") {
        e += 1;
        m = fixed(a / 10f64.powi(e), step / 10f64.powi(e));
    }
    format!("{m}e{e}")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The ticks plotters would draw: multiples of a 1, 2 or 5 × 10ᵏ step in `[lo, hi]`.
    fn ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
        let raw = (hi - lo) / n as f64;
        let mag = 10f64.powf(raw.log10().floor());
        let step = [1.0, 2.0, 5.0, 10.0]
            .into_iter()
            .map(|m| m * mag)
            .find(|&s| s >= raw)
            .unwrap();
        let first = (lo / step).ceil() as i64;
        let last = (hi / step).floor() as i64;
        (first..=last).map(|i| i as f64 * step).collect()
    }

    #[test]
    fn the_labels_of_every_axis_are_distinct_without_a_point_zero_or_a_minus_zero() {
        let axes = [
            (0.0, 500_000.0),
            (0.0, 1_500_000.0),
            (0.0, 3000.0),
            (-1600.0, -150.0),
            (-10_500.0, -900.0),
            (-0.3, 1.2),
            (0.0, 1.0),
            (3.5401, 3.5408),
            (0.0, 0.004),
            (-2e-5, 7e-5),
            (-4.2, 0.3),
            (0.0, 12.0),
        ];
        for (lo, hi) in axes {
            for n in [5, 10, 20] {
                let t = ticks(lo, hi, n);
                let labels: Vec<String> = t.iter().map(|&v| tick_label(v, hi - lo)).collect();
                for (v, l) in t.iter().zip(&labels) {
                    assert!(!l.ends_with(".0"), "{v} on [{lo}, {hi}] reads {l}");
                    assert!(!l.contains(".0k") && !l.contains(".0M"), "{l}");
                    assert!(l != "−0" && !l.starts_with("-"), "{v} reads {l}");
                }
                let mut unique = labels.clone();
                unique.dedup();
                assert_eq!(unique, labels, "neighbouring ticks on [{lo}, {hi}] collide");
            }
        }
    }

    #[test]
    fn counts_read_in_k_and_m_and_returns_in_full() {
        assert_eq!(tick_label(250_000.0, 500_000.0), "250k");
        assert_eq!(tick_label(1_500_000.0, 2_000_000.0), "1.5M");
        assert_eq!(tick_label(-1400.0, 1500.0), "−1400");
        assert_eq!(tick_label(1500.0, 3000.0), "1500");
        assert_eq!(tick_label(0.0, 3000.0), "0");
    }

    #[test]
    fn small_values_keep_their_digits() {
        assert_eq!(tick_label(0.0015, 0.004), "1.5e-3");
        assert_eq!(tick_label(5e-5, 9e-5), "5e-5");
        assert_eq!(tick_label(3.5405, 0.0007), "3.5405");
        assert_eq!(tick_label(-1e-9, 1.0), "0");
        assert_eq!(tick_label(-0.001, 10.0), "0");
    }
}
