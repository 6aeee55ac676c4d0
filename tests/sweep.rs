//! `formlog sweep` at the process boundary (issue 12): shards merged byte-identical to one
//! run, resume after a kill or a crash computes only the missing points, specs parse as
//! documented and bad ones exit 2 with one line, the counterfactual sweep of a recording.

use crate::common;

use common::{record, run, stderr, stdout, with_run_keys};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// A small grid: 4 thresholds × 2 t_max = 8 points, the two STC strategies (in the order
/// given, not the default one), 2 Monte Carlo runs each, on 4 s of paper-sim.
const GRID: &[&str] = &[
    "--scenario",
    "paper-sim",
    "--set",
    "run.duration=4",
    "--vary",
    "controller.v0=1e-5:1e-2:log:4",
    "--vary",
    "controller.t_max=1,2",
    "--runs",
    "2",
    "--strategies",
    "decentralized,centralized",
];

const OUTPUTS: [&str; 3] = ["results.csv", "results.json", "pareto.svg"];

fn sweep(out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec!["sweep", "--out", out.to_str().unwrap()];
    args.extend_from_slice(GRID);
    args.extend_from_slice(extra);
    run(&args)
}

fn ok(o: &std::process::Output) {
    assert_eq!(o.status.code(), Some(0), "{}{}", stdout(o), stderr(o));
}

fn read(p: PathBuf) -> Vec<u8> {
    std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// `N to compute, M already` from a sweep's heading.
fn counts(o: &std::process::Output) -> (u64, u64) {
    let text = stdout(o);
    let words: Vec<&str> = text.split_whitespace().collect();
    let at = |w: &str| {
        let i = words.iter().position(|x| *x == w).unwrap_or_else(|| panic!("no `{w}` in {text}"));
        words[i - 1].trim_start_matches(';').parse::<u64>().unwrap()
    };
    let to = words.iter().position(|x| *x == "compute,").unwrap_or_else(|| panic!("no count in {text}"));
    (words[to - 2].parse().unwrap(), at("already"))
}

fn point_files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> =
        std::fs::read_dir(dir.join("points")).unwrap().map(|e| e.unwrap().path()).collect();
    v.sort();
    v
}

#[test]
fn merged_shards_are_byte_identical_to_the_unsharded_run() {
    let tmp = tempfile::tempdir().unwrap();
    let whole = tmp.path().join("whole");
    ok(&sweep(&whole, &[]));
    for n in [1u32, 2, 3, 7] {
        // N shard processes at once, each in its own directory (as on cluster nodes).
        let dirs: Vec<PathBuf> = (1..=n).map(|k| tmp.path().join(format!("n{n}-k{k}"))).collect();
        let children: Vec<_> = dirs
            .iter()
            .enumerate()
            .map(|(i, d)| {
                let shard = format!("{}/{n}", i + 1);
                let mut args = vec!["sweep", "--out", d.to_str().unwrap(), "--shard", &shard];
                args.extend_from_slice(GRID);
                common::formlog()
                    .args(&args)
                    .env("RAYON_NUM_THREADS", "1")
                    .stdout(Stdio::piped())
                    .spawn()
                    .unwrap()
            })
            .collect();
        for c in children {
            ok(&c.wait_with_output().unwrap());
        }
        for (i, d) in dirs.iter().enumerate() {
            assert!(d.join(format!("shard-{}-of-{n}.json", i + 1)).is_file());
            assert!(!d.join("results.csv").exists(), "a shard writes no results");
        }
        let merged = tmp.path().join(format!("merged-{n}"));
        let mut args = vec!["sweep", "merge"];
        args.extend(dirs.iter().rev().map(|d| d.to_str().unwrap()));
        args.extend(["--out", merged.to_str().unwrap()]);
        ok(&run(&args));
        for f in OUTPUTS {
            assert!(read(whole.join(f)) == read(merged.join(f)), "{f} differs after merging {n} shards");
        }
    }
}

#[test]
fn results_hold_a_row_per_point_and_strategy_with_consistent_pareto_marks() {
    let tmp = tempfile::tempdir().unwrap();
    ok(&sweep(tmp.path(), &[]));
    let csv = String::from_utf8(read(tmp.path().join("results.csv"))).unwrap();
    let lines: Vec<Vec<&str>> = csv.lines().map(|l| l.split(',').collect()).collect();
    assert_eq!(&lines[0][..4], ["point", "controller.v0", "controller.t_max", "strategy"]);
    let rows = &lines[1..];
    assert_eq!(rows.len(), 8 * 2);
    // Points in grid order, the last --vary fastest; the log range's values exact.
    let v0: Vec<f64> = rows.iter().step_by(4).map(|r| r[1].parse().unwrap()).collect();
    assert_eq!(v0, [1e-5, 1e-4, 1e-3, 1e-2]);
    let t_max: Vec<&str> = rows.iter().step_by(2).take(4).map(|r| r[2]).collect();
    assert_eq!(t_max, ["1", "2", "1", "2"]);
    let strategies: Vec<&str> = rows.iter().take(2).map(|r| r[3]).collect();
    assert_eq!(strategies, ["decentralized", "centralized"]);
    // Every strategy at every point ran 2 runs.
    assert!(rows.iter().all(|r| r[4] == "2"));
    // The marks against the definition, per strategy, from the CSV's own averages.
    let col = |name: &str| lines[0].iter().position(|h| *h == name).unwrap();
    let (u, d, p) = (col("updates_avg"), col("d_rms_avg_m"), col("pareto_optimal"));
    for s in ["centralized", "decentralized"] {
        let mine: Vec<(f64, f64, bool)> = rows
            .iter()
            .filter(|r| r[3] == s)
            .map(|r| (r[u].parse().unwrap(), r[d].parse().unwrap(), r[p] == "true"))
            .collect();
        for a in &mine {
            let dominated = mine.iter().any(|b| b.0 <= a.0 && b.1 <= a.1 && (b.0 < a.0 || b.1 < a.1));
            assert_eq!(a.2, !dominated, "{s}: {a:?}");
        }
    }
    let json: serde_json::Value = serde_json::from_slice(&read(tmp.path().join("results.json"))).unwrap();
    assert_eq!(json["rows"].as_array().unwrap().len(), 16);
    assert_eq!(json["plan"]["runs"], 2);
    // Each row keeps its two runs, whose mean is the row's average.
    for r in json["rows"].as_array().unwrap() {
        let d: Vec<f64> =
            r["d_rms_m_by_run"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        let u: Vec<u64> =
            r["updates_by_run"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).collect();
        assert_eq!((d.len(), u.len()), (2, 2));
        assert!(((d[0] + d[1]) / 2.0 - r["d_rms_m"]["avg"].as_f64().unwrap()).abs() < 1e-12);
        assert_eq!((u[0] + u[1]) as f64 / 2.0, r["updates"]["avg"].as_f64().unwrap());
    }
}

/// The labels of GRID's points, in grid order, as the console writes them.
const LABELS: [&str; 8] = [
    "v0=1e-5, t_max=1",
    "v0=1e-5, t_max=2",
    "v0=1e-4, t_max=1",
    "v0=1e-4, t_max=2",
    "v0=1e-3, t_max=1",
    "v0=1e-3, t_max=2",
    "v0=0.01, t_max=1",
    "v0=0.01, t_max=2",
];

#[test]
fn the_console_names_the_front_only_and_the_figure_numbers_every_point_apart() {
    let tmp = tempfile::tempdir().unwrap();
    let o = sweep(tmp.path(), &[]);
    ok(&o);
    let csv = String::from_utf8(read(tmp.path().join("results.csv"))).unwrap();
    let rows: Vec<Vec<&str>> = csv.lines().skip(1).map(|l| l.split(',').collect()).collect();
    let text = stdout(&o);
    let mut sizes = Vec::new();
    for s in ["decentralized", "centralized"] {
        // (point, updates, d_RMS) of the strategy's front, from the CSV's marks.
        let mut front: Vec<(usize, f64, f64)> = rows
            .iter()
            .filter(|r| r[3] == s && r.last() == Some(&"true"))
            .map(|r| (r[0].parse().unwrap(), r[5].parse().unwrap(), r[7].parse().unwrap()))
            .collect();
        front.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        let mut named: Vec<String> = Vec::new();
        let mut seen: Vec<(f64, f64, Vec<&str>)> = Vec::new();
        for (i, u, d) in &front {
            match seen.iter_mut().find(|x| x.0 == *u && x.1 == *d) {
                Some(x) => x.2.push(LABELS[*i]),
                None => {
                    seen.push((*u, *d, Vec::new()));
                    named.push(LABELS[*i].to_string());
                }
            }
        }
        for (n, x) in named.iter_mut().zip(&seen) {
            if !x.2.is_empty() {
                *n = format!("{n} (same updates and d_RMS at {})", x.2.join(" and "));
            }
        }
        let want = format!(
            "{s:<14} Pareto front at {} of 8 points, fewest updates first: {}\n",
            front.len(),
            named.join("; ")
        );
        assert!(text.contains(&want), "want {want:?} in {text}");
        sizes.push(front.len());
    }
    // A dominated point left out (the test would be weak if every point were on both fronts).
    assert!(sizes.iter().any(|n| *n < 8), "{sizes:?}");
    let svg = String::from_utf8(read(tmp.path().join("pareto.svg"))).unwrap();
    common::svg::assert_legible(&svg, "pareto.svg");
    let texts = common::svg::texts(&svg);
    // Bold: the grid numbers, 8 in the key (right of both panels) and each panel's.
    let numbers: Vec<&common::svg::Text> = texts.iter().filter(|t| t.bold).collect();
    let key_x = numbers.iter().map(|t| t.x).fold(f64::MIN, f64::max);
    let (key, panels): (Vec<&common::svg::Text>, Vec<&common::svg::Text>) =
        numbers.iter().partition(|t| t.x == key_x);
    assert_eq!(
        key.iter().map(|t| t.text.as_str()).collect::<Vec<_>>(),
        ["1", "2", "3", "4", "5", "6", "7", "8"]
    );
    for (i, a) in panels.iter().enumerate() {
        for b in &panels[i + 1..] {
            assert!(!common::svg::overlap(a.top_box(), b.top_box()), "{a:?} overlaps {b:?}");
        }
        for (cx, cy, r) in common::svg::circles(&svg) {
            let bx = a.top_box();
            let near = (cx.clamp(bx.0, bx.2), cy.clamp(bx.1, bx.3));
            assert!(libm::hypot(near.0 - cx, near.1 - cy) >= r, "{a:?} covers the marker at ({cx}, {cy})");
        }
    }
    // Every point of each panel is numbered once (coinciding markers as `1–4` or `2,5`).
    let mut listed: Vec<u32> = Vec::new();
    for t in &panels {
        for part in t.text.split(',') {
            match part.split_once('–') {
                Some((a, b)) => listed.extend(a.parse::<u32>().unwrap()..=b.parse().unwrap()),
                None => listed.push(part.parse().unwrap()),
            }
        }
    }
    listed.sort();
    let both: Vec<u32> = (1..=8).flat_map(|k| [k, k]).collect();
    assert_eq!(listed, both);
    assert!(svg.contains("Bars: 95 % interval (Student t) of the mean difference from the reference"));
}

#[test]
fn periodic_control_is_the_same_at_every_threshold_and_every_copy_is_optimal() {
    let tmp = tempfile::tempdir().unwrap();
    let o = run(&[
        "sweep",
        "--out",
        tmp.path().to_str().unwrap(),
        "--scenario",
        "paper-sim",
        "--set",
        "run.duration=1",
        "--strategies",
        "periodic",
        "--vary",
        "controller.v0=1e-5,1e-3,1e-1",
    ]);
    ok(&o);
    // One line, no list of 3 "optimal" copies; the figure has a note in the panel's place.
    assert!(
        stdout(&o).contains("periodic       the same at all 3 points (100 updates, d_RMS "),
        "{}",
        stdout(&o)
    );
    assert!(stdout(&o).contains(" m): no trade-off\n"), "{}", stdout(&o));
    let svg = String::from_utf8(read(tmp.path().join("pareto.svg"))).unwrap();
    assert!(svg.contains("\nthe same at all 3 points:\n") && !svg.contains("<circle"), "{svg}");
    let csv = String::from_utf8(read(tmp.path().join("results.csv"))).unwrap();
    let rows: Vec<Vec<&str>> = csv.lines().skip(1).map(|l| l.split(',').collect()).collect();
    // 1 s at Δ = 10 ms: 100 updates, whatever V0; equal points do not dominate each other.
    assert!(
        rows.iter().all(|r| r[4] == "100" && r[3..] == rows[0][3..] && r.last() == Some(&"true")),
        "{csv}"
    );
}

#[test]
fn resume_after_a_crash_computes_only_the_missing_points() {
    let tmp = tempfile::tempdir().unwrap();
    let (full, partial) = (tmp.path().join("full"), tmp.path().join("partial"));
    ok(&sweep(&full, &[]));
    ok(&sweep(&partial, &[]));
    // A crash after 5 of the 8 points: 3 point files and the results never written.
    let files = point_files(&partial);
    for f in [&files[1], &files[4], &files[6]] {
        std::fs::remove_file(f).unwrap();
    }
    for f in OUTPUTS {
        std::fs::remove_file(partial.join(f)).unwrap();
    }
    let inode = |p: &Path| std::os::unix::fs::MetadataExt::ino(&std::fs::metadata(p).unwrap());
    let kept: Vec<(PathBuf, u64)> =
        point_files(&partial).into_iter().map(|p| (p.clone(), inode(&p))).collect();
    let o = sweep(&partial, &[]);
    ok(&o);
    assert_eq!(counts(&o), (3, 5));
    // The five kept points were read, not rewritten.
    for (p, ino) in kept {
        assert_eq!(inode(&p), ino, "{} was rewritten", p.display());
    }
    for f in OUTPUTS {
        assert!(read(full.join(f)) == read(partial.join(f)), "{f} differs after resuming");
    }
    // A complete sweep run again computes nothing.
    assert_eq!(counts(&sweep(&partial, &[])), (0, 8));
}

#[test]
fn a_killed_sweep_resumes_where_it_stopped() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("killed");
    // 40 centralized runs of 65 s one after another: seconds of work, killed after the first.
    let args = [
        "sweep",
        "--out",
        dir.to_str().unwrap(),
        "--strategies",
        "centralized",
        "--vary",
        "controller.kv=0.4:1.2:lin:40",
    ];
    let mut child = common::formlog()
        .args(args)
        .env("RAYON_NUM_THREADS", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    while !dir.join("points").is_dir() || point_files(&dir).iter().all(|p| p.extension().unwrap() != "json") {
        assert!(child.try_wait().unwrap().is_none(), "the sweep ended before it could be killed");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let status = Command::new("kill").args(["-TERM", &child.id().to_string()]).status().unwrap();
    assert!(status.success());
    let killed = child.wait_with_output().unwrap();
    assert_eq!(killed.status.code(), Some(130));
    assert!(stderr(&killed).starts_with("formlog: interrupted"), "{}", stderr(&killed));
    let left = point_files(&dir);
    assert!(left.iter().all(|p| p.extension().unwrap() == "json"), "a partial point file was left: {left:?}");
    assert!(!dir.join("results.csv").exists());
    let done = left.len() as u64;
    assert!((1..40).contains(&done), "{done} points done");
    let o = common::formlog().args(args).output().unwrap();
    ok(&o);
    assert_eq!(counts(&o), (40 - done, done));
    let fresh = tmp.path().join("fresh");
    let mut again = args;
    let fresh_s = fresh.to_str().unwrap().to_string();
    again[2] = &fresh_s;
    ok(&run(&again));
    for f in OUTPUTS {
        assert!(read(dir.join(f)) == read(fresh.join(f)), "{f} differs after resuming a killed sweep");
    }
}

/// Exit 2 and one line on stderr that contains `want`.
fn refused(o: &std::process::Output, want: &str) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains(want), "want `{want}` in: {err}");
}

#[test]
fn bad_specs_and_sizes_exit_2_with_one_line() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("bad");
    let o = |args: &[&str]| {
        let mut all = vec!["sweep", "--out", out.to_str().unwrap(), "--scenario", "paper-sim"];
        all.extend_from_slice(args);
        run(&all)
    };
    let cases: &[(&[&str], &str)] = &[
        (&["--vary", "controller.v0"], "--vary controller.v0: expected KEY=SPEC"),
        (&["--vary", "controller.v0=1e-6:1e-2:log"], "a range has four parts"),
        (&["--vary", "controller.v0=1:2:cubic:3"], "neither lin nor log"),
        (&["--vary", "controller.v0=-1:1:log:3"], "a log range needs ends > 0"),
        (&["--vary", "controller.v0=1e-4,,1e-3"], "an empty value"),
        (&["--vary", "controller.v0=1e-4", "--vary", "controller.v0=1e-3"], "varied twice"),
        (&["--vary", "controller.vzero=1,2"], "--vary point controller.vzero=1: unknown key `vzero`"),
        (&["--vary", "controller.v0=1e-4,-1"], "--vary point controller.v0=-1: must be > 0"),
        (&["--vary", "controller.v0=1e-4", "--shard", "4/3"], "--shard 4/3: K/N needs 1 ≤ K ≤ N"),
        (&["--vary", "controller.v0=1e-4", "--radius", "1"], "--radius: only applies with --runs"),
        (
            &["--vary", "controller.v0=1e-4", "--shard", "1/2", "--max-d-rms", "0.5"],
            "--max-d-rms: a shard \
            writes no results",
        ),
        (&["--vary", "controller.v0=1e-4", "--runs", "0"], "--runs 0: must be in 1..="),
        (&["--vary", "controller.v0=1e-4", "--max-d-rms", "-1"], "--max-d-rms: must be a distance"),
        (&["--vary", "controller.v0=1e-4", "--strategies", "periodic,periodic"], "listed twice"),
        (&["--vary", "a.b=1:2:lin:1000", "--vary", "c.d=1:2:lin:101"], "the sweep points limit"),
        (
            &["--vary", "controller.v0=1e-6:1e-2:log:1000", "--runs", "10000"],
            "1000 points × 3 strategies × 10000 runs = 30000000 runs; at most 10000000 (the \
                sweep runs limit)",
        ),
        (
            &["--vary", "controller.v0=1e-6:1e-2:log:10", "--runs", "100", "--set", "run.duration=3600"],
            "this process would simulate 3240000000 robot-instants; at most 2000000000 (the \
                sweep work limit)",
        ),
    ];
    for (args, want) in cases {
        refused(&o(args), want);
    }
    assert!(!out.exists(), "a refused sweep wrote nothing");
}

#[test]
fn a_directory_of_another_sweep_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    ok(&sweep(tmp.path(), &[]));
    let o = run(&[
        "sweep",
        "--out",
        tmp.path().to_str().unwrap(),
        "--scenario",
        "paper-sim",
        "--set",
        "run.duration=4",
        "--vary",
        "controller.v0=1e-5,1e-3",
    ]);
    refused(&o, "holds the results of another sweep");
}

#[test]
fn merge_refuses_missing_duplicate_and_foreign_shards() {
    let tmp = tempfile::tempdir().unwrap();
    let d = |name: &str| tmp.path().join(name);
    for k in [1, 2, 3] {
        ok(&sweep(&d(&format!("k{k}")), &["--shard", &format!("{k}/3")]));
    }
    let merge = |dirs: &[&str]| {
        let mut args = vec!["sweep".to_string(), "merge".into()];
        args.extend(dirs.iter().map(|x| d(x).to_str().unwrap().to_string()));
        args.extend(["--out".into(), d("m").to_str().unwrap().to_string()]);
        common::formlog().args(&args).output().unwrap()
    };
    refused(&merge(&["k1", "k3"]), "shard 2 of 3 missing");
    std::fs::copy(d("k1/shard-1-of-3.json"), d("k3/shard-1-of-3.json")).unwrap();
    refused(&merge(&["k1", "k2", "k3"]), "shard 1/3 is also");
    std::fs::remove_file(d("k3/shard-1-of-3.json")).unwrap();
    // A shard of the same grid on another scenario is another sweep.
    let mut args = vec![
        "sweep".to_string(),
        "--out".into(),
        d("other").to_str().unwrap().into(),
        "--shard".into(),
        "2/3".into(),
    ];
    args.extend(GRID.iter().map(|s| s.replace("run.duration=4", "run.duration=5")));
    ok(&common::formlog().args(&args).output().unwrap());
    refused(&merge(&["k1", "other", "k3"]), "a shard of another sweep");
    refused(&merge(&["nowhere"]), "nowhere: cannot read");
    // A doctored shard count is checked before it sizes anything.
    let text = std::fs::read_to_string(d("k1/shard-1-of-3.json")).unwrap();
    assert_eq!(text.matches("\"n\": 3").count(), 1);
    std::fs::create_dir(d("huge")).unwrap();
    std::fs::write(d("huge/shard-1-of-3.json"), text.replace("\"n\": 3", "\"n\": 1000000000000000000"))
        .unwrap();
    refused(&merge(&["huge"]), "--shard 1/1000000000000000000: K/N needs 1 ≤ K ≤ N ≤ 100000");
    ok(&merge(&["k1", "k2", "k3"]));
}

#[test]
fn a_counterfactual_sweep_of_a_simulated_recording_is_the_scenario_sweep_of_its_world() {
    let tmp = tempfile::tempdir().unwrap();
    let rec = record(
        tmp.path(),
        "run.mcap",
        &["--scenario", "paper-sim", "--set", "run.duration=4", "--seed", "9"],
    );
    let vary = ["--vary", "controller.v0=1e-4,1e-3", "--strategies", "centralized,decentralized"];
    let (from_rec, from_scn) = (tmp.path().join("rec"), tmp.path().join("scn"));
    let mut a = vec!["sweep", rec.to_str().unwrap(), "--out", from_rec.to_str().unwrap()];
    a.extend_from_slice(&vary);
    let o = run(&a);
    ok(&o);
    assert!(stdout(&o).contains("counterfactual sweep on the world of"), "{}", stdout(&o));
    let mut b = vec![
        "sweep",
        "--out",
        from_scn.to_str().unwrap(),
        "--scenario",
        "paper-sim",
        "--set",
        "run.duration=4",
        "--seed",
        "9",
    ];
    b.extend_from_slice(&vary);
    ok(&run(&b));
    // Same world and seed: the same numbers (the plans differ only in naming the recording).
    assert!(read(from_rec.join("results.csv")) == read(from_scn.join("results.csv")));
    // A field recording has no world to resimulate yet.
    let field = tmp.path().join("field.mcap");
    with_run_keys(&rec, &field, &[("world", "field")]);
    let (f_out, s_out) = (tmp.path().join("f"), tmp.path().join("s"));
    let mut f = vec!["sweep", field.to_str().unwrap(), "--out", f_out.to_str().unwrap()];
    f.extend_from_slice(&vary);
    refused(&run(&f), "field.mcap: a field recording; a sweep resimulates a world");
    assert!(!f_out.exists());
    let mut s = vec!["sweep", rec.to_str().unwrap(), "--out", s_out.to_str().unwrap(), "--seed", "3"];
    s.extend_from_slice(&vary);
    refused(&run(&s), "a recording brings its own scenario and seed");
}
