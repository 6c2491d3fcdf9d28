//! TOML configuration through serde, with errors that name the file, line, key and problem, and
//! [`FileError`], the one error type for every file Strata reads (manifests, process configs,
//! worlds, maps, benchmark scenarios, recorded runs).
//!
//! Every config struct uses `#[serde(deny_unknown_fields)]`, so a misspelt key is an error, not a
//! silently ignored setting.

use std::fmt;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

/// A file could not be read, or did not match its format or schema.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub struct FileError {
    /// The file (or a description of the source, such as `process 'sim' config`).
    pub file: PathBuf,
    /// 1-based line of the problem, when known.
    pub line: Option<usize>,
    /// Dotted key path of the problem (`process[2].restart`), when known.
    pub key: Option<String>,
    /// What was wrong.
    pub message: String,
}

impl fmt::Display for FileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let Some(line) = self.line {
            write!(f, ":{line}")?;
        }
        if let Some(key) = &self.key {
            write!(f, ": key `{key}`")?;
        }
        write!(f, ": {}", self.message)
    }
}

impl FileError {
    /// An error about `file` with no position.
    pub fn new(file: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Self {
            file: file.into(),
            line: None,
            key: None,
            message: message.into(),
        }
    }

    /// An error about `file` at `line`, when known.
    pub fn at(file: impl Into<PathBuf>, line: Option<usize>, message: impl Into<String>) -> Self {
        Self {
            line,
            ..Self::new(file, message)
        }
    }

    /// The same error at `line`.
    pub fn at_line(mut self, line: usize) -> Self {
        self.line = Some(line);
        self
    }

    /// The same error about `key`.
    pub fn at_key(mut self, key: impl Into<String>) -> Self {
        self.key = Some(key.into());
        self
    }
}

/// 1-based line number of byte `offset` in `text`.
pub fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

/// Parses `text` (the contents of `file`) as a `T`.
pub fn from_str<T: DeserializeOwned>(file: &Path, text: &str) -> Result<T, FileError> {
    let deserializer = toml::de::Deserializer::parse(text).map_err(|e| {
        let mut err = FileError::new(file, e.message().trim().to_string());
        if let Some(span) = e.span() {
            err = err.at_line(line_of(text, span.start));
        }
        err
    })?;
    serde_path_to_error::deserialize(deserializer).map_err(|e| {
        let key = e.path().to_string();
        let inner = e.into_inner();
        let mut err = FileError::new(file, inner.message().trim().to_string());
        if let Some(span) = inner.span() {
            err = err.at_line(line_of(text, span.start));
        }
        if key != "." && !key.is_empty() {
            err = err.at_key(key);
        }
        err
    })
}

/// Reads and parses the TOML file at `path` as a `T`.
pub fn load<T: DeserializeOwned>(path: &Path) -> Result<T, FileError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| FileError::new(path, format!("cannot read: {e}")))?;
    from_str(path, &text)
}

/// Converts an already-parsed TOML table (an inline `config` table of a manifest) into a `T`.
///
/// `source` names where the table came from; `line` is the line where it starts.
pub fn from_table<T: DeserializeOwned>(
    source: &Path,
    line: Option<usize>,
    key_prefix: &str,
    table: &toml::Table,
) -> Result<T, FileError> {
    let value = toml::Value::Table(table.clone());
    serde_path_to_error::deserialize(value).map_err(|e| {
        let path = e.path().to_string();
        let key = if path == "." || path.is_empty() {
            key_prefix.to_string()
        } else {
            format!("{key_prefix}.{path}")
        };
        let mut err = FileError::new(source, e.into_inner().message().trim().to_string());
        err.line = line;
        err.at_key(key)
    })
}

/// Checks that every `(key, value)` is a finite number greater than 0.
pub fn positive(values: &[(&str, f64)]) -> Result<(), String> {
    match values.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
        Some((key, _)) => Err(format!("{key} must be a finite number greater than 0")),
        None => Ok(()),
    }
}

/// Checks that every `(key, value)` is a finite number ≥ 0.
pub fn non_negative(values: &[(&str, f64)]) -> Result<(), String> {
    match values.iter().find(|(_, v)| !(v.is_finite() && *v >= 0.0)) {
        Some((key, _)) => Err(format!("{key} must be a finite number ≥ 0")),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Deserialize, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct Inner {
        rate_hz: f64,
    }

    #[derive(Debug, Deserialize, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct Outer {
        name: String,
        inner: Inner,
    }

    #[track_caller]
    fn check_err(text: &str, line: Option<usize>, key: Option<&str>, message_part: &str) {
        let err = from_str::<Outer>(Path::new("x.toml"), text).unwrap_err();
        assert_eq!(err.line, line, "{err}");
        assert_eq!(err.key.as_deref(), key, "{err}");
        assert!(err.message.contains(message_part), "{err}");
        assert!(err.to_string().starts_with("x.toml"), "{err}");
    }

    #[test]
    fn good_config_parses() {
        let cfg: Outer = from_str(Path::new("x"), "name = 'a'\n[inner]\nrate_hz = 2.0\n").unwrap();
        assert_eq!(cfg.inner.rate_hz, 2.0);
    }

    #[test]
    fn unknown_key_names_line_and_key() {
        check_err(
            "name = 'a'\n[inner]\nrate_hz = 2.0\nrate = 3\n",
            Some(4),
            Some("inner.rate"),
            "unknown field `rate`",
        );
    }

    #[test]
    fn wrong_type_names_line_and_key() {
        check_err(
            "name = 'a'\n[inner]\nrate_hz = 'fast'\n",
            Some(3),
            Some("inner.rate_hz"),
            "invalid type",
        );
    }

    #[test]
    fn syntax_error_names_line() {
        check_err("name = 'a'\n[inner\n", Some(2), None, "");
    }

    #[test]
    fn missing_key_is_named() {
        check_err(
            "name = 'a'\n[inner]\n",
            Some(2),
            Some("inner"),
            "missing field `rate_hz`",
        );
    }

    #[test]
    fn missing_file_is_named() {
        let err = load::<Outer>(Path::new("/nonexistent/strata.toml")).unwrap_err();
        assert!(
            err.to_string().contains("/nonexistent/strata.toml"),
            "{err}"
        );
    }
}
