//! Output files that are never left half-written: written to `NAME.partial`, synced and
//! renamed when complete, removed on failure.

use crate::exit::InputError;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The longest a flushed chunk may sit in the OS cache before it is synced to disk.
const SYNC_INTERVAL: Duration = Duration::from_secs(1);

/// A buffered file whose `flush` also syncs it to disk, at most once per
/// [`SYNC_INTERVAL`] of wall time (the MCAP writer flushes at every closed chunk: a killed
/// process loses nothing flushed; a power cut loses at most the last second).
pub struct SyncingFile {
    inner: BufWriter<File>,
    last_sync: Instant,
}

impl SyncingFile {
    fn new(file: File) -> Self {
        SyncingFile { inner: BufWriter::with_capacity(1 << 20, file), last_sync: Instant::now() }
    }

    /// Flushes and syncs now.
    pub fn sync(&mut self) -> std::io::Result<()> {
        self.inner.flush()?;
        self.inner.get_ref().sync_all()?;
        self.last_sync = Instant::now();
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
            self.last_sync = Instant::now();
        }
        Ok(())
    }
}

impl Seek for SyncingFile {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.inner.seek(pos)
    }
}

/// An output being written under a temporary name.
pub struct PartialOutput {
    target: PathBuf,
    partial: PathBuf,
    committed: bool,
}

impl PartialOutput {
    /// Refuses an existing `target` unless `force`; opens `target.partial`.
    pub fn create(target: &Path, force: bool) -> anyhow::Result<(Self, SyncingFile)> {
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
        let mut partial = target.as_os_str().to_owned();
        partial.push(".partial");
        let partial = PathBuf::from(partial);
        // An existing NAME.partial may be a killed recording worth recovering: never
        // truncate it without --force.
        let mut options = std::fs::OpenOptions::new();
        options.write(true);
        if force {
            options.create(true).truncate(true);
        } else {
            options.create_new(true);
        }
        let file = options.open(&partial).map_err(|e| {
            if e.kind() == std::io::ErrorKind::AlreadyExists {
                InputError(format!(
                    "{}: already exists (an unfinished recording? `formlog recover` salvages it to another name); pass --force to overwrite it",
                    partial.display()
                ))
            } else {
                InputError(format!("{}: cannot create: {e}", partial.display()))
            }
        })?;
        Ok((
            PartialOutput { target: target.to_path_buf(), partial, committed: false },
            SyncingFile::new(file),
        ))
    }

    /// Syncs the file and renames it to its final name.
    pub fn commit(mut self, mut file: SyncingFile) -> anyhow::Result<()> {
        let named =
            |e: std::io::Error| anyhow::anyhow!("{}: cannot finish writing: {e}", self.target.display());
        file.sync().map_err(named)?;
        drop(file);
        std::fs::rename(&self.partial, &self.target).map_err(named)?;
        self.committed = true;
        Ok(())
    }
}

impl Drop for PartialOutput {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_file(&self.partial);
        }
    }
}
