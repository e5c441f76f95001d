//! Loading and checking serde configs with errors that name the field.
//!
//! Every config struct in the crate is a plain serde type with `deny_unknown_fields`
//! and defaults. Parsing reports the JSON path of a bad key (through
//! `serde_path_to_error`), and each struct's `validate` reports the path of a value out
//! of range, so the user always learns *which* field to fix.

use serde::de::DeserializeOwned;
use std::fmt;

/// A config value that is malformed or out of range, with the dotted path to it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigError {
    /// Dotted path of the field, e.g. `sonar.beams`; empty for the document itself.
    pub path: String,
    /// What is wrong and what is allowed.
    pub message: String,
}

impl ConfigError {
    /// An error about the field at `path`.
    pub fn new(path: impl Into<String>, message: impl Into<String>) -> Self {
        ConfigError {
            path: path.into(),
            message: message.into(),
        }
    }

    /// The same error seen from the parent struct, whose field `parent` holds the child.
    pub fn within(mut self, parent: &str) -> Self {
        self.path = if self.path.is_empty() {
            parent.to_string()
        } else {
            format!("{parent}.{}", self.path)
        };
        self
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.path.is_empty() {
            write!(f, "{}", self.message)
        } else {
            write!(f, "{}: {}", self.path, self.message)
        }
    }
}

impl std::error::Error for ConfigError {}

/// Checks that `value` lies in `[low, high]` and is finite.
pub fn check_range(path: &str, value: f64, low: f64, high: f64) -> Result<(), ConfigError> {
    if value.is_finite() && value >= low && value <= high {
        Ok(())
    } else {
        Err(ConfigError::new(
            path,
            format!("must be in [{low}, {high}], got {value}"),
        ))
    }
}

/// Checks that `value` is finite and strictly positive.
pub fn check_positive(path: &str, value: f64) -> Result<(), ConfigError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::new(
            path,
            format!("must be a positive number, got {value}"),
        ))
    }
}

/// Checks a list of hidden-layer widths: one or more, each in [1, 8192].
pub fn check_hidden(path: &str, hidden: &[usize]) -> Result<(), ConfigError> {
    if hidden.is_empty() || hidden.iter().any(|&h| h == 0 || h > 8192) {
        return Err(ConfigError::new(
            path,
            format!("must list one or more widths in [1, 8192], got {hidden:?}"),
        ));
    }
    Ok(())
}

/// Deserialises `T` from a JSON value, naming the path of the first bad field.
pub fn from_value<T: DeserializeOwned>(value: serde_json::Value) -> Result<T, ConfigError> {
    // Tracking the path costs more than the parse itself (half of expanding a 100,000-job
    // manifest): parse without it, and again with it only to name a bad field.
    if let Ok(parsed) = T::deserialize(&value) {
        return Ok(parsed);
    }
    serde_path_to_error::deserialize(value).map_err(|err| {
        let path = err.path().to_string();
        let path = if path == "." { String::new() } else { path };
        ConfigError::new(path, err.into_inner().to_string())
    })
}

/// Deserialises `T` from JSON text, naming the path of the first bad field. A key given
/// twice in one object is refused with its path (a JSON map would keep the last one
/// silently), and so is a leading byte-order mark.
pub fn from_str<T: DeserializeOwned>(text: &str) -> Result<T, ConfigError> {
    if text.starts_with('\u{feff}') {
        return Err(ConfigError::new(
            "",
            "the file starts with a UTF-8 byte-order mark (BOM): save it as UTF-8 without a BOM",
        ));
    }
    let value: serde_json::Value = serde_json::from_str(text)
        .map_err(|err| ConfigError::new("", format!("not valid JSON: {err}")))?;
    check_unique_keys(text)?;
    from_value(value)
}

/// Walks valid JSON `text` and refuses the first object that has a key twice.
fn check_unique_keys(text: &str) -> Result<(), ConfigError> {
    use serde::de::{DeserializeSeed, Deserializer, Error, MapAccess, SeqAccess, Visitor};
    use std::cell::RefCell;
    use std::fmt;

    /// Visits a value at `path`; the first duplicate's path lands in `found`.
    struct Unique<'a> {
        path: String,
        found: &'a RefCell<Option<String>>,
    }
    impl<'de> DeserializeSeed<'de> for Unique<'_> {
        type Value = ();
        fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<(), D::Error> {
            deserializer.deserialize_any(self)
        }
    }
    impl<'de> Visitor<'de> for Unique<'_> {
        type Value = ();
        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            f.write_str("any JSON value")
        }
        fn visit_bool<E>(self, _: bool) -> Result<(), E> {
            Ok(())
        }
        fn visit_i64<E>(self, _: i64) -> Result<(), E> {
            Ok(())
        }
        fn visit_u64<E>(self, _: u64) -> Result<(), E> {
            Ok(())
        }
        fn visit_f64<E>(self, _: f64) -> Result<(), E> {
            Ok(())
        }
        fn visit_str<E>(self, _: &str) -> Result<(), E> {
            Ok(())
        }
        fn visit_unit<E>(self) -> Result<(), E> {
            Ok(())
        }
        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
            let mut index = 0;
            loop {
                let element = Unique {
                    path: format!("{}[{index}]", self.path),
                    found: self.found,
                };
                if seq.next_element_seed(element)?.is_none() {
                    return Ok(());
                }
                index += 1;
            }
        }
        fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<(), A::Error> {
            let mut keys = std::collections::HashSet::new();
            while let Some(key) = map.next_key::<String>()? {
                let path = if self.path.is_empty() {
                    key.clone()
                } else {
                    format!("{}.{key}", self.path)
                };
                if !keys.insert(key) {
                    *self.found.borrow_mut() = Some(path);
                    return Err(A::Error::custom("duplicate key"));
                }
                map.next_value_seed(Unique {
                    path,
                    found: self.found,
                })?;
            }
            Ok(())
        }
    }

    let found = RefCell::new(None);
    let mut deserializer = serde_json::Deserializer::from_str(text);
    let walked = Unique {
        path: String::new(),
        found: &found,
    }
    .deserialize(&mut deserializer);
    match (walked, found.into_inner()) {
        (Err(_), Some(path)) => Err(ConfigError::new(
            path,
            "given twice in one object: keep one (JSON would silently use the last)",
        )),
        // The text already parsed as a `Value`, so nothing else can go wrong here.
        _ => Ok(()),
    }
}

/// Sets the dotted `path` (e.g. `appo.bandit.lambda`) in `config`, creating objects.
pub fn set_path(config: &mut serde_json::Value, path: &str, value: serde_json::Value) {
    let empty = || serde_json::Value::Object(Default::default());
    let mut node = config;
    let mut parts = path.split('.').peekable();
    while let Some(part) = parts.next() {
        if !node.is_object() {
            *node = empty();
        }
        let map = node.as_object_mut().expect("made an object");
        if parts.peek().is_none() {
            map.insert(part.to_string(), value);
            return;
        }
        node = map.entry(part.to_string()).or_insert_with(empty);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Inner {
        beams: u32,
    }

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Outer {
        sonar: Inner,
    }

    #[test]
    fn unknown_nested_field_is_named() {
        let err = from_str::<Outer>(r#"{"sonar": {"beams": 3, "bems": 4}}"#).unwrap_err();
        assert_eq!(err.path, "sonar.bems");
        assert!(err.message.contains("unknown field `bems`"), "{err}");
    }

    #[test]
    fn wrong_type_is_named() {
        let err = from_str::<Outer>(r#"{"sonar": {"beams": "many"}}"#).unwrap_err();
        assert_eq!(err.path, "sonar.beams");
    }

    #[test]
    fn duplicate_keys_and_a_bom_are_refused_with_the_path() {
        let err = from_str::<Outer>(r#"{"sonar": {"beams": 3, "beams": 4}}"#).unwrap_err();
        assert_eq!(err.path, "sonar.beams");
        assert!(err.message.contains("twice"), "{err}");
        let err =
            from_str::<serde_json::Value>(r#"{"grid": {}, "v": [{"a": 1, "a": 2}]}"#).unwrap_err();
        assert_eq!(err.path, "v[0].a");
        let err = from_str::<serde_json::Value>(r#"{"grid": {}, "grid": {}}"#).unwrap_err();
        assert_eq!(err.path, "grid");
        let err = from_str::<Outer>("\u{feff}{}").unwrap_err();
        assert!(err.message.contains("byte-order mark"), "{err}");
        // The same key in two objects is fine.
        from_str::<serde_json::Value>(r#"{"a": {"k": 1}, "b": {"k": 2}}"#).unwrap();
    }

    #[test]
    fn within_prefixes_the_path() {
        let err = ConfigError::new("beams", "must be positive").within("sonar");
        assert_eq!(err.to_string(), "sonar.beams: must be positive");
    }
}
