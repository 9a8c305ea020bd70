//! Range checks of numeric settings, whose errors name the setting: one
//! wording for every options struct (registration, detection, prior fit).

/// The first of `values` that is not finite and positive, as an error that
/// names it (after `prefix`, e.g. `"with_prior."`).
pub(crate) fn positive(prefix: &str, values: &[(&str, f64)]) -> Result<(), String> {
    match values.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
        Some((what, v)) => Err(format!("{prefix}{what} must be positive and finite, got {v}")),
        None => Ok(()),
    }
}

/// The first of `values` that is not finite and non-negative, as an error
/// that names it (after `prefix`).
pub(crate) fn non_negative(prefix: &str, values: &[(&str, f64)]) -> Result<(), String> {
    match values.iter().find(|(_, v)| !(v.is_finite() && *v >= 0.0)) {
        Some((what, v)) => Err(format!("{prefix}{what} must be finite and non-negative, got {v}")),
        None => Ok(()),
    }
}
