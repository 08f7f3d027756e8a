//! Summary statistics of per-pair errors, as evo's `get_all_statistics` reports them.

use serde::{Deserialize, Serialize};

use crate::EvalError;

/// Statistics of a list of errors (metres for the translation part).
///
/// `std` is the population standard deviation (numpy's `np.std`, `ddof = 0`), as in evo;
/// `median` of an even count is the mean of the two middle values (numpy's `np.median`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ErrorStats {
    /// Number of errors summarised.
    pub count: usize,
    /// Root mean square.
    pub rmse: f64,
    /// Arithmetic mean.
    pub mean: f64,
    /// Median.
    pub median: f64,
    /// Population standard deviation.
    pub std: f64,
    /// Smallest error.
    pub min: f64,
    /// Largest error.
    pub max: f64,
    /// Sum of squared errors.
    pub sse: f64,
}

impl ErrorStats {
    /// Statistics of `errors`; [`EvalError::NoPoses`] when there are none.
    pub fn from_errors(errors: &[f64]) -> Result<Self, EvalError> {
        if errors.is_empty() {
            return Err(EvalError::NoPoses);
        }
        let n = errors.len() as f64;
        let sse: f64 = errors.iter().map(|e| e * e).sum();
        let mean = errors.iter().sum::<f64>() / n;
        let variance = errors.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / n;
        let mut sorted = errors.to_vec();
        sorted.sort_by(f64::total_cmp);
        let mid = sorted.len() / 2;
        let median = if sorted.len() % 2 == 1 {
            sorted[mid]
        } else {
            0.5 * (sorted[mid - 1] + sorted[mid])
        };
        Ok(Self {
            count: errors.len(),
            rmse: (sse / n).sqrt(),
            mean,
            median,
            std: variance.sqrt(),
            min: sorted[0],
            max: sorted[sorted.len() - 1],
            sse,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_of_a_small_list() {
        let s = ErrorStats::from_errors(&[3.0, 1.0, 4.0, 2.0]).unwrap();
        assert_eq!(s.count, 4);
        assert_eq!(s.min, 1.0);
        assert_eq!(s.max, 4.0);
        assert_eq!(s.median, 2.5);
        assert_eq!(s.mean, 2.5);
        assert_eq!(s.sse, 30.0);
        assert!((s.rmse - 7.5f64.sqrt()).abs() < 1e-15);
        // Population std (ddof = 0) like numpy: sqrt(1.25), not the sample value sqrt(5/3).
        assert!((s.std - 1.25f64.sqrt()).abs() < 1e-15);
    }

    #[test]
    fn odd_median_and_empty() {
        let s = ErrorStats::from_errors(&[5.0, 1.0, 2.0]).unwrap();
        assert_eq!(s.median, 2.0);
        assert!(matches!(
            ErrorStats::from_errors(&[]),
            Err(EvalError::NoPoses)
        ));
    }
}
