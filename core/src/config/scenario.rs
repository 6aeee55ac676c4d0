//! Scenarios as TOML: the file format, the built-in scenarios, `--set` overrides.

use super::limits::MAX_SCENARIO_BYTES;
use super::{Config, ConfigError, Invalid};
use std::fmt;
use std::io::Read;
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
    ("field-loopback", include_str!("../../../fixtures/field-loopback.toml")),
    ("ros2-loopback", include_str!("../../../fixtures/ros2-loopback.toml")),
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
    let text =
        read_capped(Path::new(name_or_file)).map_err(|detail| ConfigError::new(name_or_file, detail))?;
    Ok((name_or_file.to_string(), text))
}

/// Reads at most [`MAX_SCENARIO_BYTES`] + 1 bytes, so an endless file (`/dev/zero`, a
/// FIFO) is refused without being read whole.
fn read_capped(path: &Path) -> Result<String, String> {
    let cannot = |e: std::io::Error| format!("cannot read scenario file: {}", io_reason(&e));
    let file = std::fs::File::open(path).map_err(cannot)?;
    let mut bytes = Vec::new();
    file.take(MAX_SCENARIO_BYTES + 1).read_to_end(&mut bytes).map_err(cannot)?;
    if bytes.len() as u64 > MAX_SCENARIO_BYTES {
        return Err(format!(
            "scenario file is larger than {MAX_SCENARIO_BYTES} bytes (the scenario size limit)"
        ));
    }
    String::from_utf8(bytes).map_err(|_| "cannot read scenario file: not UTF-8 text".to_string())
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
    let table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
        ConfigError::new(source, format!("not a valid TOML scenario: {}", one_line(&e, text)))
    })?;
    from_table(source, table, overrides)
}

/// Overrides, deserializes and validates a scenario table. An invalid value is blamed on
/// the `--set` that caused it (the one naming its key, or else the one without which the
/// scenario is valid), and otherwise on `source`.
pub fn from_table(source: &str, table: toml::Table, overrides: &[String]) -> Result<Config, ConfigError> {
    let invalid = match build(table.clone(), overrides)? {
        Ok(config) => return Ok(config),
        Err(invalid) => invalid,
    };
    let named = overrides.iter().find(|o| {
        let key = override_key(o);
        invalid.key == key || invalid.key.starts_with(&format!("{key}."))
    });
    if let Some(o) = named.filter(|o| override_key(o) == invalid.key) {
        return Err(ConfigError::new(&format!("--set {o}"), invalid.problem));
    }
    let culprit = named.or_else(|| {
        (0..overrides.len()).map(|i| &overrides[i]).find(|o| {
            let others: Vec<String> = overrides.iter().filter(|x| x != o).cloned().collect();
            matches!(build(table.clone(), &others), Ok(Ok(_)))
        })
    });
    match culprit {
        Some(o) => Err(ConfigError::new(&format!("--set {o}"), invalid.to_string())),
        None => Err(ConfigError::new(source, invalid.to_string())),
    }
}

/// Applies the overrides (an error there is final) and builds the config (an invalid
/// value is returned for [`from_table`] to blame).
fn build(mut table: toml::Table, overrides: &[String]) -> Result<Result<Config, Invalid>, ConfigError> {
    for o in overrides {
        apply_override(&mut table, o)?;
    }
    Ok(Config::from_table_unchecked(table).and_then(|c| c.validate().map(|()| c)))
}

/// The dotted key of a `KEY=VALUE` override.
fn override_key(assignment: &str) -> &str {
    assignment.split_once('=').map_or(assignment, |(k, _)| k).trim()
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
                let optional =
                    OPTIONAL_KEYS.iter().find(|(section, _)| *section == path).map_or(&[][..], |o| o.1);
                // A key whose absence means its default is written when set.
                if !t.contains_key(*part) && i + 1 == parts.len() && optional.contains(part) {
                    t.insert(part.to_string(), value);
                    return Ok(());
                }
                if !t.contains_key(*part) {
                    let mut known: Vec<&str> = t.keys().map(String::as_str).collect();
                    known.extend(optional.iter().filter(|k| !t.contains_key(**k)));
                    known.sort_unstable();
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

/// Keys a section may lack (its default then applies), so a table made from a config
/// does not list them: `--set` may still give them.
const OPTIONAL_KEYS: &[(&str, &[&str])] = &[
    ("world", &["gain", "sensor_delay_max", "network_delay_max", "uplink_loss", "downlink_loss"]),
    ("safety", &["arena"]),
];

const SECTIONS: &str = "name, run, controller, delays, path, robots, cameras, world, estimator, field";

impl Config {
    /// Deserializes a TOML table without validating it (see [`Config::validate`]); the
    /// error names the key, and says serde's type names in words (`controller.kv: invalid
    /// type: string "fast", expected a number`, not `expected f64`).
    fn from_table_unchecked(table: toml::Table) -> Result<Config, Invalid> {
        serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(|e| {
            let path = e.path().to_string();
            let key = if path == "." { String::new() } else { path };
            let problem = one_line_message(e.inner().message())
                .replace("expected f64", "expected a number")
                .replace("expected u64", "expected a whole number ≥ 0");
            Invalid { key, problem }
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
    fn field_loopback_is_paper_lab_with_devices_on_loopback() {
        let lab = load("paper-lab", &[]).unwrap();
        let field = load("field-loopback", &[]).unwrap();
        let f = field.field.clone().expect("a [field] section");
        assert_eq!(Config { name: lab.name.clone(), field: None, ..field }, lab);
        assert!(f.centre_addr().ip().is_loopback());
        assert!(f.devices().iter().all(|(_, a)| a.ip().is_loopback()));
        assert_eq!(f.devices().len(), lab.cameras.len() + lab.robots.len());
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
            (&["controller.kv=0"], "--set controller.kv=0: must be > 0"),
            (&["controller.kw=-1"], "--set controller.kw=-1: must be > 0"),
            (&["controller.v0=0"], "--set controller.v0=0: must be > 0"),
            (&["controller.t_min=6"], "t_min must be ≤ t_max"),
            (&["controller.t_max=0.015"], "off the Δ grid"),
            (&["run.duration=1.005"], "--set run.duration=1.005: 1.005 s is off the Δ grid"),
            (&["controller.kv=\"fast\""], "invalid type"),
            (&["controller.kvv=1"], "unknown key `kvv`"),
            (&["robots.0.initial=[50.0, 50.0, 0.0]"], "outside every camera"),
            (&["path.segments=[]"], "path is empty"),
            (&["robots.0.lateral=nan"], "--set robots.0.lateral=nan: must be a finite number"),
            (
                &["path.start=[0.0, inf, 0.0]"],
                "--set path.start=[0.0, inf, 0.0]: path.start.1: must be a finite number",
            ),
            (&["robots.0.behind=1e300"], "--set robots.0.behind=1e300: must be at most 1000 m"),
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

    #[test]
    fn limits_name_the_key_the_value_and_the_limit() {
        let robot = "{initial = [-2.7, -0.21, 0.0], behind = 1.0, lateral = 0.0}";
        let robots = |n: usize| format!("robots=[{}]", vec![robot; n].join(", "));
        let camera = "{x_min = -3.0, x_max = 3.0, y_min = -3.0, y_max = 3.0}";
        let cameras = format!("cameras=[{}]", vec![camera; 65].join(", "));
        let eleven = robots(11);
        let ten = robots(10);
        let cases: &[(&[&str], &str)] = &[
            (
                &["run.duration=1e9"],
                "--set run.duration=1e9: must be at most 3600 s (the run length \
                limit), got 1e9",
            ),
            (
                &["run.delta=1e-6"],
                "--set run.delta=1e-6: must be at least 0.001 s (the finest grid), got \
                1e-6",
            ),
            (
                &["run.delta=0.001", "run.duration=3600"],
                "--set run.duration=3600: 3600 s at run.delta = 0.001 s is 3600000 grid \
                    instants; at most 360000 (the grid size limit)",
            ),
            (
                &["controller.kv=1e308"],
                "--set controller.kv=1e308: must be at most 1000 1/s (the gain \
                limit), got 1e308",
            ),
            (
                &["world.noise_xy=1e160"],
                "--set world.noise_xy=1e160: must be at most 100 m (the noise \
                limit), got 1e160",
            ),
            (
                &["path.speed=1e160"],
                "--set path.speed=1e160: must be at most 100 m/s (the speed limit), \
                got 1e160",
            ),
            (
                &["robots.0.initial=[1e300, 0.0, 0.0]"],
                "robots.0.initial.0: must be within ±1000000 m (the \
                arena limit), got 1e300",
            ),
            (&[&eleven], "]: 11 robots; at most 10 (the robots limit)"),
            (&[&cameras], "]: 65 cameras; at most 64 (the cameras limit)"),
            // 10 robots × 360 000 instants = 3.6e6 > 3 × 360 000.
            (
                &[&ten, "run.duration=3600"],
                "--set run.duration=3600: 10 robots × 360000 grid instants = 3600000; at \
                    most 1080000 robot-instants (the run size limit)",
            ),
        ];
        for (set, want) in cases {
            let msg = err(&lab(), set);
            assert!(msg.contains(want), "{set:?}: {msg}");
            assert!(!msg.contains('\n'), "{set:?}: not one line: {msg}");
        }
        // Just inside the limits: one hour at Δ = 10 ms, 10 robots for 1080 s.
        load("paper-lab", &["run.duration=3600".into()]).unwrap();
        load("paper-lab", &[ten.clone(), "run.duration=1080".into()]).unwrap();
    }

    #[test]
    fn an_invalid_value_is_blamed_on_the_set_that_caused_it() {
        // 65 s is not a multiple of 3 ms: the cause is run.delta, the key that was set.
        let msg = err(&lab(), &["controller.v0=2e-4", "run.delta=0.003"]);
        assert!(msg.starts_with("--set run.delta=0.003: run.duration: 65 s is off the Δ grid"), "{msg}");
        // A wrong type: the --set, in words.
        let msg = err(&lab(), &["controller.kv=abc"]);
        assert_eq!(msg, "--set controller.kv=abc: invalid type: string \"abc\", expected a number");
        // A problem of the file itself stays the file's.
        let text = lab().replace("duration = 65.0", "duration = 1.005");
        assert_ne!(text, lab());
        let msg = err(&text, &["controller.v0=2e-4"]);
        assert!(msg.starts_with("s.toml: run.duration: 1.005 s is off the Δ grid"), "{msg}");
    }

    #[test]
    fn every_u64_seed_is_accepted_and_round_trips() {
        for seed in [0, i64::MAX as u64, i64::MAX as u64 + 1, u64::MAX] {
            let c = load("paper-lab", &[format!("run.seed={seed}")]).unwrap();
            assert_eq!(c.run.seed, seed);
            assert_eq!(from_toml_str("t", &c.to_toml(), &[]).unwrap(), c);
            let json: Config = serde_json::from_str(&serde_json::to_string(&c).unwrap()).unwrap();
            assert_eq!(json, c);
        }
        for bad in ["run.seed=-1", "run.seed=18446744073709551616", "run.seed=1.5"] {
            let msg = err(&lab(), &[bad]);
            assert!(msg.starts_with(&format!("--set {bad}: ")) && msg.contains("a whole number"), "{msg}");
        }
    }

    #[test]
    fn a_scenario_file_is_read_only_up_to_the_size_limit() {
        let dir = tempfile::tempdir().unwrap();
        let limit = super::MAX_SCENARIO_BYTES as usize;
        let mut text = lab();
        text.push_str(&format!("#{}\n", "x".repeat(limit - text.len() - 2)));
        assert_eq!(text.len(), limit);
        let at = dir.path().join("at.toml");
        std::fs::write(&at, &text).unwrap();
        assert_eq!(load(at.to_str().unwrap(), &[]).unwrap(), load("paper-lab", &[]).unwrap());
        let over = dir.path().join("over.toml");
        std::fs::write(&over, format!("{text} ")).unwrap();
        let msg = load(over.to_str().unwrap(), &[]).unwrap_err().to_string();
        assert!(
            msg.ends_with("over.toml: scenario file is larger than 1048576 bytes (the scenario size limit)"),
            "{msg}"
        );
    }
}
