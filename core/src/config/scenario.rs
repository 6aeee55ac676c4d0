//! Scenarios as TOML: the file format, the built-in scenarios, `--set` overrides.

use super::{Config, ConfigError};
use std::fmt;
use std::path::Path;

impl ConfigError {
    fn new(source_name: &str, detail: impl Into<String>) -> Self {
        ConfigError { source_name: source_name.to_string(), detail: detail.into() }
    }
}

/// The built-in scenarios, as complete commented TOML files (the single source of truth).
pub const BUILTIN_SCENARIOS: &[(&str, &str)] = &[
    ("paper-lab", include_str!("../../../fixtures/paper-lab.toml")),
    ("paper-sim", include_str!("../../../fixtures/paper-sim.toml")),
];

/// The scenario used when none is named.
pub const DEFAULT_SCENARIO: &str = "paper-lab";

/// Where a scenario comes from: a built-in name or a file.
pub fn load(name_or_file: &str, overrides: &[String]) -> Result<Config, ConfigError> {
    let (source, text) = scenario_text(name_or_file)?;
    from_toml_str(&source, &text, overrides)
}

/// The text of a built-in scenario or of a file, with the name to report errors against.
pub fn scenario_text(name_or_file: &str) -> Result<(String, String), ConfigError> {
    if let Some((_, text)) = BUILTIN_SCENARIOS.iter().find(|(n, _)| *n == name_or_file) {
        return Ok((name_or_file.to_string(), text.to_string()));
    }
    let looks_like_file = name_or_file.ends_with(".toml") || name_or_file.contains('/');
    if !looks_like_file {
        return Err(ConfigError::new(
            name_or_file,
            format!("unknown scenario; built-in scenarios are {}, or give a .toml file", builtin_names()),
        ));
    }
    let path = Path::new(name_or_file);
    let text = std::fs::read_to_string(path).map_err(|e| {
        ConfigError::new(name_or_file, format!("cannot read scenario file: {}", io_reason(&e)))
    })?;
    Ok((name_or_file.to_string(), text))
}

fn io_reason(e: &std::io::Error) -> String {
    match e.kind() {
        std::io::ErrorKind::NotFound => "no such file".to_string(),
        std::io::ErrorKind::InvalidData => "not UTF-8 text".to_string(),
        _ => e.to_string(),
    }
}

fn builtin_names() -> String {
    BUILTIN_SCENARIOS.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ")
}

/// Parses, overrides and validates a scenario given as TOML text.
pub fn from_toml_str(source: &str, text: &str, overrides: &[String]) -> Result<Config, ConfigError> {
    let mut table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
        ConfigError::new(source, format!("not a valid TOML scenario: {}", one_line(&e, text)))
    })?;
    for o in overrides {
        apply_override(&mut table, o)?;
    }
    let config = Config::deserialize_table(table).map_err(|detail| ConfigError::new(source, detail))?;
    config.validate().map_err(|detail| ConfigError::new(source, detail))?;
    Ok(config)
}

fn one_line_message(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn one_line(e: &toml::de::Error, text: &str) -> String {
    let msg = one_line_message(e.message());
    match e.span() {
        Some(span) => {
            let line = text[..span.start.min(text.len())].matches('\n').count() + 1;
            format!("line {line}: {msg}")
        }
        None => msg,
    }
}

/// Applies `section.key=value` (array elements by 0-based index: `robots.0.initial=[0,0,0]`).
/// The value is TOML (`0.5`, `true`, `[1, 2, 3]`, `"text"`); a bare word is taken as a string.
pub fn apply_override(table: &mut toml::Table, assignment: &str) -> Result<(), ConfigError> {
    let src = format!("--set {assignment}");
    let (key, raw) = assignment
        .split_once('=')
        .ok_or_else(|| ConfigError::new(&src, "expected KEY=VALUE, for example controller.v0=1e-4"))?;
    let key = key.trim();
    let value: toml::Value = match format!("v = {raw}").parse::<toml::Table>() {
        Ok(mut t) => t.remove("v").expect("parsed key"),
        Err(_) => toml::Value::String(raw.trim().to_string()),
    };
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(ConfigError::new(&src, "the key must be dotted names like controller.kv"));
    }
    let mut node: &mut toml::Value = table.get_mut(parts[0]).ok_or_else(|| {
        ConfigError::new(&src, format!("unknown section `{}`; sections are {}", parts[0], SECTIONS))
    })?;
    for (i, part) in parts.iter().enumerate().skip(1) {
        let path = parts[..i].join(".");
        node = match node {
            toml::Value::Table(t) => {
                if !t.contains_key(*part) {
                    let known: Vec<&str> = t.keys().map(String::as_str).collect();
                    return Err(ConfigError::new(
                        &src,
                        format!("unknown key `{part}` in `{path}`; keys are {}", known.join(", ")),
                    ));
                }
                t.get_mut(*part).expect("checked")
            }
            toml::Value::Array(a) => {
                let len = a.len();
                let idx: usize = part.parse().ok().filter(|i| *i < len).ok_or_else(|| {
                    ConfigError::new(&src, format!("`{path}` is a list; index it with 0..{len}"))
                })?;
                &mut a[idx]
            }
            _ => return Err(ConfigError::new(&src, format!("`{path}` is a value, not a section"))),
        };
    }
    *node = value;
    Ok(())
}

const SECTIONS: &str = "name, run, controller, delays, path, robots, cameras, world, estimator";

impl Config {
    /// Deserializes a TOML table (no validation; see [`Config::validate`]). The error names
    /// the key: `controller.kv: invalid type: string "fast", expected f64`.
    pub fn deserialize_table(table: toml::Table) -> Result<Config, String> {
        serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(|e| {
            let path = e.path().to_string();
            let msg = one_line_message(e.inner().message());
            if path.is_empty() || path == "." {
                msg
            } else {
                format!("{path}: {msg}")
            }
        })
    }

    /// The effective configuration as TOML text.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("config serializes")
    }
}

impl fmt::Display for Config {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lab() -> String {
        BUILTIN_SCENARIOS[0].1.to_string()
    }

    fn err(text: &str, overrides: &[&str]) -> String {
        let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
        from_toml_str("s.toml", text, &o).unwrap_err().to_string()
    }

    #[test]
    fn builtins_load_and_validate() {
        for (name, _) in BUILTIN_SCENARIOS {
            let c = load(name, &[]).unwrap();
            assert_eq!(&c.name, name);
            assert_eq!(c.controller.kv, 0.8);
            assert_eq!(c.controller.kw, 0.05);
            assert_eq!(c.controller.v0, 1e-4);
            assert_eq!(c.duration_ns(), 65_000_000_000);
            assert_eq!(c.robots[0].initial, [-2.70, -0.21, 0.0]);
        }
    }

    #[test]
    fn override_sets_a_key() {
        let c = load(
            "paper-sim",
            &["controller.v0=2e-4".into(), "run.duration=5".into(), "robots.1.lateral=0.5".into()],
        )
        .unwrap();
        assert_eq!(c.controller.v0, 2e-4);
        assert_eq!(c.duration_ns(), 5_000_000_000);
        assert_eq!(c.robots[1].lateral, 0.5);
    }

    #[test]
    fn every_bad_input_is_one_line_naming_the_key() {
        let cases: &[(&[&str], &str)] = &[
            (&["controller.kv=0"], "controller.kv: must be > 0"),
            (&["controller.kw=-1"], "controller.kw: must be > 0"),
            (&["controller.v0=0"], "controller.v0: must be > 0"),
            (&["controller.t_min=6"], "t_min must be ≤ t_max"),
            (&["controller.t_max=0.015"], "off the Δ grid"),
            (&["run.duration=1.005"], "run.duration"),
            (&["controller.kv=\"fast\""], "invalid type"),
            (&["controller.kvv=1"], "unknown key `kvv`"),
            (&["robots.0.initial=[50.0, 50.0, 0.0]"], "outside every camera"),
            (&["path.segments=[]"], "path is empty"),
            (&["robots.0.lateral=nan"], "robots.0.lateral: must be a finite number"),
            (&["path.start=[0.0, inf, 0.0]"], "path.start.1: must be a finite number"),
            (&["robots.0.behind=1e300"], "robots.0.behind: at most 1000 m"),
            (&["nope.x=1"], "unknown section"),
        ];
        for (set, want) in cases {
            let msg = err(&lab(), set);
            assert!(msg.contains(want), "{set:?}: {msg}");
            assert!(!msg.contains('\n'), "{set:?}: not one line: {msg}");
        }
    }

    #[test]
    fn unknown_keys_and_bad_toml_are_rejected() {
        let text = lab().replace("[controller]", "[controller]\nturbo = true");
        assert!(err(&text, &[]).contains("unknown field `turbo`"));
        let msg = err("this is = = not toml", &[]);
        assert!(msg.starts_with("s.toml: not a valid TOML scenario: line 1"), "{msg}");
        assert!(load("nonexistent-scenario", &[]).unwrap_err().to_string().contains("unknown scenario"));
        assert!(load("/no/such/file.toml", &[]).unwrap_err().to_string().contains("no such file"));
    }
}
