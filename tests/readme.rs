//! README.md runs top to bottom: every command of its ```sh blocks, read from README.md
//! itself, is run as written, in order, in one scratch directory, and then all of them a
//! second time in the same directory (a reader who follows the README again must not
//! trip over what the first time left).
//!
//! The rules, all of them:
//! - `formlog` is the binary under test, first on the PATH; `cargo run --release --` is
//!   that binary too (the README says they are the same).
//! - Skipped, and only these: `cargo test …` (the command that runs this test) and
//!   `cargo install …` (it would build and install the very binary this test puts on the
//!   PATH). Any other `cargo` line fails the test, so a new one gets a rule.
//! - A command exits 0, unless its comment says `exit N` (`formlog diff … # … (exit 1: …)`).
//! - A command ending in `&` runs in the background; it must end by itself, with its
//!   expected exit code, within [`BACKGROUND_BOUND`] of its block's end.
//! - The scratch directory stands for the clone the README is read in: a git repository
//!   (the golden-log steps commit to "your own repository"), holding the repository's
//!   `fixtures/` (linked), which the README names. `CI` is unset: `golden bless` refuses it.
//! - Continuation lines (`\` at the end) make one command; comment lines are left out; the
//!   GitHub and GitLab YAML is not sh and is not run.
//! - `formlog capture` and `formlog emulate` on field-loopback get `--set`s moving the
//!   Centre and every device to free ports, the same for the whole test: field-loopback's
//!   fixed ports (17800–17823) may be held by another program, or by another run of this
//!   test. bench/bare_machine.sh runs this test with every one of them held by another
//!   process. On ros2-loopback they get the router moved to a free port instead.
//! - The ROS 2 live block (the one naming `ros2-loopback`) needs the binary built with the
//!   `ros2-live` feature, as its `cargo install` line says. Built with it, the block runs
//!   like any other; built without, the featureless binary must refuse both of its verbs
//!   in one line that gives that install command (exit 2), and the block is not run.
//!   `.ci/run` runs this test both ways.

use crate::common;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::Duration;

/// The longest any one command may take (a safety net against a hang, not a timing claim).
const COMMAND_BOUND: Duration = Duration::from_secs(600);
/// How long a background command may go on after its block's last command.
const BACKGROUND_BOUND: Duration = Duration::from_secs(60);

/// A command of the README, as written, with what the rules make of it.
#[derive(Debug, Clone, PartialEq)]
struct Step {
    /// The line(s) as in the README, continuations joined.
    written: String,
    /// What runs (`sh -c`), after the `cargo run --release --` rule.
    run: String,
    background: bool,
    expected: i32,
}

/// The ```sh blocks of `readme` (fences may be indented, inside a list), each a list of
/// its commands.
fn sh_blocks(readme: &str) -> Vec<Vec<String>> {
    let mut blocks = Vec::new();
    let mut lines = readme.lines();
    while let Some(line) = lines.next() {
        let indent = line.len() - line.trim_start().len();
        if line.trim() != "```sh" {
            continue;
        }
        let mut commands: Vec<String> = Vec::new();
        let mut pending = String::new();
        for l in lines.by_ref() {
            if l.trim() == "```" {
                break;
            }
            let l = l.get(indent..).unwrap_or(l.trim_start());
            if pending.is_empty() && (l.trim().is_empty() || l.trim_start().starts_with('#')) {
                continue;
            }
            match l.strip_suffix('\\') {
                Some(head) => {
                    pending.push_str(head.trim_end());
                    pending.push(' ');
                }
                None => {
                    pending.push_str(if pending.is_empty() { l } else { l.trim_start() });
                    commands.push(std::mem::take(&mut pending));
                }
            }
        }
        assert!(pending.is_empty(), "README.md: a ```sh block ends in a continuation: {pending}");
        blocks.push(commands);
    }
    blocks
}

/// The command and its comment (after an unquoted ` #`).
fn split_comment(line: &str) -> (&str, &str) {
    let mut quote = None;
    let bytes = line.as_bytes();
    for (i, c) in line.char_indices() {
        match (quote, c) {
            (None, '"' | '\'') => quote = Some(c),
            (Some(q), c) if c == q => quote = None,
            (None, '#') if i > 0 && bytes[i - 1].is_ascii_whitespace() => {
                return (line[..i].trim_end(), &line[i..])
            }
            _ => {}
        }
    }
    (line.trim_end(), "")
}

/// The step a README command makes, or `None` for a skipped one.
fn step(written: &str) -> Option<Step> {
    let (command, comment) = split_comment(written);
    if command.starts_with("cargo test") || command.starts_with("cargo install") {
        return None;
    }
    let run = match command.strip_prefix("cargo run --release --") {
        Some(rest) => format!("formlog{rest}"),
        None => command.to_string(),
    };
    assert!(!run.starts_with("cargo"), "README.md: `{written}`: no rule for this cargo command");
    let (run, background) = match run.strip_suffix('&') {
        Some(head) => (head.trim_end().to_string(), true),
        None => (run, false),
    };
    let expected = comment
        .split("exit ")
        .nth(1)
        .map(|rest| {
            let digits: String = rest.chars().take_while(char::is_ascii_digit).collect();
            digits.parse().unwrap_or_else(|_| panic!("README.md: `{written}`: `exit` without a code"))
        })
        .unwrap_or(0);
    Some(Step { written: written.to_string(), run, background, expected })
}

/// `run` with the `--set`s of `ports` (tests/common `free_ports`) appended, when it is a
/// capture or an emulation; otherwise `run` as it is.
fn on_free_ports(run: &str, ports: &FreePorts) -> String {
    if !(run.starts_with("formlog capture ") || run.starts_with("formlog emulate ")) {
        return run.to_string();
    }
    let scenario = run.split("--scenario ").nth(1).map(|rest| rest.split_whitespace().next().unwrap());
    assert!(
        !run.contains(['|', ';', '&']),
        "README.md: `{run}`: the free-port rule knows one command, not a list"
    );
    let sets = match scenario {
        None | Some("field-loopback") => &ports.udp,
        Some("ros2-loopback") => &ports.ros2,
        Some(other) => panic!(
            "README.md: `{run}`: the free-port rule knows field-loopback and ros2-loopback, not {other}"
        ),
    };
    let sets: Vec<String> = sets.iter().map(|p| format!("--set '{p}'")).collect();
    format!("{run} {}", sets.join(" "))
}

/// The `--set`s moving each loopback scenario's addresses to free ports.
struct FreePorts {
    udp: Vec<String>,
    ros2: Vec<String>,
}

impl FreePorts {
    fn new() -> FreePorts {
        let router = format!("field.ros2.router=[\"tcp/127.0.0.1:{}\"]", common::free_port());
        FreePorts { udp: common::free_ports(), ros2: vec![router] }
    }
}

/// Whether `block` is the ROS 2 live block (see the rules above).
fn is_ros2_live(block: &[String]) -> bool {
    block.iter().any(|c| c.contains("--scenario ros2-loopback"))
}

/// The featureless binary's answer to the ROS 2 live block: each verb refused in one line
/// naming the install command.
#[cfg(not(feature = "ros2-live"))]
fn ros2_live_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ros2.mcap");
    let capture = ["capture", "--strategy", "periodic", "--out", out.to_str().unwrap()];
    for verb in [&["emulate"][..], &capture[..]] {
        let args = [verb, &["--scenario", "ros2-loopback", "--set", "run.duration=1"]].concat();
        let err = common::refused(&args);
        assert!(err.contains("cargo install --path cli --locked --features ros2-live"), "{args:?}: {err}");
    }
    assert!(!out.exists(), "the refused capture wrote {}", out.display());
}

#[test]
fn captures_and_emulations_run_on_free_ports_covering_every_field_loopback_address() {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let scenario = std::fs::read_to_string(format!("{root}/fixtures/field-loopback.toml")).unwrap();
    let field: toml::Value = toml::from_str(&scenario).unwrap();
    let field = &field["field"];
    // Every address of the scenario's [field], by the key `--set` names it with.
    let mut fixed = vec![("field.centre".to_string(), field["centre"].as_str().unwrap().to_string())];
    for kind in ["cameras", "robots"] {
        for (i, d) in field[kind].as_array().unwrap().iter().enumerate() {
            fixed.push((format!("field.{kind}.{i}.addr"), d["addr"].as_str().unwrap().to_string()));
        }
    }
    let ports = FreePorts::new();
    let run = on_free_ports("formlog capture --scenario field-loopback --out c.mcap", &ports);
    for (key, addr) in &fixed {
        let set = run.split("--set '").find(|s| s.starts_with(&format!("{key}=")));
        let set = set.unwrap_or_else(|| panic!("{key} ({addr}) is not moved: {run}"));
        let port: u16 = set.rsplit(':').next().unwrap().trim_end_matches(['"', '\'', ' ']).parse().unwrap();
        let fixed_port: u16 = addr.rsplit(':').next().unwrap().parse().unwrap();
        assert!(!(17800..=17823).contains(&port), "{key} stays on a fixed port: {run}");
        assert_ne!(port, fixed_port, "{key}");
    }
    assert_eq!(run.matches("--set").count(), fixed.len(), "{run}");
    assert_eq!(on_free_ports("formlog info capture.mcap", &ports), "formlog info capture.mcap");
    let ros2 = on_free_ports("formlog emulate --scenario ros2-loopback", &ports);
    let router = ros2.split("tcp/127.0.0.1:").nth(1).expect("the router moved");
    let port: u16 = router.trim_end_matches(['"', ']', '\'', ' ']).parse().unwrap();
    assert_ne!(port, 7447, "{ros2}");
}

#[test]
fn the_rules_read_commands_as_documented() {
    let blocks = sh_blocks(
        "text\n```sh\ncargo run --release -- compare   # the main job\ncargo test --workspace\n```\n\
         1. Add:\n   ```sh\n   formlog golden add g --name a \\\n       --pins \"a # b\"\n   # a \
         comment\n   ```\n\
         ```yaml\nrun: x\n```\n```sh\nformlog emulate --truth t.mcap &   # devices\n\
         formlog diff a b   # differ (exit 1: they differ)\n```\n",
    );
    assert_eq!(
        blocks,
        [
            vec!["cargo run --release -- compare   # the main job", "cargo test --workspace"],
            vec!["formlog golden add g --name a --pins \"a # b\""],
            vec![
                "formlog emulate --truth t.mcap &   # devices",
                "formlog diff a b   # differ (exit 1: they differ)"
            ],
        ]
    );
    let steps: Vec<Option<Step>> = blocks.concat().iter().map(|c| step(c)).collect();
    let s = |w: &str, run: &str, background, expected| {
        Some(Step { written: w.into(), run: run.into(), background, expected })
    };
    assert_eq!(
        steps,
        [
            s("cargo run --release -- compare   # the main job", "formlog compare", false, 0),
            None,
            s(
                "formlog golden add g --name a --pins \"a # b\"",
                "formlog golden add g --name a --pins \"a # b\"",
                false,
                0
            ),
            s("formlog emulate --truth t.mcap &   # devices", "formlog emulate --truth t.mcap", true, 0),
            s("formlog diff a b   # differ (exit 1: they differ)", "formlog diff a b", false, 1),
        ]
    );
}

/// Waits for `child` at most `bound`; kills it when it overstays.
fn wait_bounded(child: &mut Child, bound: Duration) -> Option<ExitStatus> {
    let start = common::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return Some(status);
        }
        if start.elapsed() > bound {
            let _ = child.kill();
            let _ = child.wait();
            return None;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The end of a log file, for a failure message.
fn tail(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(20)..].join("\n")
}

/// Where the commands run and what they see.
struct Scratch {
    dir: PathBuf,
    logs: PathBuf,
    path: String,
    count: usize,
}

impl Scratch {
    fn spawn(&mut self, s: &Step) -> (Child, PathBuf, PathBuf) {
        self.count += 1;
        let out = self.logs.join(format!("{}.out", self.count));
        let err = self.logs.join(format!("{}.err", self.count));
        // `exec`: a background command is the process waited for (and killed if it hangs);
        // a foreground one may be a list (`a || b`, a `for` loop), run by the shell with
        // `-e`, so a failure inside a loop is not hidden by a later success.
        let (flags, script) =
            if s.background { ("-c", format!("exec {}", s.run)) } else { ("-ec", s.run.clone()) };
        let child = Command::new("sh")
            .arg(flags)
            .arg(script)
            .current_dir(&self.dir)
            .env("PATH", &self.path)
            .env_remove("CI")
            .stdin(Stdio::null())
            .stdout(File::create(&out).unwrap())
            .stderr(File::create(&err).unwrap())
            .spawn()
            .unwrap();
        (child, out, err)
    }

    fn check(s: &Step, status: Option<ExitStatus>, bound: Duration, round: u32, err: &Path) {
        let status = status.unwrap_or_else(|| {
            panic!("round {round}: `{}` did not end within {bound:?}; stderr:\n{}", s.written, tail(err))
        });
        assert_eq!(
            status.code(),
            Some(s.expected),
            "round {round}: `{}` ({status}); stderr:\n{}",
            s.written,
            tail(err)
        );
    }
}

#[test]
fn every_readme_command_runs_as_written_twice_in_one_directory() {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let readme = std::fs::read_to_string(format!("{root}/README.md")).unwrap();
    let blocks = sh_blocks(&readme);
    let mut skipped = Vec::new();
    let mut steps: Vec<Vec<Step>> = Vec::new();
    let ports = FreePorts::new();
    let mut ros2_live_blocks = 0;
    for block in &blocks {
        if is_ros2_live(block) {
            ros2_live_blocks += 1;
            #[cfg(not(feature = "ros2-live"))]
            {
                skipped.extend(block.iter().filter(|c| c.starts_with("cargo install")).cloned());
                ros2_live_refused();
                continue;
            }
        }
        let mut kept = Vec::new();
        for c in block {
            match step(c) {
                Some(s) => kept.push(Step { run: on_free_ports(&s.run, &ports), ..s }),
                None => skipped.push(c.clone()),
            }
        }
        steps.push(kept);
    }
    // The test command and the two installs, nothing more (see the rules above).
    assert_eq!(ros2_live_blocks, 1, "README.md: one ROS 2 live block");
    assert_eq!(skipped.len(), 3, "skipped: {skipped:?}");
    assert!(
        steps.iter().map(Vec::len).sum::<usize>() >= 30,
        "README.md's commands were not found: {blocks:?}"
    );

    let scratch = tempfile::tempdir().unwrap();
    let logs = tempfile::tempdir().unwrap();
    let bin = logs.path().join("bin");
    std::fs::create_dir(&bin).unwrap();
    std::os::unix::fs::symlink(env!("CARGO_BIN_EXE_formlog"), bin.join("formlog")).unwrap();
    std::os::unix::fs::symlink(Path::new(root).join("fixtures"), scratch.path().join("fixtures")).unwrap();
    let path = format!("{}:{}", bin.display(), std::env::var("PATH").unwrap_or_default());
    let mut sh = Scratch { dir: scratch.path().into(), logs: logs.path().into(), path, count: 0 };
    let git = |args: &[&str]| {
        let o = Command::new("git").args(args).current_dir(scratch.path()).output().unwrap();
        assert!(o.status.success(), "git {args:?}: {}", String::from_utf8_lossy(&o.stderr));
    };
    git(&["init", "-q"]);
    git(&["config", "user.name", "README test"]);
    git(&["config", "user.email", "readme@example.invalid"]);
    for round in 1..=2 {
        let start = common::now();
        for block in &steps {
            let mut background = Vec::new();
            for s in block {
                let (mut child, _, err) = sh.spawn(s);
                if s.background {
                    background.push((s, child, err));
                    continue;
                }
                let t = common::now();
                Scratch::check(s, wait_bounded(&mut child, COMMAND_BOUND), COMMAND_BOUND, round, &err);
                eprintln!("round {round}: {:>6.1} s  {}", t.elapsed().as_secs_f64(), s.written);
            }
            for (s, mut child, err) in background {
                Scratch::check(s, wait_bounded(&mut child, BACKGROUND_BOUND), BACKGROUND_BOUND, round, &err);
            }
        }
        eprintln!("round {round}: every README command in {:.1} s", start.elapsed().as_secs_f64());
    }
}
