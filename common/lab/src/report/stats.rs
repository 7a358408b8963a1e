//! The statistics behind the plots, as plain functions. Every function
//! ignores non-finite values.

/// The finite values of `values`, sorted ascending.
pub fn sorted_finite(values: &[f64]) -> Vec<f64> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    v
}

/// Mean of the finite values; `None` when there are none.
pub fn mean(values: &[f64]) -> Option<f64> {
    let v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// Sample standard deviation (n − 1) of the finite values; `None` below two.
pub fn std_dev(values: &[f64]) -> Option<f64> {
    let v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    let m = mean(&v)?;
    (v.len() >= 2).then(|| {
        let ss: f64 = v.iter().map(|x| (x - m).powi(2)).sum();
        (ss / (v.len() - 1) as f64).sqrt()
    })
}

/// Quantile `q` in [0, 1] of sorted values, linear between order statistics
/// (numpy's default, as matplotlib's box plots); `None` when empty.
pub fn quantile_sorted(sorted: &[f64], q: f64) -> Option<f64> {
    let last = sorted.len().checked_sub(1)?;
    let pos = q.clamp(0.0, 1.0) * last as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    Some(sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64))
}

/// Median of the finite values.
pub fn median(values: &[f64]) -> Option<f64> {
    quantile_sorted(&sorted_finite(values), 0.5)
}

/// A box of a box plot.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxStats {
    pub q1: f64,
    pub median: f64,
    pub q3: f64,
    /// The lowest value within 1.5 IQR below Q1.
    pub whisker_low: f64,
    /// The highest value within 1.5 IQR above Q3.
    pub whisker_high: f64,
    /// The values beyond the whiskers, ascending.
    pub outliers: Vec<f64>,
    pub mean: f64,
    /// The number of finite values.
    pub n: usize,
}

impl BoxStats {
    /// `None` when there is no finite value.
    pub fn of(values: &[f64]) -> Option<BoxStats> {
        let v = sorted_finite(values);
        let q1 = quantile_sorted(&v, 0.25)?;
        let median = quantile_sorted(&v, 0.5)?;
        let q3 = quantile_sorted(&v, 0.75)?;
        let reach = 1.5 * (q3 - q1);
        let (lo, hi) = (q1 - reach, q3 + reach);
        let inside = || v.iter().copied().filter(|x| (lo..=hi).contains(x));
        Some(BoxStats {
            q1,
            median,
            q3,
            whisker_low: inside().next().unwrap_or(q1),
            whisker_high: inside().next_back().unwrap_or(q3),
            outliers: v
                .iter()
                .copied()
                .filter(|x| !(lo..=hi).contains(x))
                .collect(),
            mean: v.iter().sum::<f64>() / v.len() as f64,
            n: v.len(),
        })
    }
}

/// At most this many histogram bins; a narrower `bin_width` is widened.
pub const MAX_BINS: usize = 500;

/// Histogram bins `(left edge, count)` of width `bin_width`, edges on
/// multiples of the width, from the bin of the smallest value to the bin of
/// the largest (empty bins included); a bin holds `[left, left + width)`.
/// A width that is not positive and finite, or that would give more than
/// [`MAX_BINS`] bins, is replaced by one giving about √n bins (at most
/// [`MAX_BINS`]). Returns the width used and the bins.
pub fn histogram_bins(values: &[f64], bin_width: f64) -> (f64, Vec<(f64, usize)>) {
    let v = sorted_finite(values);
    let (Some(&min), Some(&max)) = (v.first(), v.last()) else {
        return (bin_width, Vec::new());
    };
    let bins_for = |w: f64| ((max / w).floor() - (min / w).floor() + 1.0).max(1.0);
    let mut width = bin_width;
    if !(width.is_finite() && width > 0.0) || bins_for(width) > MAX_BINS as f64 {
        let target = (v.len() as f64)
            .sqrt()
            .ceil()
            .clamp(1.0, MAX_BINS as f64 - 1.0);
        width = nice_step((max - min) / target);
        while bins_for(width) > MAX_BINS as f64 {
            width *= 2.0;
        }
    }
    let first = (min / width).floor();
    let mut bins: Vec<(f64, usize)> = (0..bins_for(width) as usize)
        .map(|i| ((first + i as f64) * width, 0))
        .collect();
    let last = bins.len().saturating_sub(1);
    for x in v {
        let i = ((x / width).floor() - first) as usize;
        if let Some(bin) = bins.get_mut(i.min(last)) {
            bin.1 += 1;
        }
    }
    (width, bins)
}

/// 1, 2 or 5 times a power of ten, at least `raw` (1 for a degenerate span).
pub fn nice_step(raw: f64) -> f64 {
    if !(raw.is_finite() && raw > 0.0) {
        return 1.0;
    }
    let p = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * p)
        .find(|&s| s >= raw * (1.0 - 1e-12))
        .unwrap_or(10.0 * p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_median_std() {
        let v = [3.0, 1.0, f64::NAN, 2.0, 10.0, f64::INFINITY];
        assert_eq!(mean(&v), Some(4.0));
        assert_eq!(median(&v), Some(2.5));
        assert_eq!(median(&[5.0, 1.0, 3.0]), Some(3.0));
        let s = std_dev(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]).unwrap();
        assert!((s - (32.0f64 / 7.0).sqrt()).abs() < 1e-12);
        assert_eq!(mean(&[]), None);
        assert_eq!(median(&[f64::NAN]), None);
        assert_eq!(std_dev(&[1.0]), None);
    }

    #[test]
    fn quantiles_are_numpy_linear() {
        let v = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile_sorted(&v, 0.25), Some(1.75));
        assert_eq!(quantile_sorted(&v, 0.75), Some(3.25));
        assert_eq!(quantile_sorted(&v, 0.0), Some(1.0));
        assert_eq!(quantile_sorted(&v, 1.0), Some(4.0));
        assert_eq!(quantile_sorted(&[7.0], 0.3), Some(7.0));
        assert_eq!(quantile_sorted(&[], 0.5), None);
    }

    #[test]
    fn box_whiskers_and_outliers() {
        // 1..=9 and 30: Q1 = 3.25, Q3 = 7.75, IQR = 4.5, fences -3.5 and 14.5
        let mut v: Vec<f64> = (1..=9).map(f64::from).collect();
        v.extend([30.0, f64::NAN]);
        let b = BoxStats::of(&v).unwrap();
        assert_eq!((b.q1, b.median, b.q3), (3.25, 5.5, 7.75));
        assert_eq!((b.whisker_low, b.whisker_high), (1.0, 9.0));
        assert_eq!(b.outliers, vec![30.0]);
        assert_eq!((b.n, b.mean), (10, 7.5));

        let one = BoxStats::of(&[2.0]).unwrap();
        assert_eq!(
            (one.q1, one.q3, one.whisker_low, one.whisker_high),
            (2.0, 2.0, 2.0, 2.0)
        );
        assert!(one.outliers.is_empty());
        assert_eq!(BoxStats::of(&[]), None);
    }

    #[test]
    fn bins() {
        let (w, bins) = histogram_bins(&[0.1, 0.9, 1.0, 2.5, f64::NAN, 2.99], 1.0);
        assert_eq!(w, 1.0);
        assert_eq!(bins, vec![(0.0, 2), (1.0, 1), (2.0, 2)]);
        let (_, bins) = histogram_bins(&[-1.5, 0.5], 1.0);
        assert_eq!(bins, vec![(-2.0, 1), (-1.0, 0), (0.0, 1)]);
        let (_, bins) = histogram_bins(&[4.0, 4.0], 0.5);
        assert_eq!(bins, vec![(4.0, 2)]);
        assert!(histogram_bins(&[], 1.0).1.is_empty());
        // a bad or too fine width is replaced, never a huge allocation
        for w in [0.0, -1.0, f64::NAN, 1e-12] {
            let (w2, bins) = histogram_bins(&[0.0, 1.0, 2.0, 3.0], w);
            assert!(
                w2 > 0.0 && !bins.is_empty() && bins.len() <= MAX_BINS,
                "{w}"
            );
            assert_eq!(bins.iter().map(|b| b.1).sum::<usize>(), 4);
        }
        assert_eq!(nice_step(0.3), 0.5);
        assert_eq!(nice_step(7.0), 10.0);
        assert_eq!(nice_step(0.0), 1.0);
    }
}
