//! Output files that are never left half-written, never replace what they must not, and
//! always name themselves in errors: written to `NAME.partial` (held by an exclusive lock,
//! so two writers of one name cannot share it), synced, and renamed when complete — without
//! replacing a file that appeared meanwhile unless `--force`; removed on failure or signal.

use crate::exit::InputError;
use formlog_core::WriteFailed;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// The longest a flushed chunk may sit in the OS cache before it is synced to disk.
const SYNC_INTERVAL: Duration = Duration::from_secs(1);

/// A buffered file whose `flush` also syncs it to disk, at most once per
/// [`SYNC_INTERVAL`] of wall time (the MCAP writer flushes at every closed chunk: a killed
/// process loses nothing flushed; a power cut loses at most the last second).
pub(crate) struct SyncingFile {
    inner: BufWriter<File>,
    last_sync: Instant,
}

/// The monotonic clock now, for [`SyncingFile`]: it decides when to sync, never what is
/// written (docs/RULES.md §3, "Where clocks are read").
#[allow(clippy::disallowed_methods)] // when to sync: RULES §3
fn synced_now() -> Instant {
    Instant::now()
}

impl SyncingFile {
    fn new(file: File) -> Self {
        SyncingFile { inner: BufWriter::with_capacity(1 << 20, file), last_sync: synced_now() }
    }

    /// Flushes and syncs now.
    pub(crate) fn sync(&mut self) -> std::io::Result<()> {
        self.inner.flush()?;
        self.inner.get_ref().sync_all()?;
        self.last_sync = synced_now();
        Ok(())
    }
}

impl Write for SyncingFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.inner.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()?;
        if self.last_sync.elapsed() >= SYNC_INTERVAL {
            self.inner.get_ref().sync_data()?;
            self.last_sync = synced_now();
        }
        Ok(())
    }
}

impl Seek for SyncingFile {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.inner.seek(pos)
    }
}

/// The partial files of this process not yet committed: removed if a signal ends it. The
/// lock is also held across a commit, so a signal never removes a file being renamed.
static UNFINISHED: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn unfinished() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    UNFINISHED.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// Removes every unfinished output and exits with `code` (the signal handler's job).
pub(crate) fn abandon_all_and_exit(code: i32) -> ! {
    let list = unfinished();
    for p in list.iter() {
        // A bag is a directory (`export`); every other output is a file.
        let _ = if p.is_dir() { std::fs::remove_dir_all(p) } else { std::fs::remove_file(p) };
    }
    let names: Vec<String> = list.iter().map(|p| p.display().to_string()).collect();
    if names.is_empty() {
        eprintln!("formlog: interrupted");
    } else {
        eprintln!("formlog: interrupted; removed the unfinished {}", names.join(", "));
    }
    std::process::exit(code)
}

/// `NAME.partial` for `NAME`.
pub(crate) fn partial_path(target: &Path) -> PathBuf {
    let mut partial = target.as_os_str().to_owned();
    partial.push(".partial");
    PathBuf::from(partial)
}

/// Refuses an output (`flag`) that is the input, or whose partial file is: writing it would
/// destroy the data being read.
pub(crate) fn refuse_input_as_output(flag: &str, out: &Path, input: &Path) -> Result<(), InputError> {
    let same = |p: &Path| match (std::fs::canonicalize(p), std::fs::canonicalize(input)) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    };
    if same(out) || same(&partial_path(out)) {
        return Err(InputError(format!(
            "{flag} {}: would overwrite the input {}; write to another name",
            out.display(),
            input.display()
        )));
    }
    Ok(())
}

/// The refusal when `target` appeared while its `partial` (a `what`) was being written:
/// the target is left untouched and the new output kept under its partial name.
fn appeared_meanwhile(target: &Path, partial: &Path, what: &str, force_does: &str) -> anyhow::Error {
    InputError(format!(
        "{}: appeared while formlog was writing it and is left untouched; the new {what} is \
            kept as {} (pass --force to {force_does})",
        target.display(),
        partial.display()
    ))
    .into()
}

/// An output being written under a temporary name.
pub(crate) struct PartialOutput {
    target: PathBuf,
    partial: PathBuf,
    force: bool,
    committed: bool,
}

impl PartialOutput {
    /// Refuses an existing `target` unless `force`; opens and locks `target.partial`.
    pub(crate) fn create(target: &Path, force: bool) -> anyhow::Result<(Self, SyncingFile)> {
        if target.is_dir() {
            return Err(InputError(format!(
                "{}: is a directory; give a file name for the output",
                target.display()
            ))
            .into());
        }
        if target.exists() && !force {
            return Err(InputError(format!(
                "{}: already exists; pass --force to overwrite it",
                target.display()
            ))
            .into());
        }
        let partial = partial_path(target);
        // The list stays locked from before the file exists until it is listed: a signal
        // meanwhile waits, so it never finds the file on disk but not in the list (and
        // leaves it behind).
        let mut list = unfinished();
        let file = open_partial(&partial, force)?;
        take_partial(&file, &partial)?;
        // Ours from here on: removed on failure.
        list.push(partial.clone());
        drop(list);
        let output = PartialOutput { target: target.to_path_buf(), partial, force, committed: false };
        file.set_len(0).map_err(|e| output.named(e))?;
        Ok((output, SyncingFile::new(file)))
    }

    fn named(&self, e: std::io::Error) -> anyhow::Error {
        anyhow::anyhow!("{}: cannot write: {e}", self.target.display())
    }

    /// Ends an output whose writing stopped with `e`, and returns the error to print. When
    /// the disk refused a write (a [`WriteFailed`] among its causes: no space left, an I/O
    /// error, a file-size limit), the partial file is kept, since its closed chunks are
    /// whole and may be all there is of a run (a capture's cannot be made again), and the one
    /// line names it, the OS reason, `done` (what was done all the same, e.g. "robots
    /// stopped"; empty for nothing) and the `formlog recover` that salvages it. Any other
    /// failure removes the partial file and returns `e` as it was.
    pub(crate) fn failed(mut self, e: anyhow::Error, done: &str) -> anyhow::Error {
        let Some(refused) = WriteFailed::find(e.as_ref()) else { return e };
        let line = kept_line(&self.partial, &self.target, &refused.0, done);
        self.keep();
        InputError(line).into()
    }

    /// Leaves the partial file where it is (no longer removed when dropped or on a signal).
    fn keep(&mut self) {
        let mut list = unfinished();
        list.retain(|p| p != &self.partial);
        self.committed = true;
    }

    /// Syncs the file and renames it to its final name; without `--force` a target that
    /// appeared meanwhile is not replaced (the output is then kept as `NAME.partial`).
    pub(crate) fn commit(mut self, mut file: SyncingFile) -> anyhow::Result<()> {
        if let Err(e) = file.sync() {
            // The disk refused the last bytes: the partial file keeps the whole chunks.
            let line = kept_line(&self.partial, &self.target, &e, "");
            drop(file);
            self.keep();
            return Err(InputError(line).into());
        }
        let mut list = unfinished();
        let renamed = if self.force {
            std::fs::rename(&self.partial, &self.target)
        } else {
            rename_noreplace(&self.partial, &self.target)
        };
        match renamed {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                list.retain(|p| p != &self.partial);
                self.committed = true; // complete: kept under its partial name
                return Err(appeared_meanwhile(&self.target, &self.partial, "output", "overwrite"));
            }
            Err(e) => return Err(self.named(e)),
        }
        list.retain(|p| p != &self.partial);
        self.committed = true;
        // The lock on the partial is released only now, after the rename (see take_partial).
        drop(file);
        Ok(())
    }
}

impl Drop for PartialOutput {
    fn drop(&mut self) {
        if !self.committed {
            let mut list = unfinished();
            let _ = std::fs::remove_file(&self.partial);
            list.retain(|p| p != &self.partial);
        }
    }
}

/// The one line of a recording whose disk refused a write: the partial file, the OS
/// reason, what was `done` all the same, and how to salvage it.
fn kept_line(partial: &Path, target: &Path, reason: &std::io::Error, done: &str) -> String {
    let done = if done.is_empty() { String::new() } else { format!("; {done}") };
    format!(
        "{p}: cannot write: {reason}{done}; the recording so far is kept in {p}: `formlog recover {p} \
            --out {t}` salvages it to its last whole chunk",
        p = partial.display(),
        t = target.display()
    )
}

/// Opens `partial` for writing, without truncating it: it may be another writer's.
fn open_partial(partial: &Path, force: bool) -> Result<File, InputError> {
    // An existing NAME.partial may be a killed recording worth recovering: never reuse it
    // without --force.
    let mut options = std::fs::OpenOptions::new();
    options.write(true);
    if force {
        options.create(true);
    } else {
        options.create_new(true);
    }
    options.open(partial).map_err(|e| {
        if e.kind() == std::io::ErrorKind::AlreadyExists {
            InputError(format!(
                "{}: already exists (an unfinished recording? `formlog recover` salvages it \
                    to another name); pass --force to overwrite it",
                partial.display()
            ))
        } else {
            InputError(format!("{}: cannot create: {e}", partial.display()))
        }
    })
}

/// Takes `partial` for this process: an exclusive lock, then a check that the name still
/// refers to the locked file (a writer that finished meanwhile renamed it away).
fn take_partial(file: &File, partial: &Path) -> Result<(), InputError> {
    let busy = || {
        InputError(format!(
            "{}: another formlog process is writing this output; wait for it to finish or \
                choose another --out",
            partial.display()
        ))
    };
    try_lock(file).map_err(|e| match e.kind() {
        std::io::ErrorKind::WouldBlock => busy(),
        _ => InputError(format!("{}: cannot lock: {e}", partial.display())),
    })?;
    if !same_file(file, partial) {
        return Err(busy());
    }
    Ok(())
}

#[cfg(unix)]
fn try_lock(file: &File) -> std::io::Result<()> {
    use std::os::fd::AsRawFd;
    // SAFETY: flock on a descriptor this File owns; no memory is passed.
    match unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } {
        0 => Ok(()),
        _ => Err(std::io::Error::last_os_error()),
    }
}

#[cfg(not(unix))]
fn try_lock(_file: &File) -> std::io::Result<()> {
    Ok(())
}

#[cfg(unix)]
fn same_file(file: &File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (file.metadata(), std::fs::metadata(path)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

#[cfg(not(unix))]
fn same_file(_file: &File, path: &Path) -> bool {
    path.exists()
}

/// Renames `from` to `to` unless `to` exists (then `AlreadyExists`), atomically.
fn rename_noreplace(from: &Path, to: &Path) -> std::io::Result<()> {
    #[cfg(target_os = "linux")]
    match renameat2_noreplace(from, to) {
        // A file system without RENAME_NOREPLACE: a hard link is just as exclusive.
        Err(e) if matches!(e.raw_os_error(), Some(libc::EINVAL | libc::ENOSYS)) => {}
        other => return other,
    }
    std::fs::hard_link(from, to)?;
    std::fs::remove_file(from)
}

#[cfg(target_os = "linux")]
fn renameat2_noreplace(from: &Path, to: &Path) -> std::io::Result<()> {
    renameat2(from, to, libc::RENAME_NOREPLACE)
}

#[cfg(target_os = "linux")]
fn renameat2(from: &Path, to: &Path, flags: libc::c_uint) -> std::io::Result<()> {
    use std::ffi::CString;
    use std::os::unix::ffi::OsStrExt;
    let c = |p: &Path| {
        CString::new(p.as_os_str().as_bytes())
            .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidInput, e))
    };
    let (from, to) = (c(from)?, c(to)?);
    // SAFETY: both paths are NUL-terminated strings that outlive the call.
    let rc = unsafe { libc::renameat2(libc::AT_FDCWD, from.as_ptr(), libc::AT_FDCWD, to.as_ptr(), flags) };
    match rc {
        0 => Ok(()),
        _ => Err(std::io::Error::last_os_error()),
    }
}

/// Writes `target` through `target.partial` with `write` (given the partial's path): renamed
/// when complete, removed on failure or signal; errors name `target`. For outputs that a
/// library writes by path (the SVG figures).
pub(crate) fn write_via_partial(
    target: &Path,
    write: impl FnOnce(&Path) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let partial = partial_path(target);
    unfinished().push(partial.clone());
    let result = write(&partial).and_then(|()| {
        let synced = File::open(&partial).and_then(|f| f.sync_all());
        synced.and_then(|()| std::fs::rename(&partial, target)).map_err(Into::into)
    });
    let mut list = unfinished();
    list.retain(|p| p != &partial);
    result.map_err(|e| {
        let _ = std::fs::remove_file(&partial);
        anyhow::anyhow!("{}: cannot write: {}", target.display(), crate::exit::one_line(&e))
    })
}

/// An output directory being written under `DIR.partial` (a rosbag2 bag): renamed to its
/// name when complete, removed on failure or signal. Without `--force` an existing `DIR`
/// is refused and never replaced; with it, only a directory that holds a bag (its
/// `metadata.yaml` and storage files, nothing else) is replaced, so a mistyped `--out` can
/// never remove unrelated files.
pub(crate) struct PartialDir {
    target: PathBuf,
    partial: PathBuf,
    force: bool,
    /// The partial directory, opened and locked (`flock`) against a second writer.
    lock: File,
    committed: bool,
}

impl PartialDir {
    /// Checks `target`, then creates and locks `target.partial` (empty).
    pub(crate) fn create(target: &Path, force: bool) -> anyhow::Result<Self> {
        if target.is_file() {
            return Err(InputError(format!(
                "{}: is a file; give a directory name for the bag",
                target.display()
            ))
            .into());
        }
        if target.exists() {
            if !force {
                return Err(InputError(format!(
                    "{}: already exists; pass --force to replace it",
                    target.display()
                ))
                .into());
            }
            refuse_unless_bag(target)?;
        }
        let partial = partial_path(target);
        if partial.exists() {
            take_stale_partial(&partial, force)?;
        }
        std::fs::create_dir(&partial)
            .map_err(|e| InputError(format!("{}: cannot create: {e}", partial.display())))?;
        let lock = match File::open(&partial) {
            Ok(f) => f,
            Err(e) => {
                let _ = std::fs::remove_dir(&partial);
                return Err(anyhow::anyhow!("{}: cannot open: {e}", partial.display()));
            }
        };
        // Ours from here on: removed on failure or signal.
        unfinished().push(partial.clone());
        let output = PartialDir { target: target.to_path_buf(), partial, force, lock, committed: false };
        take_partial(&output.lock, &output.partial)?;
        Ok(output)
    }

    /// The directory to write into.
    pub(crate) fn path(&self) -> &Path {
        &self.partial
    }

    /// Syncs the directory and gives it its name: atomically, never over a `DIR` that
    /// appeared meanwhile (without `--force`), and with `--force` by exchanging it with the
    /// bag it replaces, which is then removed.
    pub(crate) fn commit(mut self) -> anyhow::Result<()> {
        let named = |e: std::io::Error| anyhow::anyhow!("{}: cannot write: {e}", self.target.display());
        self.lock.sync_all().map_err(named)?;
        let mut list = unfinished();
        let replaced = self.force && self.target.exists();
        let renamed = if replaced {
            exchange(&self.partial, &self.target)
        } else {
            rename_dir_noreplace(&self.partial, &self.target)
        };
        match renamed {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                list.retain(|p| p != &self.partial);
                self.committed = true; // complete: kept under its partial name
                return Err(appeared_meanwhile(&self.target, &self.partial, "bag", "replace it"));
            }
            Err(e) => return Err(named(e)),
        }
        self.committed = true;
        if replaced {
            // The partial name now holds the old bag.
            std::fs::remove_dir_all(&self.partial).map_err(named)?;
        }
        list.retain(|p| p != &self.partial);
        Ok(())
    }
}

impl Drop for PartialDir {
    fn drop(&mut self) {
        if !self.committed {
            let mut list = unfinished();
            let _ = std::fs::remove_dir_all(&self.partial);
            list.retain(|p| p != &self.partial);
        }
    }
}

/// True for the files a rosbag2 directory holds: `metadata.yaml` and its storage files.
fn is_bag_file(name: &str) -> bool {
    name == "metadata.yaml"
        || [".mcap", ".db3", ".mcap.zstd", ".db3.zstd"].iter().any(|ext| name.ends_with(ext))
}

/// Refuses to replace `dir` unless it is a bag: a `metadata.yaml` and bag files only.
fn refuse_unless_bag(dir: &Path) -> Result<(), InputError> {
    let not_bag = |why: String| {
        InputError(format!(
            "{}: {why}; not a rosbag2 directory, so it is not replaced, even with --force",
            dir.display()
        ))
    };
    let entries =
        std::fs::read_dir(dir).map_err(|e| InputError(format!("{}: cannot read: {e}", dir.display())))?;
    let mut has_metadata = false;
    for entry in entries {
        let entry = entry.map_err(|e| InputError(format!("{}: cannot read: {e}", dir.display())))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let is_file = entry.file_type().is_ok_and(|t| t.is_file());
        if !is_file || !is_bag_file(&name) {
            return Err(not_bag(format!("it holds {name}")));
        }
        has_metadata |= name == "metadata.yaml";
    }
    if !has_metadata {
        return Err(not_bag("it has no metadata.yaml".into()));
    }
    Ok(())
}

/// A `DIR.partial` left by a killed export: refused without `--force`; with it removed,
/// unless another process holds it or it holds anything but bag files.
fn take_stale_partial(partial: &Path, force: bool) -> Result<(), InputError> {
    if !force {
        return Err(InputError(format!(
            "{}: already exists (a killed export?); remove it or pass --force",
            partial.display()
        )));
    }
    let dir =
        File::open(partial).map_err(|e| InputError(format!("{}: cannot open: {e}", partial.display())))?;
    take_partial(&dir, partial)?;
    for entry in std::fs::read_dir(partial)
        .map_err(|e| InputError(format!("{}: cannot read: {e}", partial.display())))?
    {
        let entry = entry.map_err(|e| InputError(format!("{}: cannot read: {e}", partial.display())))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if !entry.file_type().is_ok_and(|t| t.is_file()) || !is_bag_file(&name) {
            return Err(InputError(format!(
                "{}: holds {name}, not an unfinished bag; not removed, even with --force",
                partial.display()
            )));
        }
    }
    std::fs::remove_dir_all(partial)
        .map_err(|e| InputError(format!("{}: cannot remove: {e}", partial.display())))
}

/// Renames the directory `from` to `to` unless `to` exists (then `AlreadyExists`):
/// atomically on Linux; elsewhere checked just before the rename.
fn rename_dir_noreplace(from: &Path, to: &Path) -> std::io::Result<()> {
    #[cfg(target_os = "linux")]
    match renameat2_noreplace(from, to) {
        Err(e) if matches!(e.raw_os_error(), Some(libc::EINVAL | libc::ENOSYS)) => {}
        other => return other,
    }
    if to.exists() {
        return Err(std::io::ErrorKind::AlreadyExists.into());
    }
    std::fs::rename(from, to)
}

/// Swaps two directories atomically (`renameat2(RENAME_EXCHANGE)` on Linux; elsewhere the
/// old one is moved aside first).
fn exchange(a: &Path, b: &Path) -> std::io::Result<()> {
    #[cfg(target_os = "linux")]
    match renameat2(a, b, libc::RENAME_EXCHANGE) {
        Err(e) if matches!(e.raw_os_error(), Some(libc::EINVAL | libc::ENOSYS)) => {}
        other => return other,
    }
    let aside = partial_path(a);
    std::fs::rename(b, &aside)?;
    std::fs::rename(a, b)?;
    std::fs::rename(&aside, a)
}
