//! The tests' third-party Python peers, installed by the tests themselves: the `rosbags`
//! package (bags), and for live ROS 2 `eclipse-zenoh` and `zenoh-ros2-sdk` beside it, each
//! set at pinned versions in a virtual environment of its own under the target directory
//! (`target/tmp/`), made from the package registry the first time a test asks for it and
//! reused afterwards. Nothing needs installing by hand but `python3` with its
//! `venv` module; the first run needs the registry (PyPI, or pip's configured index).
//!
//! Parallel tests make it once: a lock file serializes the making across threads and test
//! processes, and a marker file written last says the environment is complete (a run
//! killed halfway leaves no marker, so the next one starts afresh).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

/// The peer, as pip installs it. A new version means a new directory (its name holds it).
pub const ROSBAGS: &str = "rosbags==0.11.9";

/// The peer for files: the MCAP project's own Python reader.
pub const MCAP: &str = "mcap==1.3.0";

/// A Python interpreter that imports `mcap` ([`MCAP`]), made as [`rosbags_python`]'s is.
pub fn mcap_python() -> &'static Path {
    static MADE: OnceLock<Result<PathBuf, String>> = OnceLock::new();
    match MADE.get_or_init(|| ensure(&venv_dir(&[MCAP]), &[MCAP], &[])) {
        Ok(python) => python,
        Err(why) => panic!("{why}"),
    }
}

/// The live ROS 2 peers: a zenoh session (the router, raw subscribers) and an independent
/// rmw_zenoh implementation (publishers, subscribers, graph queries), with rosbags' CDR.
#[cfg(feature = "ros2-live")]
pub const ROS2_LIVE: [&str; 3] = [ROSBAGS, "eclipse-zenoh==1.10.2", "zenoh-ros2-sdk==0.1.8"];

/// The environment's directory under the target directory, named by its pins.
fn venv_dir(pins: &[&str]) -> PathBuf {
    let name: Vec<String> = pins.iter().map(|p| p.replace("==", "-")).collect();
    Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("python-{}", name.join("+")))
}

/// The interpreter of a virtual environment at `dir`.
fn interpreter(dir: &Path) -> PathBuf {
    dir.join("bin").join("python")
}

/// The marker written once the environment imports its peer; it holds the pins.
fn marker(dir: &Path) -> PathBuf {
    dir.join("formlog-ready")
}

/// A Python interpreter that imports `rosbags` (the pinned version, with what it needs):
/// the environment is made on the first call (about half a minute with a warm pip cache)
/// and reused by every later call and test run. Panics with what failed and what to do
/// when `python3 -m venv` or pip cannot make it (no `venv` module, no registry).
pub fn rosbags_python() -> &'static Path {
    static MADE: OnceLock<Result<PathBuf, String>> = OnceLock::new();
    match MADE.get_or_init(|| ensure(&venv_dir(&[ROSBAGS]), &[ROSBAGS], &[])) {
        Ok(python) => python,
        Err(why) => panic!("{why}"),
    }
}

/// A Python interpreter with the live ROS 2 peers ([`ROS2_LIVE`]), made as
/// [`rosbags_python`]'s is.
#[cfg(feature = "ros2-live")]
pub fn ros2_live_python() -> &'static Path {
    static MADE: OnceLock<Result<PathBuf, String>> = OnceLock::new();
    match MADE.get_or_init(|| ensure(&venv_dir(&ROS2_LIVE), &ROS2_LIVE, &[])) {
        Ok(python) => python,
        Err(why) => panic!("{why}"),
    }
}

/// Makes the environment at `dir` unless a complete one is there, under the lock; `pip_env`
/// is added to pip's environment (a test points it at a registry that is not there).
fn ensure(dir: &Path, pins: &[&str], pip_env: &[(&str, &str)]) -> Result<PathBuf, String> {
    let pinned = pins.join(" ");
    std::fs::create_dir_all(dir.parent().unwrap()).map_err(|e| format!("{}: {e}", dir.display()))?;
    let _lock = Lock::take(&PathBuf::from(format!("{}.lock", dir.display())))?;
    if std::fs::read_to_string(marker(dir)).is_ok_and(|m| m == pinned) {
        return Ok(interpreter(dir));
    }
    if dir.exists() {
        std::fs::remove_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    }
    eprintln!("making {} for the tests' Python peers ({pinned} from the package registry)", dir.display());
    let venv = Command::new("python3").args(["-m", "venv"]).arg(dir).output();
    succeeded(
        venv,
        &format!("`python3 -m venv {}`", dir.display()),
        "the tests need python3 with its venv module (Debian and Ubuntu: apt-get install python3-venv)",
    )?;
    let pip = Command::new(interpreter(dir))
        .args(["-m", "pip", "install", "--quiet", "--disable-pip-version-check"])
        .args(pins)
        .envs(pip_env.iter().copied())
        .output();
    succeeded(
        pip,
        &format!("`pip install {pinned}` into {}", dir.display()),
        "the first test run needs the package registry (PyPI, or PIP_INDEX_URL): is it reachable?",
    )?;
    // The first pin is the environment's own peer: it must import.
    let module = pins[0].split("==").next().unwrap_or_default().replace('-', "_");
    let import = Command::new(interpreter(dir)).args(["-c", &format!("import {module}")]).output();
    succeeded(import, &format!("{pinned} in {}", dir.display()), "it installed but does not import")?;
    std::fs::write(marker(dir), &pinned).map_err(|e| format!("{}: {e}", marker(dir).display()))?;
    Ok(interpreter(dir))
}

/// Ok when the command ran and exited 0; otherwise one message: what failed, the advice,
/// and the end of its stderr.
fn succeeded(o: std::io::Result<Output>, what: &str, advice: &str) -> Result<(), String> {
    match o {
        Ok(o) if o.status.success() => Ok(()),
        Ok(o) => {
            let err = String::from_utf8_lossy(&o.stderr);
            let tail: Vec<&str> = err.lines().rev().take(5).collect();
            let tail: Vec<&str> = tail.into_iter().rev().collect();
            Err(format!("{what} failed ({}): {advice}\n{}", o.status, tail.join("\n")))
        }
        Err(e) => Err(format!("{what} could not start ({e}): {advice}")),
    }
}

/// An exclusive lock on a file (`flock`), held until dropped: other threads and
/// processes taking it wait.
struct Lock(std::fs::File);

impl Lock {
    fn take(path: &Path) -> Result<Lock, String> {
        use std::os::fd::AsRawFd;
        let file = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(path)
            .map_err(|e| format!("{}: {e}", path.display()))?;
        // SAFETY: flock on a descriptor this File owns and keeps open while locked.
        if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX) } != 0 {
            return Err(format!("{}: {}", path.display(), std::io::Error::last_os_error()));
        }
        Ok(Lock(file))
    }
}

impl Drop for Lock {
    fn drop(&mut self) {
        use std::os::fd::AsRawFd;
        // SAFETY: as in take; closing the file would release it too.
        unsafe { libc::flock(self.0.as_raw_fd(), libc::LOCK_UN) };
    }
}

#[test]
fn the_environment_is_made_once_and_imports_the_pinned_rosbags() {
    let python = rosbags_python();
    assert!(python.starts_with(env!("CARGO_TARGET_TMPDIR")), "{}", python.display());
    let o = Command::new(python)
        .args(["-c", "from importlib.metadata import version; print(version('rosbags'))"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let want = ROSBAGS.split("==").nth(1).unwrap();
    assert_eq!(String::from_utf8_lossy(&o.stdout).trim(), want);
    // A second call, from a fresh start of `ensure`, finds it complete and makes nothing.
    let dir = venv_dir(&[ROSBAGS]);
    let before = std::fs::metadata(marker(&dir)).unwrap().modified().unwrap();
    assert_eq!(ensure(&dir, &[ROSBAGS], &[]).unwrap(), python);
    assert_eq!(std::fs::metadata(marker(&dir)).unwrap().modified().unwrap(), before);
}

#[test]
fn an_unreachable_registry_fails_saying_so_and_leaves_no_marker() {
    let dir = tempfile::tempdir().unwrap();
    let venv = dir.path().join("venv");
    // A loopback port nothing listens on, no local wheels, no retries.
    let index = format!("http://127.0.0.1:{}/simple", crate::common::free_port());
    let env = [("PIP_INDEX_URL", index.as_str()), ("PIP_FIND_LINKS", ""), ("PIP_RETRIES", "0")];
    let err = ensure(&venv, &[ROSBAGS], &env).unwrap_err();
    assert!(err.starts_with(&format!("`pip install {ROSBAGS}` into {}", venv.display())), "{err}");
    assert!(err.contains("the package registry"), "{err}");
    assert!(!marker(&venv).exists(), "an environment that failed is not marked complete");
}
