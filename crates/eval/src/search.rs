//! numpy's `argmin(abs(v))`: by bisection for a non-decreasing `v` (RPE pairs by path), or by a
//! linear scan.

/// The first index `k < len` minimising `|signed(k)|`, and that minimum, where `signed` is
/// non-decreasing in `k` (callers pass rounded differences like `s[k] − t`, which stay monotonic
/// because rounding is). Returns the same index as a linear scan keeping the first strict
/// minimum: `|signed|` falls (not strictly) up to the first `k` with `signed(k) ≥ 0` and rises
/// (not strictly) from there, so the answer is the start of the run of equal values ending just
/// below that point, unless the value at that point is strictly smaller.
pub(crate) fn first_nearest_zero(
    len: usize,
    signed: impl Fn(usize) -> f64,
) -> Option<(usize, f64)> {
    let (mut lo, mut hi) = (0, len);
    while lo < hi {
        let mid = lo + (hi - lo) / 2;
        if signed(mid) < 0.0 {
            lo = mid + 1;
        } else {
            hi = mid;
        }
    }
    let p = lo;
    let above = (p < len).then(|| (p, signed(p).abs()));
    let below = p.checked_sub(1).map(|mut k| {
        let diff = signed(k).abs();
        while k > 0 && signed(k - 1).abs() == diff {
            k -= 1;
        }
        (k, diff)
    });
    match (below, above) {
        (Some(b), Some(a)) => Some(if b.1 <= a.1 { b } else { a }),
        (b, a) => b.or(a),
    }
}

/// The same for any `signed`, by a linear scan keeping the first strict minimum of
/// `|signed(k)|` (the reference for [`first_nearest_zero`], and association's search on unsorted stamps).
pub(crate) fn first_nearest_zero_linear(
    len: usize,
    signed: impl Fn(usize) -> f64,
) -> Option<(usize, f64)> {
    let mut best: Option<(usize, f64)> = None;
    for k in 0..len {
        let diff = signed(k).abs();
        if best.is_none_or(|(_, d)| diff < d) {
            best = Some((k, diff));
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;

    #[test]
    fn ties_go_to_the_first_index() {
        let v = [-2.0, -1.0, -1.0, 1.0, 1.0, 3.0];
        assert_eq!(first_nearest_zero(v.len(), |k| v[k]), Some((1, 1.0)));
        assert_eq!(first_nearest_zero(0, |_| 0.0), None);
        let w = [-3.0, 0.5, 0.5];
        assert_eq!(first_nearest_zero(w.len(), |k| w[k]), Some((1, 0.5)));
    }

    proptest! {
        #[test]
        fn bisection_equals_linear_scan(
            mut v in prop::collection::vec(-50i32..50, 0..40),
            shift in -60i32..60,
            scale in prop::sample::select(vec![1.0, 0.1, 1e-3, 0.3333]),
        ) {
            v.sort_unstable();
            // Large offsets make rounded differences collide, as with Unix-time stamps.
            let s: Vec<f64> = v.iter().map(|&x| 1.3e9 + f64::from(x) * scale).collect();
            let t = 1.3e9 + f64::from(shift) * scale * 0.97;
            prop_assert_eq!(
                first_nearest_zero(s.len(), |k| s[k] - t),
                first_nearest_zero_linear(s.len(), |k| s[k] - t)
            );
        }
    }
}
