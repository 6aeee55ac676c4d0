//! The manifest `golden.toml`: its `[[golden]]` entries read and checked key by key, the
//! configuration and recording of each, the limits checked before any entry runs, and the
//! text of a new entry to append.

use super::GoldenError;
use crate::config::limits::{
    MAX_GOLDEN_ENTRIES, MAX_GOLDEN_FILE_BYTES, MAX_GOLDEN_ROBOT_TICKS, MAX_MANIFEST_BYTES,
};
use crate::config::{self, Config, BUILTIN_SCENARIOS};
use crate::Strategy;
use std::io::Read;
use std::path::{Component, Path, PathBuf};

/// The manifest's file name inside a golden directory.
pub const MANIFEST: &str = "golden.toml";

/// The keys an entry may have.
const KEYS: &[&str] = &["name", "scenario", "strategy", "seed", "set", "pins"];

/// Longest entry name: it is a file name (`NAME.mcap`), and a test case name in reports.
const MAX_NAME_CHARS: usize = 100;

/// One golden recording and how to make it again.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    /// The entry's name; its recording is `NAME.mcap` beside the manifest.
    pub name: String,
    /// A built-in scenario name, or a scenario file relative to the golden directory.
    pub scenario: String,
    /// The trigger strategy.
    pub strategy: Strategy,
    /// Overrides `run.seed` when given.
    pub seed: Option<u64>,
    /// `KEY=VALUE` overrides, applied as `--set` is, in order.
    pub set: Vec<String>,
    /// What the entry protects, in a sentence (shown when it fails).
    pub pins: String,
}

/// A golden directory's manifest.
#[derive(Debug, Clone, PartialEq)]
pub struct Manifest {
    /// The golden directory.
    pub dir: PathBuf,
    /// The manifest file (`DIR/golden.toml`).
    pub path: PathBuf,
    /// The entries, in manifest order.
    pub entries: Vec<Entry>,
}

impl Manifest {
    /// Reads `DIR/golden.toml` (at most [`MAX_MANIFEST_BYTES`]).
    pub fn load(dir: &Path) -> Result<Manifest, GoldenError> {
        let path = dir.join(MANIFEST);
        let text = read_manifest(&path)?;
        Manifest::parse(dir, &text)
    }

    /// Parses manifest text; errors name the entry and the key.
    pub fn parse(dir: &Path, text: &str) -> Result<Manifest, GoldenError> {
        let path = dir.join(MANIFEST);
        let bad = |detail: String| GoldenError::Manifest { path: path.clone(), detail };
        let table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            let line = e.span().map_or(String::new(), |s| {
                format!("line {}: ", text[..s.start.min(text.len())].matches('\n').count() + 1)
            });
            bad(format!(
                "not valid TOML: {line}{}",
                e.message().split_whitespace().collect::<Vec<_>>().join(" ")
            ))
        })?;
        if let Some(other) = table.keys().find(|k| *k != "golden") {
            return Err(bad(format!("unknown key `{other}`; the manifest holds only [[golden]] entries")));
        }
        let items = match table.get("golden") {
            None => &Vec::new(),
            Some(toml::Value::Array(a)) => a,
            Some(_) => return Err(bad("`golden` must be a list of [[golden]] entries".into())),
        };
        if items.len() > MAX_GOLDEN_ENTRIES {
            return Err(bad(format!(
                "{} entries; at most {MAX_GOLDEN_ENTRIES} (the golden entry limit)",
                items.len()
            )));
        }
        let mut entries: Vec<Entry> = Vec::new();
        for (i, item) in items.iter().enumerate() {
            let entry = parse_entry(&path, i, item)?;
            if let Some(j) = entries.iter().position(|e| e.name == entry.name) {
                let detail = format!("listed twice (entries #{} and #{})", j + 1, i + 1);
                return Err(entry_error(&path, &entry.name, "name", detail));
            }
            entries.push(entry);
        }
        Ok(Manifest { dir: dir.to_path_buf(), path, entries })
    }

    /// The entries named (all when `names` is empty), in manifest order.
    pub fn select(&self, names: &[String]) -> Result<Vec<&Entry>, GoldenError> {
        let bad = |detail: String| GoldenError::Manifest { path: self.path.clone(), detail };
        if self.entries.is_empty() {
            return Err(bad("lists no entries; add one with `formlog golden add`".into()));
        }
        if let Some(unknown) = names.iter().find(|n| !self.entries.iter().any(|e| &e.name == *n)) {
            let known: Vec<&str> = self.entries.iter().map(|e| e.name.as_str()).collect();
            return Err(bad(format!("--name {unknown}: no such entry; entries are {}", known.join(", "))));
        }
        Ok(self.entries.iter().filter(|e| names.is_empty() || names.contains(&e.name)).collect())
    }

    /// The entry's golden recording, `DIR/NAME.mcap`.
    pub fn recording(&self, entry: &Entry) -> PathBuf {
        self.dir.join(format!("{}.mcap", entry.name))
    }

    /// The entry's configuration: its scenario with its overrides and seed, validated.
    pub fn config(&self, entry: &Entry) -> Result<Config, GoldenError> {
        let mut overrides = entry.set.clone();
        if let Some(seed) = entry.seed {
            overrides.push(format!("run.seed={seed}"));
        }
        let source = if is_builtin(&entry.scenario) {
            entry.scenario.clone()
        } else {
            self.dir.join(&entry.scenario).to_string_lossy().into_owned()
        };
        config::load(&source, &overrides).map_err(|e| {
            let (key, detail) = match e.source_name.strip_prefix("--set ") {
                Some(s) if s.starts_with("run.seed=") && entry.seed.is_some() => ("seed", e.detail),
                Some(s) => ("set", format!("`{s}`: {}", e.detail)),
                None => ("scenario", e.to_string()),
            };
            entry_error(&self.path, &entry.name, key, detail)
        })
    }

    /// The configurations of `entries`, after the limits that bound a check: each
    /// scenario's own, the robot-instants of all of them together, and the size of each
    /// golden recording that exists. Nothing has run when this fails.
    pub fn plan(&self, entries: &[&Entry]) -> Result<Vec<Config>, GoldenError> {
        let configs = entries.iter().map(|e| self.config(e)).collect::<Result<Vec<_>, _>>()?;
        let total: u64 = configs.iter().map(Config::robot_ticks).sum();
        if total > MAX_GOLDEN_ROBOT_TICKS {
            return Err(GoldenError::Manifest {
                path: self.path.clone(),
                detail: format!(
                    "the entries chosen simulate {total} robot-instants together; at most \
                        {MAX_GOLDEN_ROBOT_TICKS} \
                     (the golden check limit); choose fewer with --name"
                ),
            });
        }
        for e in entries {
            let size = std::fs::metadata(self.recording(e)).map_or(0, |m| m.len());
            if size > MAX_GOLDEN_FILE_BYTES {
                let detail = format!(
                    "{} is {size} bytes; at most {MAX_GOLDEN_FILE_BYTES} (the golden recording size limit)",
                    self.recording(e).display()
                );
                return Err(entry_error(&self.path, &e.name, "name", detail));
            }
        }
        Ok(configs)
    }
}

/// True for a built-in scenario name (which a manifest's `scenario` may give instead of a file).
fn is_builtin(scenario: &str) -> bool {
    BUILTIN_SCENARIOS.iter().any(|(n, _)| *n == scenario)
}

fn entry_error(path: &Path, entry: &str, key: &str, detail: String) -> GoldenError {
    GoldenError::Entry { path: path.to_path_buf(), entry: entry.to_string(), key: key.into(), detail }
}

/// The text of the manifest at `path`, `None` when there is no such file (a golden
/// directory about to be started).
pub fn read_text(path: &Path) -> Result<Option<String>, GoldenError> {
    match read_manifest(path) {
        Err(_) if !path.exists() => Ok(None),
        other => other.map(Some),
    }
}

/// Reads at most [`MAX_MANIFEST_BYTES`] + 1 bytes, so an endless file is refused unread.
fn read_manifest(path: &Path) -> Result<String, GoldenError> {
    let bad = |detail: String| GoldenError::Manifest { path: path.to_path_buf(), detail };
    let file = std::fs::File::open(path).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => bad(format!(
            "no such file; a golden directory holds a {MANIFEST} (`formlog golden add DIR` starts one)"
        )),
        _ => bad(format!("cannot read: {e}")),
    })?;
    let mut bytes = Vec::new();
    file.take(MAX_MANIFEST_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| bad(format!("cannot read: {e}")))?;
    if bytes.len() as u64 > MAX_MANIFEST_BYTES {
        return Err(bad(format!("larger than {MAX_MANIFEST_BYTES} bytes (the manifest size limit)")));
    }
    String::from_utf8(bytes).map_err(|_| bad("not UTF-8 text".into()))
}

/// Entry `i` (0-based) of the manifest, every key checked.
fn parse_entry(path: &Path, i: usize, item: &toml::Value) -> Result<Entry, GoldenError> {
    let label = item.get("name").and_then(|n| n.as_str()).map_or(format!("#{}", i + 1), str::to_string);
    let bad = |key: &str, detail: String| entry_error(path, &label, key, detail);
    let table = item.as_table().ok_or_else(|| bad("golden", "must be a [[golden]] table".into()))?;
    if let Some(k) = table.keys().find(|k| !KEYS.contains(&k.as_str())) {
        return Err(bad(k, format!("unknown key; keys are {}", KEYS.join(", "))));
    }
    let text = |key: &str, required: bool| -> Result<Option<String>, GoldenError> {
        match table.get(key) {
            None if required => Err(bad(key, "missing; it is required".into())),
            None => Ok(None),
            Some(toml::Value::String(s)) => Ok(Some(s.clone())),
            Some(_) => Err(bad(key, "must be a string".into())),
        }
    };
    let name = text("name", true)?.unwrap_or_default();
    check_name(&name).map_err(|d| bad("name", d))?;
    let scenario = text("scenario", true)?.unwrap_or_default();
    if scenario.trim().is_empty() {
        return Err(bad("scenario", "must name a built-in scenario or a scenario file".into()));
    }
    let strategy: Strategy =
        text("strategy", true)?.unwrap_or_default().parse().map_err(|e| bad("strategy", format!("{e}")))?;
    let seed = table.get("seed").map(parse_seed).transpose().map_err(|d| bad("seed", d))?;
    let set = table.get("set").map(parse_set).transpose().map_err(|d| bad("set", d))?.unwrap_or_default();
    let pins = text("pins", false)?.unwrap_or_default();
    Ok(Entry { name, scenario, strategy, seed, set, pins })
}

/// A name is a plain file name: letters, digits, `.`, `_`, `-`, starting with a letter or digit.
fn check_name(name: &str) -> Result<(), String> {
    let ok_start = name.chars().next().is_some_and(|c| c.is_ascii_alphanumeric());
    let ok_chars = name.chars().all(|c| c.is_ascii_alphanumeric() || "._-".contains(c));
    if !ok_start || !ok_chars || name.chars().count() > MAX_NAME_CHARS {
        return Err(format!(
            "`{name}`: a name is 1 to {MAX_NAME_CHARS} letters, digits, `.`, `_` or `-`, \
                starting with a letter or digit"
        ));
    }
    Ok(())
}

fn parse_seed(v: &toml::Value) -> Result<u64, String> {
    let allowed = || format!("must be a whole number in 0..={} (a string above 2^63 - 1), got {v}", u64::MAX);
    match v {
        toml::Value::Integer(i) => u64::try_from(*i).map_err(|_| allowed()),
        toml::Value::String(s) => s.trim().parse().map_err(|_| allowed()),
        _ => Err(allowed()),
    }
}

fn parse_set(v: &toml::Value) -> Result<Vec<String>, String> {
    let allowed = "must be a list of \"KEY=VALUE\" strings, e.g. [\"controller.v0=2e-4\"]";
    let list = v.as_array().ok_or(allowed)?;
    list.iter()
        .map(|s| match s.as_str() {
            Some(s) if s.contains('=') => Ok(s.to_string()),
            _ => Err(format!("{allowed}; got {s}")),
        })
        .collect()
}

/// The manifest text with `entry` appended as a `[[golden]]` table. The result is parsed
/// again, so the text written is one the manifest reader accepts with the entry in it.
pub fn append(dir: &Path, text: &str, entry: &Entry) -> Result<String, GoldenError> {
    let before = Manifest::parse(dir, text)?;
    if before.entries.iter().any(|e| e.name == entry.name) {
        let detail =
            "already an entry; choose another name, or `formlog golden bless` to re-record it".into();
        return Err(entry_error(&before.path, &entry.name, "name", detail));
    }
    let mut out = text.to_string();
    if !out.is_empty() && !out.ends_with('\n') {
        out.push('\n');
    }
    out.push_str(&entry_toml(entry));
    let after = Manifest::parse(dir, &out)?;
    debug_assert_eq!(after.entries.last(), Some(entry), "an appended entry reads back as itself");
    Ok(out)
}

/// An entry as a `[[golden]]` table (strings quoted and escaped by the TOML writer).
fn entry_toml(e: &Entry) -> String {
    let q = |s: &str| toml::Value::String(s.to_string()).to_string();
    let mut out = format!("\n[[golden]]\nname = {}\nscenario = {}\n", q(&e.name), q(&e.scenario));
    out.push_str(&format!("strategy = {}\n", q(e.strategy.name())));
    match e.seed {
        Some(s) if i64::try_from(s).is_ok() => out.push_str(&format!("seed = {s}\n")),
        Some(s) => out.push_str(&format!("seed = {}\n", q(&s.to_string()))),
        None => {}
    }
    if !e.set.is_empty() {
        let items: Vec<String> = e.set.iter().map(|s| q(s)).collect();
        out.push_str(&format!("set = [{}]\n", items.join(", ")));
    }
    if !e.pins.is_empty() {
        out.push_str(&format!("pins = {}\n", q(&e.pins)));
    }
    out
}

/// How a manifest in `dir` refers to `scenario` given from the working directory: a
/// built-in name as it is, a file by its path relative to `dir`, so the directory can be
/// checked from anywhere.
pub fn scenario_reference(dir: &Path, scenario: &str) -> Result<String, String> {
    if is_builtin(scenario) {
        return Ok(scenario.to_string());
    }
    let file = std::fs::canonicalize(scenario).map_err(|e| format!("cannot open scenario file: {e}"))?;
    let dir = canonical_to_be(dir).map_err(|e| format!("cannot open the golden directory: {e}"))?;
    let (f, d): (Vec<Component>, Vec<Component>) = (file.components().collect(), dir.components().collect());
    let common = f.iter().zip(&d).take_while(|(a, b)| a == b).count();
    let mut rel = PathBuf::new();
    for _ in common..d.len() {
        rel.push("..");
    }
    for c in &f[common..] {
        rel.push(c.as_os_str());
    }
    rel.to_str().map(str::to_string).ok_or_else(|| "the scenario file's path is not UTF-8".to_string())
}

/// `path` with symbolic links resolved, for a directory that may not exist yet: its
/// nearest existing ancestor canonicalized, then the rest of it.
fn canonical_to_be(path: &Path) -> std::io::Result<PathBuf> {
    let mut rest = Vec::new();
    let mut base = path;
    while !base.exists() {
        rest.push(base.file_name().unwrap_or_default().to_owned());
        base = match base.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
    }
    let mut out = std::fs::canonicalize(base)?;
    out.extend(rest.iter().rev());
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Manifest, String> {
        Manifest::parse(Path::new("g"), text).map_err(|e| e.to_string())
    }

    const ONE: &str = "[[golden]]\nname = \"a\"\nscenario = \"paper-sim\"\nstrategy = \"periodic\"\n";

    #[test]
    fn an_entry_reads_every_key() {
        let m = parse(
            "[[golden]]\nname = \"x-1\"\nscenario = \"s.toml\"\nstrategy = \"decentralized\"\n\
             seed = \"18446744073709551615\"\nset = [\"run.duration=2\"]\npins = \"why\"\n",
        )
        .unwrap();
        let e = &m.entries[0];
        assert_eq!(
            (e.name.as_str(), e.scenario.as_str(), e.strategy, e.seed, e.set.clone(), e.pins.as_str()),
            (
                "x-1",
                "s.toml",
                Strategy::Decentralized,
                Some(u64::MAX),
                vec!["run.duration=2".to_string()],
                "why"
            )
        );
        assert_eq!(m.recording(e), Path::new("g/x-1.mcap"));
    }

    #[test]
    fn a_bad_key_is_named_with_its_entry() {
        let cases = [
            (ONE.replace("periodic", "sometimes"), "entry `a`, key `strategy`"),
            (ONE.replace("name = \"a\"\n", ""), "entry `#1`, key `name`: missing"),
            (ONE.replace("\"a\"", "\"../a\""), "key `name`: `../a`"),
            (format!("{ONE}seed = -1\n"), "key `seed`: must be a whole number"),
            (format!("{ONE}set = [\"nokey\"]\n"), "key `set`: must be a list"),
            (format!("{ONE}pin = \"typo\"\n"), "key `pin`: unknown key"),
            (
                format!("{ONE}{}", ONE.replace("periodic", "centralized")),
                "entry `a`, key `name`: listed twice (entries #1 and #2)",
            ),
            (ONE.replace("[[golden]]", "[[goldens]]"), "unknown key `goldens`"),
            (format!("{ONE}oops\n"), "not valid TOML: line 5: "),
        ];
        for (text, expected) in cases {
            let e = parse(&text).unwrap_err();
            assert!(e.starts_with("g/golden.toml: ") && e.contains(expected), "{e}\n  expected: {expected}");
        }
    }

    #[test]
    fn select_keeps_manifest_order_and_refuses_unknown_names() {
        let m = parse(&format!("{ONE}{}", ONE.replace("\"a\"", "\"b\""))).unwrap();
        let names = |v: Vec<&Entry>| v.iter().map(|e| e.name.clone()).collect::<Vec<_>>();
        assert_eq!(names(m.select(&[]).unwrap()), vec!["a", "b"]);
        assert_eq!(names(m.select(&["b".into(), "a".into()]).unwrap()), vec!["a", "b"]);
        let e = m.select(&["c".into()]).unwrap_err().to_string();
        assert!(e.ends_with("--name c: no such entry; entries are a, b"), "{e}");
        assert!(parse("").unwrap().select(&[]).unwrap_err().to_string().contains("lists no entries"));
    }

    #[test]
    fn an_appended_entry_reads_back_and_keeps_the_text_before_it() {
        let before = format!("# my goldens\n{ONE}");
        let e = Entry {
            name: "b".into(),
            scenario: "dir with \"quotes\"/s.toml".into(),
            strategy: Strategy::Centralized,
            seed: Some(u64::MAX),
            set: vec!["world.loss=0.1".into()],
            pins: "loss \\ and \"quotes\"".into(),
        };
        let text = append(Path::new("g"), &before, &e).unwrap();
        assert!(text.starts_with(&before));
        assert_eq!(parse(&text).unwrap().entries[1], e);
        let again = append(Path::new("g"), &text, &e).unwrap_err().to_string();
        assert!(again.contains("entry `b`, key `name`: already an entry"), "{again}");
    }

    #[test]
    fn overrides_and_seed_reach_the_config_and_their_errors_name_the_key() {
        let m = parse(&format!("{ONE}seed = 9\nset = [\"run.duration=2\"]\n")).unwrap();
        let cfg = m.config(&m.entries[0]).unwrap();
        assert_eq!((cfg.run.seed, cfg.run.duration, cfg.name.as_str()), (9, 2.0, "paper-sim"));
        let m = parse(&format!("{ONE}set = [\"run.duration=1e9\"]\n")).unwrap();
        let e = m.config(&m.entries[0]).unwrap_err().to_string();
        assert!(
            e.starts_with("g/golden.toml: entry `a`, key `set`: `run.duration=1e9`: must be at most 3600"),
            "{e}"
        );
        let m = parse(&ONE.replace("paper-sim", "missing.toml")).unwrap();
        let e = m.config(&m.entries[0]).unwrap_err().to_string();
        assert!(e.contains("entry `a`, key `scenario`: g/missing.toml: cannot read scenario file"), "{e}");
    }

    #[test]
    fn the_entries_together_are_bounded_before_any_runs() {
        // paper-lab: 3 robots × 6500 instants = 19 500 robot-instants per entry.
        let per_entry = 3 * 6500;
        let n = MAX_GOLDEN_ROBOT_TICKS / per_entry + 1;
        let text: String = (0..n)
            .map(|i| ONE.replace("\"a\"", &format!("\"e{i}\"")).replace("paper-sim", "paper-lab"))
            .collect();
        let m = parse(&text).unwrap();
        let all = m.select(&[]).unwrap();
        let e = m.plan(&all).unwrap_err().to_string();
        assert!(e.contains(&format!("simulate {} robot-instants together", n * per_entry)), "{e}");
        assert_eq!(m.plan(&all[..1]).unwrap().len(), 1);
    }

    #[test]
    fn the_manifest_and_each_golden_recording_are_bounded() {
        let many: String =
            (0..=MAX_GOLDEN_ENTRIES).map(|i| ONE.replace("\"a\"", &format!("\"e{i}\""))).collect();
        let e = parse(&many).unwrap_err();
        assert!(
            e.ends_with(&format!(
                "{} entries; at most {MAX_GOLDEN_ENTRIES} (the golden entry limit)",
                MAX_GOLDEN_ENTRIES + 1
            )),
            "{e}"
        );
        let tmp = tempfile::tempdir().unwrap();
        let padded = format!("{ONE}#{}\n", "x".repeat(MAX_MANIFEST_BYTES as usize));
        std::fs::write(tmp.path().join(MANIFEST), padded).unwrap();
        let e = Manifest::load(tmp.path()).unwrap_err().to_string();
        assert!(
            e.ends_with(&format!("larger than {MAX_MANIFEST_BYTES} bytes (the manifest size limit)")),
            "{e}"
        );
        // A sparse golden recording one byte over the limit: refused before anything runs.
        std::fs::write(tmp.path().join(MANIFEST), ONE).unwrap();
        let m = Manifest::load(tmp.path()).unwrap();
        let file = std::fs::File::create(m.recording(&m.entries[0])).unwrap();
        file.set_len(MAX_GOLDEN_FILE_BYTES + 1).unwrap();
        let e = m.plan(&m.select(&[]).unwrap()).unwrap_err().to_string();
        assert!(
            e.contains(&format!(
                "a.mcap is {} bytes; at most {MAX_GOLDEN_FILE_BYTES}",
                MAX_GOLDEN_FILE_BYTES + 1
            )),
            "{e}"
        );
    }

    #[test]
    fn a_scenario_file_is_referred_to_from_the_golden_directory() {
        let tmp = tempfile::tempdir().unwrap();
        let (golden, other) = (tmp.path().join("g"), tmp.path().join("scen"));
        std::fs::create_dir_all(&golden).unwrap();
        std::fs::create_dir_all(&other).unwrap();
        for f in [golden.join("in.toml"), other.join("out.toml")] {
            std::fs::write(f, "").unwrap();
        }
        let r = |p: PathBuf| scenario_reference(&golden, p.to_str().unwrap()).unwrap();
        assert_eq!(r(golden.join("in.toml")), "in.toml");
        assert_eq!(r(other.join("out.toml")), "../scen/out.toml");
        assert_eq!(scenario_reference(&golden, "paper-lab").unwrap(), "paper-lab");
        // A golden directory `add` is about to create.
        let new = golden.join("new/deeper");
        assert_eq!(
            scenario_reference(&new, other.join("out.toml").to_str().unwrap()).unwrap(),
            "../../../scen/out.toml"
        );
    }
}
