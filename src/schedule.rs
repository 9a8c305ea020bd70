//! Schedules of a fit's settings over its iterations or stages: a value
//! moves from its first to its last setting, on a log scale (weights,
//! noise levels, robust scales, stiffness) or a linear one (distance limits).

/// How far step `i` of `n` lies along the schedule: 0 at the first, 1 at
/// the last; a single step is the last.
pub(crate) fn progress(i: usize, n: usize) -> f64 {
    if n > 1 { i as f64 / (n - 1) as f64 } else { 1.0 }
}

/// The value a fraction `s` of the way from `first` to `last` on a log scale.
pub(crate) fn geometric([first, last]: [f64; 2], s: f64) -> f64 {
    first * (last / first).powf(s)
}

/// The value a fraction `s` of the way from `first` to `last`.
pub(crate) fn linear([first, last]: [f64; 2], s: f64) -> f64 {
    first + (last - first) * s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedules_run_from_first_to_last() {
        assert_eq!(progress(0, 5), 0.0);
        assert_eq!(progress(4, 5), 1.0);
        assert_eq!(progress(0, 1), 1.0);
        assert_eq!(geometric([10.0, 0.1], 0.0), 10.0);
        assert!((geometric([10.0, 0.1], 0.5) - 1.0).abs() < 1e-12);
        assert!((geometric([10.0, 0.1], 1.0) - 0.1).abs() < 1e-12);
        assert_eq!(linear([10.0, 3.0], 0.5), 6.5);
    }
}
