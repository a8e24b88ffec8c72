//! `section.key=value` overrides of a training configuration (`train --set`), applied to the
//! TOML text before it is parsed, so an override is typed and checked exactly like the file.

use std::path::Path;
use std::str::FromStr;

use crate::config::{ConfigError, TrainConfig};

/// One override: a dotted key path and the TOML value to put there.
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    /// `["schedule", "learning_rate"]` for `schedule.learning_rate=1e-4`.
    keys: Vec<String>,
    /// The value: the right-hand side read as TOML (`1e-4`, `true`, `[1, 2]`, `"x"`), or as a
    /// plain string when it is not TOML (`data.root=runs/world`), so paths need no quotes.
    value: toml::Value,
}

/// A `--set` argument that is not `section.key=value`.
#[derive(Debug, thiserror::Error)]
#[error("`{arg}`: {problem} (expected section.key=value, e.g. schedule.learning_rate=1e-4)")]
pub struct OverrideError {
    arg: String,
    problem: &'static str,
}

impl FromStr for Override {
    type Err = OverrideError;

    fn from_str(arg: &str) -> Result<Self, Self::Err> {
        let bad = |problem| OverrideError {
            arg: arg.to_string(),
            problem,
        };
        let (path, rhs) = arg.split_once('=').ok_or_else(|| bad("no `=`"))?;
        let keys: Vec<String> = path.trim().split('.').map(str::to_string).collect();
        if keys.iter().any(|k| k.is_empty()) {
            return Err(bad("an empty key"));
        }
        let rhs = rhs.trim();
        let value = toml::from_str::<toml::Table>(&format!("v = {rhs}"))
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| toml::Value::String(rhs.to_string()));
        Ok(Self { keys, value })
    }
}

impl std::fmt::Display for Override {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}={}", self.keys.join("."), self.value)
    }
}

impl Override {
    /// Puts the value into `table`, making the sections on the way.
    fn apply(&self, table: &mut toml::Table) -> Result<(), String> {
        let (last, sections) = self.keys.split_last().ok_or("an empty key")?;
        let mut at = table;
        for (i, key) in sections.iter().enumerate() {
            let entry = at
                .entry(key.clone())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            at = entry.as_table_mut().ok_or_else(|| {
                format!("`{}` is a value, not a section", self.keys[..=i].join("."))
            })?;
        }
        at.insert(last.clone(), self.value.clone());
        Ok(())
    }
}

impl TrainConfig {
    /// Parses TOML text with `overrides` applied in order, then checks the result as
    /// [`TrainConfig::from_toml_str`] does. Errors name `origin` and the overrides; an unknown
    /// key or a value of the wrong type is refused like one in the file.
    pub fn from_toml_str_with(
        text: &str,
        origin: &Path,
        overrides: &[Override],
    ) -> crate::config::Result<Self> {
        if overrides.is_empty() {
            return Self::from_toml_str(text, origin);
        }
        let mut table: toml::Table = toml::from_str(text).map_err(|source| ConfigError::Parse {
            path: origin.to_path_buf(),
            source: Box::new(source),
        })?;
        for o in overrides {
            o.apply(&mut table)
                .map_err(|problem| ConfigError::Invalid {
                    origin: format!("{} with --set {o}", origin.display()),
                    field: "--set",
                    problem,
                })?;
        }
        let listed: Vec<String> = overrides.iter().map(|o| format!("--set {o}")).collect();
        let text = toml::to_string(&table).map_err(|source| ConfigError::Write {
            name: origin.display().to_string(),
            source,
        })?;
        let origin = format!("{} with {}", origin.display(), listed.join(" "));
        Self::from_toml_str(&text, Path::new(&origin))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const BASE: &str = "name = \"x\"\n[schedule]\nlearning_rate = 5e-4\n";

    fn with(sets: &[&str]) -> crate::config::Result<TrainConfig> {
        let sets: Vec<Override> = sets.iter().map(|s| s.parse().unwrap()).collect();
        TrainConfig::from_toml_str_with(BASE, Path::new("base.toml"), &sets)
    }

    #[test]
    fn overrides_are_typed_and_replace_the_file() {
        let c = with(&["schedule.learning_rate=1e-4", "run.seed=7", "name=renamed"]).unwrap();
        assert_eq!(c.schedule.learning_rate, 1e-4);
        assert_eq!(c.run.seed, 7);
        assert_eq!(c.name, "renamed");
        // A section the file does not have is made; a plain word is a string.
        let c = with(&["model.base_width=32", "data.root=some/folder"]).unwrap();
        assert_eq!(c.model.base_width, 32);
        assert_eq!(c.data.root, std::path::PathBuf::from("some/folder"));
        // Later overrides win.
        assert_eq!(with(&["run.seed=1", "run.seed=2"]).unwrap().run.seed, 2);
    }

    #[test]
    fn bad_overrides_are_refused_with_the_key() {
        for (set, needle) in [
            ("schedule.learning_rat=1", "learning_rat"),
            ("run.seed=abc", "run.seed"),
            ("schedule.learning_rate.x=1", "schedule.learning_rate"),
            ("model.base_width=0", "base_width"),
        ] {
            let err = with(&[set]).unwrap_err().to_string();
            assert!(err.contains(needle), "{set}: {err}");
            assert!(err.contains("--set"), "{set}: {err}");
        }
        for arg in ["no_equals", "a..b=1", "=1"] {
            assert!(arg.parse::<Override>().is_err(), "{arg}");
        }
    }
}
