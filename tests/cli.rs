//! End-to-end tests of the `formlog` binary, at the process boundary: arguments in;
//! stdout, stderr and the exit code out (docs/RULES.md §6: exit 2 and one line naming the
//! input for every usage or input error).
//!
//! Runs are kept short with `--set run.duration=5` unless a test needs the full 65 s.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Five simulated seconds: enough for every strategy to update, fast in a debug build.
const SHORT: [&str; 2] = ["--set", "run.duration=5"];

/// Runs the binary with `args`.
fn formlog(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_formlog"))
        .args(args)
        .env_remove("RAYON_NUM_THREADS")
        .output()
        .expect("the formlog binary runs")
}

/// Runs the binary, asserts success and an empty stderr, returns stdout.
fn stdout_of(args: &[&str]) -> String {
    let out = formlog(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "formlog {args:?} failed: {stderr}");
    assert!(stderr.is_empty(), "formlog {args:?} wrote to stderr: {stderr}");
    String::from_utf8(out.stdout).expect("stdout is UTF-8")
}

/// Runs the binary and parses its stdout as JSON.
fn json_of(args: &[&str]) -> Value {
    let text = stdout_of(args);
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("formlog {args:?}: not JSON ({e}): {text}"))
}

fn with(base: &[&str], more: &[&str]) -> Vec<String> {
    base.iter().chain(more).map(|s| s.to_string()).collect()
}

fn strs(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

fn obj_keys(v: &Value) -> Vec<&str> {
    let mut keys: Vec<&str> =
        v.as_object().unwrap_or_else(|| panic!("not an object: {v}")).keys().map(String::as_str).collect();
    keys.sort_unstable();
    keys
}

fn u64_at(v: &Value, key: &str) -> u64 {
    v[key].as_u64().unwrap_or_else(|| panic!("`{key}` is not a non-negative integer in {v}"))
}

fn f64_at(v: &Value, key: &str) -> f64 {
    let x = v[key].as_f64().unwrap_or_else(|| panic!("`{key}` is not a number in {v}"));
    assert!(x.is_finite(), "`{key}` is not finite in {v}");
    x
}

const STRATEGIES: [&str; 3] = ["centralized", "decentralized", "periodic"];

/// Asserts the invocation is rejected as an input error: exit code 2, nothing on stdout,
/// exactly one line on stderr, prefixed `formlog: `, containing every fragment.
fn assert_input_error(args: &[&str], fragments: &[&str]) {
    let out = formlog(args);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert_eq!(out.status.code(), Some(2), "formlog {args:?}: expected exit 2; stderr: {stderr}");
    assert!(stdout.is_empty(), "formlog {args:?}: expected no stdout, got: {stdout}");
    assert!(stderr.ends_with('\n'), "formlog {args:?}: stderr is not a terminated line: {stderr:?}");
    assert_eq!(stderr.lines().count(), 1, "formlog {args:?}: expected one line on stderr, got: {stderr:?}");
    assert!(
        stderr.starts_with("formlog: "),
        "formlog {args:?}: stderr lacks the `formlog: ` prefix: {stderr:?}"
    );
    for f in fragments {
        assert!(stderr.contains(f), "formlog {args:?}: stderr does not name `{f}`: {stderr:?}");
    }
}

/// Asserts the error with and without `--json` (JSON mode must not print anything either).
fn assert_compare_rejects(args: &[&str], fragments: &[&str]) {
    let plain = with(&["compare"], args);
    assert_input_error(&strs(&plain), fragments);
    let json = with(&["compare", "--json"], args);
    assert_input_error(&strs(&json), fragments);
}

/// `formlog scenario show NAME` written to `dir/file`.
fn write_scenario(dir: &Path, name: &str, file: &str) -> PathBuf {
    let path = dir.join(file);
    std::fs::write(&path, stdout_of(&["scenario", "show", name])).unwrap();
    path
}

#[test]
fn compare_json_has_the_documented_keys() {
    let v = json_of(&strs(&with(&["compare", "--json"], &SHORT)));
    assert_eq!(obj_keys(&v), ["duration_s", "scenario", "seed", "strategies"]);
    assert_eq!(v["scenario"], "paper-lab");
    assert_eq!(v["seed"], 1);
    assert_eq!(v["duration_s"].as_f64(), Some(5.0));
    assert_eq!(obj_keys(&v["strategies"]), STRATEGIES);
    for s in STRATEGIES {
        let st = &v["strategies"][s];
        assert_eq!(
            obj_keys(st),
            [
                "formation",
                "lost_messages",
                "rejected_inputs",
                "robots",
                "unmeasured_updates",
                "wireless_messages"
            ],
            "{s}"
        );
        let robots = st["robots"].as_array().expect("robots is a list");
        let ids: Vec<u64> = robots.iter().map(|r| u64_at(r, "id")).collect();
        assert_eq!(ids, [1, 2, 3], "{s}");
        for r in robots {
            assert_eq!(obj_keys(r), ["d_l2_m", "d_rms_m", "hold_updates", "id", "updates"], "{s}");
            assert!(u64_at(r, "hold_updates") <= u64_at(r, "updates"), "{s}");
            assert!(u64_at(r, "updates") >= 1, "{s}: every robot is updated at least once");
            assert!(f64_at(r, "d_rms_m") >= 0.0);
        }
        assert_eq!(obj_keys(&st["formation"]), ["d_l2_m", "d_rms_m", "updates"], "{s}");
        assert!(u64_at(&st["formation"], "updates") >= 1);
        // Formation d_RMS is the sum over robots (docs/RULES.md §7).
        for key in ["d_rms_m", "d_l2_m"] {
            let sum: f64 = robots.iter().map(|r| f64_at(r, key)).sum();
            assert!((f64_at(&st["formation"], key) - sum).abs() <= 1e-9 * sum.max(1.0), "{s}: {key}");
        }
        // Over a run of T s, d_L2 ≤ d_RMS·√T_run (equal for constant error; T_run is the
        // duration plus the lead before the first update, under 1 s).
        for r in robots {
            assert!(f64_at(r, "d_l2_m") <= f64_at(r, "d_rms_m") * libm::sqrt(6.0), "{s}");
        }
        assert!(u64_at(st, "wireless_messages") > 0);
        assert!(u64_at(st, "lost_messages") <= u64_at(st, "wireless_messages"));
        u64_at(st, "unmeasured_updates");
    }
}

#[test]
fn compare_prints_a_table_by_default() {
    let text = stdout_of(&strs(&with(&["compare"], &SHORT)));
    for needle in
        ["paper-lab", "Periodic", "Centralized", "Decentralized", "Updates", "d_RMS", "R1", "R3", "Formation"]
    {
        assert!(text.contains(needle), "the table lacks `{needle}`:\n{text}");
    }
}

#[test]
fn periodic_on_paper_sim_updates_every_delta_for_65_s() {
    // 65 s / Δ = 10 ms = 6500 updates, for each robot and (counted once) for the formation.
    let v = json_of(&[
        "compare",
        "--scenario",
        "paper-sim",
        "--strategies",
        "periodic",
        "--set",
        "run.duration=65",
        "--json",
    ]);
    assert_eq!(obj_keys(&v["strategies"]), ["periodic"]);
    let p = &v["strategies"]["periodic"];
    for r in p["robots"].as_array().unwrap() {
        assert_eq!(u64_at(r, "updates"), 6500, "robot {}", r["id"]);
    }
    assert_eq!(u64_at(&p["formation"], "updates"), 6500);
}

#[test]
fn monte_carlo_json_has_averages_and_deviations() {
    let v = json_of(&strs(&with(&["compare", "--runs", "3", "--json"], &SHORT)));
    assert_eq!(v["runs"], 3);
    assert_eq!(v["scenario"], "paper-lab");
    assert_eq!(obj_keys(&v["strategies"]), STRATEGIES);
    let stat_keys = ["d_rms_avg", "d_rms_std", "updates_avg", "updates_std"];
    for s in STRATEGIES {
        let st = &v["strategies"][s];
        let robots = st["robots"].as_array().expect("robots is a list");
        let ids: Vec<u64> = robots.iter().map(|r| u64_at(r, "id")).collect();
        assert_eq!(ids, [1, 2, 3], "{s}");
        for r in robots.iter().chain([&st["formation"]]) {
            let keys = obj_keys(r);
            for k in stat_keys {
                assert!(keys.contains(&k), "{s}: `{k}` missing in {r}");
                assert!(f64_at(r, k) >= 0.0, "{s}: `{k}` < 0 in {r}");
            }
            assert!(!keys.contains(&"updates") && !keys.contains(&"d_rms_m"), "{s}: single-run keys in {r}");
        }
    }
    // Periodic updates every Δ whatever the initial poses.
    let p = &v["strategies"]["periodic"];
    for r in p["robots"].as_array().unwrap().iter().chain([&p["formation"]]) {
        assert_eq!(f64_at(r, "updates_std"), 0.0, "{r}");
    }
    // Random initial poses: the d_RMS of the runs differ.
    assert!(f64_at(&p["formation"], "d_rms_std") > 0.0);
}

#[test]
fn a_study_s_intervals_are_student_t_intervals_of_its_runs() {
    let v = json_of(&strs(&with(&["compare", "--runs", "5", "--json"], &SHORT)));
    // Student's t, 97.5 %, 4 degrees of freedom, from a table (the normal's 1.96 would be
    // 29 % narrower).
    const T_4: f64 = 2.776445;
    let mut spread = 0;
    for s in STRATEGIES {
        let f = &v["strategies"][s]["formation"];
        for (runs, avg, interval) in [
            ("updates_by_run", "updates_avg", "updates_avg_interval"),
            ("d_rms_m_by_run", "d_rms_avg", "d_rms_avg_interval"),
        ] {
            let x: Vec<f64> = f[runs].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
            assert_eq!(x.len(), 5, "{s} {runs}");
            let mean = x.iter().sum::<f64>() / 5.0;
            let var = x.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / 4.0;
            let half = T_4 * libm::sqrt(var / 5.0);
            let (lo, hi) = (f[interval][0].as_f64().unwrap(), f[interval][1].as_f64().unwrap());
            // The table's t is 4·10⁻⁸ of itself off the exact quantile.
            let close = |a: f64, b: f64| (a - b).abs() <= 1e-7 * half + 1e-12 * mean.abs();
            assert!(
                close(lo, mean - half) && close(hi, mean + half),
                "{s} {interval}: [{lo}, {hi}], by hand {mean} ± {half}"
            );
            assert!((f64_at(f, avg) - mean).abs() <= 1e-12 * mean.abs(), "{s} {avg}");
            spread += usize::from(half > 0.0);
        }
    }
    assert!(spread >= 3, "the runs' initial poses differ, so most intervals have a width");
}

#[test]
fn same_seed_gives_identical_output_and_another_seed_other_d_rms() {
    let args = with(&["compare", "--json", "--seed", "7"], &SHORT);
    let a = formlog(&strs(&args));
    let b = formlog(&strs(&args));
    assert_eq!(a.status.code(), Some(0));
    assert!(!a.stdout.is_empty());
    assert_eq!(a.stdout, b.stdout, "the same seed must give byte-identical JSON");

    // Monte Carlo output too (parallel runs must not change the result).
    let mc = with(&["compare", "--json", "--runs", "2", "--seed", "7"], &SHORT);
    assert_eq!(formlog(&strs(&mc)).stdout, formlog(&strs(&mc)).stdout);

    let seven: Value = serde_json::from_slice(&a.stdout).unwrap();
    let eight = json_of(&strs(&with(&["compare", "--json", "--seed", "8"], &SHORT)));
    assert_eq!(seven["seed"], 7);
    assert_eq!(eight["seed"], 8);
    for s in STRATEGIES {
        let d = |v: &Value| f64_at(&v["strategies"][s]["formation"], "d_rms_m");
        assert_ne!(d(&seven), d(&eight), "{s}: camera noise and delays depend on the seed");
    }
}

#[test]
fn a_shown_scenario_loads_back_to_the_same_results() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["paper-lab", "paper-sim"] {
        let file = write_scenario(dir.path(), name, &format!("{name}.toml"));
        let file = file.to_str().unwrap();
        let from_file = formlog(&strs(&with(&["compare", "--scenario", file, "--json"], &SHORT)));
        let built_in = formlog(&strs(&with(&["compare", "--scenario", name, "--json"], &SHORT)));
        assert_eq!(from_file.status.code(), Some(0), "{}", String::from_utf8_lossy(&from_file.stderr));
        assert!(!built_in.stdout.is_empty());
        assert_eq!(
            String::from_utf8_lossy(&from_file.stdout),
            String::from_utf8_lossy(&built_in.stdout),
            "{name}: the shown file must be the scenario itself"
        );
    }
}

#[test]
fn scenario_list_names_the_built_ins() {
    let text = stdout_of(&["scenario", "list"]);
    let names: Vec<&str> = text.lines().collect();
    assert!(names.contains(&"paper-lab") && names.contains(&"paper-sim"), "{text}");
    assert_input_error(&["scenario", "show", "paper-moon"], &["paper-moon", "paper-lab"]);
}

#[test]
fn bad_set_values_are_input_errors_naming_the_key() {
    let cases: &[(&str, &[&str])] = &[
        ("controller.kvv=1", &["controller.kvv", "kvv"]),
        ("controller.kv=0", &["controller.kv", "> 0"]),
        ("controller.kw=-1", &["controller.kw", "> 0", "-1"]),
        ("controller.v0=0", &["controller.v0", "> 0"]),
        ("controller.t_min=6", &["controller.t_min", "controller.t_max"]),
        ("controller.t_max=0.015", &["controller.t_max", "0.015", "grid"]),
        ("run.duration=1.005", &["run.duration", "1.005", "grid"]),
        ("path.segments=[]", &["path.segments"]),
        ("robots.0.initial=[50.0,50.0,0.0]", &["robots.0.initial", "camera"]),
    ];
    for (set, fragments) in cases {
        assert_compare_rejects(&["--set", set], fragments);
    }
}

#[test]
fn a_value_of_the_wrong_type_is_an_input_error_naming_the_key() {
    // Quoted or bare, "fast" is a string where a number is expected.
    for set in ["controller.kv=\"fast\"", "controller.kv=fast"] {
        assert_compare_rejects(&["--set", set], &["controller.kv", "fast"]);
    }
}

#[test]
fn bad_scenario_files_are_input_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();

    // An unknown key in a file.
    let text = stdout_of(&["scenario", "show", "paper-lab"]);
    assert!(text.contains("\n[controller]\n"));
    let turbo = dir.path().join("turbo.toml");
    std::fs::write(&turbo, text.replacen("\n[controller]\n", "\n[controller]\nturbo = true\n", 1)).unwrap();
    let turbo = turbo.to_str().unwrap();
    assert_compare_rejects(&["--scenario", turbo], &[turbo, "turbo"]);

    // A value of the wrong type in a file.
    let typed = dir.path().join("typed.toml");
    std::fs::write(&typed, text.replacen("\nkv = 0.8", "\nkv = \"fast\"", 1)).unwrap();
    let typed = typed.to_str().unwrap();
    assert_compare_rejects(&["--scenario", typed], &[typed, "controller.kv", "fast"]);

    // A file that does not exist.
    let missing = dir.path().join("missing.toml");
    let missing = missing.to_str().unwrap();
    assert_compare_rejects(&["--scenario", missing], &[missing, "no such file"]);

    // A file that is not TOML.
    let garbage = dir.path().join("garbage.toml");
    std::fs::write(&garbage, "this is : not [[ toml\n").unwrap();
    let garbage = garbage.to_str().unwrap();
    assert_compare_rejects(&["--scenario", garbage], &[garbage, "TOML"]);
}

#[test]
fn unknown_names_and_bad_flags_are_input_errors() {
    assert_compare_rejects(
        &["--scenario", "paper-moon"],
        &["paper-moon", "unknown scenario", "paper-lab", "paper-sim"],
    );
    assert_compare_rejects(
        &["--strategies", "periodic,fast"],
        &["fast", "periodic", "centralized", "decentralized"],
    );
    assert_compare_rejects(&["--runs", "0"], &["--runs"]);
}

/// A scenario file is shown as the file the table was computed from, not as the `name`
/// the file keeps inside (`scenario show paper-lab > my.toml` keeps `paper-lab`); a
/// built-in scenario is shown by its name.
#[test]
fn compare_heads_its_table_with_the_scenario_file_it_read() {
    let dir = tempfile::tempdir().unwrap();
    let file = write_scenario(dir.path(), "paper-lab", "my.toml");
    let f = file.to_str().unwrap();
    for args in [&["compare", "--scenario", f][..], &["compare", "--scenario", f, "--runs", "1"]] {
        let text = stdout_of(&strs(&with(args, &SHORT)));
        let first = text.lines().next().unwrap();
        assert!(
            first.starts_with(&format!("scenario {f} (name paper-lab) · seed 1 · 5 s")),
            "{args:?}: {first}"
        );
    }
    let text = stdout_of(&strs(&with(&["compare", "--scenario", "paper-sim"], &SHORT)));
    assert!(text.starts_with("scenario paper-sim · seed 1 · 5 s"), "{text}");
}
