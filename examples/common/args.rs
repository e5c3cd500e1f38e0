//! Command-line value parsing shared by the examples.

/// `value` as a positive integer, or an error naming `flag`.
pub fn positive_integer(flag: &str, value: &str) -> Result<u32, String> {
    value
        .parse::<u32>()
        .ok()
        .filter(|v| *v > 0)
        .ok_or_else(|| format!("{flag} must be a positive integer, got {value:?}"))
}
