//! Checks of named configuration values, shared by every crate's `validate`: each finds the
//! first value that breaks its rule, and the caller words the error for its own config.

/// The first value that is not finite and positive, with its name.
pub fn first_not_positive<'a>(values: &[(&'a str, f64)]) -> Option<(&'a str, f64)> {
    values.iter().copied().find(|(_, v)| !(v.is_finite() && *v > 0.0))
}

/// The first value that is not finite and ≥ 0, with its name.
pub fn first_negative<'a>(values: &[(&'a str, f64)]) -> Option<(&'a str, f64)> {
    values.iter().copied().find(|(_, v)| !(v.is_finite() && *v >= 0.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_value_that_breaks_the_rule_is_named() {
        let values = [("a", 1.0), ("b", 0.0), ("c", -1.0), ("d", f64::NAN)];
        assert_eq!(first_not_positive(&values), Some(("b", 0.0)));
        assert_eq!(first_negative(&values), Some(("c", -1.0)));
        assert_eq!(first_negative(&[("e", f64::INFINITY)]), Some(("e", f64::INFINITY)));
        assert_eq!(first_not_positive(&[("f", 2.0)]), None);
        assert_eq!(first_negative(&[("g", 0.0)]), None);
    }
}
