//! The one error every config's `validate()` returns: which field, and what is wrong with it.
//!
//! Each stage (metric, sampling, dataset, training, sweep, camera) checks its own section,
//! and a section nested in another is named by its path (`train.model.width`), so a user
//! reads the exact key to fix in the TOML file.

/// A config value outside what it may be.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field} {reason}")]
pub struct InvalidConfig {
    /// The key (or keys) at fault, as written in the TOML file: `metric.rotations`.
    pub field: String,
    /// What is wrong, phrased to follow the field: `must be in 1..=1024, got 0`.
    pub reason: String,
}

impl InvalidConfig {
    /// The field and what is wrong with it.
    pub fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self { field: field.into(), reason: reason.into() }
    }

    /// The same problem seen from an enclosing section: `width` inside `model` becomes
    /// `model.width`.
    pub fn within(mut self, section: &str) -> Self {
        self.field = format!("{section}.{}", self.field);
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_the_nested_field() {
        let e = InvalidConfig::new("model.width", "must be in 1..=64, got 0").within("train");
        assert_eq!(e.field, "train.model.width");
        assert_eq!(e.to_string(), "train.model.width must be in 1..=64, got 0");
    }
}
