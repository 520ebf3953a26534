//! Where a noisy signal crosses a threshold for good: the shear-jamming strain of a series
//! (C* crossing 6, f_NR crossing 0.82, percolation in all three directions).
//!
//! A signal of a finite packing fluctuates around its threshold before it settles above it.
//! Two readings, both on the signal smoothed by a running mean over ±`half` samples (the
//! paper smooths its cluster sizes over two past and two future snapshots), the strain
//! interpolated linearly between the crossing sample and the one before it: the first
//! crossing ([`first_above`]), or the point from which the signal stays at or above the
//! threshold to the end of the series ([`stays_above`]).

/// A running mean over ±`half` samples, truncated at both ends.
pub fn running_mean(y: &[f64], half: usize) -> Vec<f64> {
    (0..y.len())
        .map(|k| {
            let (a, b) = (k.saturating_sub(half), (k + half + 1).min(y.len()));
            y[a..b].iter().sum::<f64>() / (b - a) as f64
        })
        .collect()
}

/// Where the smoothed `y` (sampled at increasing `x`) crosses `threshold` for good:
/// `Some(x[0])` if it is above from the start, `None` if it does not end above.
pub fn stays_above(x: &[f64], y: &[f64], threshold: f64, half: usize) -> Option<f64> {
    assert_eq!(x.len(), y.len(), "one x per sample");
    let s = running_mean(y, half);
    let last_below = s.iter().rposition(|&v| v.is_nan() || v < threshold);
    match last_below {
        None if s.is_empty() => None,
        None => Some(x[0]),
        Some(k) if k + 1 == s.len() => None,
        Some(k) => Some(interpolated(x, &s, threshold, k + 1)),
    }
}

/// Where the smoothed `y` first reaches `threshold`, interpolated from the sample before:
/// the paper's "transition from below to above" read at its first occurrence.
/// `Some(x[0])` if it is above from the start, `None` if it never gets there.
pub fn first_above(x: &[f64], y: &[f64], threshold: f64, half: usize) -> Option<f64> {
    assert_eq!(x.len(), y.len(), "one x per sample");
    let s = running_mean(y, half);
    let k = s.iter().position(|&v| v >= threshold)?;
    Some(interpolated(x, &s, threshold, k))
}

/// Where the smoothed `y`, having been below `threshold`, first reaches it again: the
/// strain to re-jam after a reversal (a reversal starts from the jammed state it reverses,
/// so its first samples are above; what counts is the crossing after it unjams). `None` if
/// it is never below (it resisted) or never gets back.
pub fn first_above_from_below(x: &[f64], y: &[f64], threshold: f64, half: usize) -> Option<f64> {
    assert_eq!(x.len(), y.len(), "one x per sample");
    let s = running_mean(y, half);
    let below = s.iter().position(|&v| v.is_nan() || v < threshold)?;
    let k = (below..s.len()).find(|&k| s[k] >= threshold)?;
    Some(interpolated(x, &s, threshold, k))
}

/// The crossing of `threshold` between samples k − 1 and k of the smoothed `s`.
pub fn interpolated(x: &[f64], s: &[f64], threshold: f64, k: usize) -> f64 {
    if k == 0 {
        return x[0];
    }
    let (y0, y1) = (s[k - 1], s[k]);
    let f = if y1 > y0 {
        ((threshold - y0) / (y1 - y0)).clamp(0.0, 1.0)
    } else {
        1.0
    };
    x[k - 1] + f * (x[k] - x[k - 1])
}

/// How a shear-jamming strain is read off a signal (`analyse.shear`'s `reading`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Reading {
    /// The first crossing of the threshold ([`first_above`]).
    First,
    /// The crossing after which the signal stays above to the end ([`stays_above`]).
    ForGood,
}

impl Reading {
    /// The crossing on a first loading, or, with `reversal`, on a half cycle that starts at
    /// a reversal (the first reading then counts from the first sample below).
    pub fn crossing(
        self,
        x: &[f64],
        y: &[f64],
        threshold: f64,
        half: usize,
        reversal: bool,
    ) -> Option<f64> {
        match (self, reversal) {
            (Reading::First, false) => first_above(x, y, threshold, half),
            (Reading::First, true) => first_above_from_below(x, y, threshold, half),
            (Reading::ForGood, _) => stays_above(x, y, threshold, half),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ramp_crosses_where_the_line_does() {
        let x: Vec<f64> = (0..11).map(|k| k as f64 * 0.1).collect();
        let y: Vec<f64> = x.iter().map(|v| 5.0 + 2.0 * v).collect();
        // 5 + 2x = 6 at x = 0.5; the running mean of a line is the line away from the ends.
        let c = stays_above(&x, &y, 6.0, 1).unwrap();
        assert!((c - 0.5).abs() < 1e-12, "{c}");
    }

    #[test]
    fn an_early_excursion_does_not_count_and_a_late_drop_means_no_crossing() {
        let x: Vec<f64> = (0..10).map(|k| k as f64).collect();
        let y = [5.0, 7.0, 5.0, 5.0, 5.0, 6.5, 6.5, 6.5, 6.5, 6.5];
        assert_eq!(stays_above(&x, &y, 6.0, 0), Some(4.0 + 2.0 / 3.0));
        let drop = [7.0, 7.0, 7.0, 7.0, 5.0];
        assert_eq!(stays_above(&x[..5], &drop, 6.0, 0), None);
        assert_eq!(stays_above(&x[..3], &[6.0, 7.0, 8.0], 6.0, 0), Some(0.0));
        // NaN (undefined) counts as below.
        assert_eq!(stays_above(&x[..3], &[7.0, 7.0, f64::NAN], 6.0, 0), None);
        // One noisy dip is smoothed away with half = 1, not without.
        let dip = [5.0, 6.5, 6.5, 5.9, 6.5, 6.5];
        assert_eq!(first_above(&x[..6], &dip, 6.0, 0), Some(2.0 / 3.0));
        assert_eq!(first_above(&x[..3], &[5.0, 5.0, 5.5], 6.0, 0), None);
        // A reversal starts jammed: the re-jamming is the crossing after the first dip.
        let rev = [6.5, 6.2, 5.5, 5.0, 6.5, 6.5];
        assert_eq!(first_above(&x[..6], &rev, 6.0, 0), Some(0.0));
        assert_eq!(
            first_above_from_below(&x[..6], &rev, 6.0, 0),
            Some(3.0 + 2.0 / 3.0)
        );
        assert_eq!(
            first_above_from_below(&x[..3], &[6.5, 7.0, 6.5], 6.0, 0),
            None
        );
        let c = stays_above(&x[..6], &dip, 6.0, 0).unwrap();
        assert!((c - (3.0 + 1.0 / 6.0)).abs() < 1e-12, "{c}");
        assert_eq!(stays_above(&x[..6], &dip, 6.0, 1), Some(1.0));
    }
}
