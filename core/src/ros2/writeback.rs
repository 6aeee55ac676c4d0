//! A file whose written part goes to disk while the rest is still being written, so that
//! the sync at its end waits for the last few megabytes instead of the whole file. A bag
//! is tens of megabytes: synced only at the end, its sync took a fifth of the export
//! (bench/ros2_export.sh). A second thread syncs the file each time another stretch has
//! been written; the writer never waits for it. (`sync_file_range`, tried first, left the
//! final sync as long as before on this machine's ext4 disk.)

use std::fs::File;
use std::io::{Seek, SeekFrom, Write};
use std::sync::mpsc::{sync_channel, SyncSender, TrySendError};
use std::thread::JoinHandle;

/// How much is written between two background syncs: large enough that they are few,
/// small enough that the last stretch syncs in a few milliseconds.
const STRETCH: u64 = 4 << 20;

/// A [`File`] whose pages go to disk in stretches of [`STRETCH`] as it grows. Give it a
/// buffer in front: it counts the bytes of each write call.
pub(crate) struct WritebackFile {
    file: File,
    /// Bytes written since the last sync was asked for.
    unsynced: u64,
    /// Asks the syncing thread for one more sync; `None` when the file could not be
    /// cloned for it (the file is then synced at the end only).
    syncer: Option<(SyncSender<()>, JoinHandle<()>)>,
}

impl WritebackFile {
    pub(crate) fn new(file: File) -> Self {
        let syncer = file.try_clone().ok().map(|clone| {
            // One request waiting is enough: a sync covers everything written before it.
            let (tx, rx) = sync_channel::<()>(1);
            // Failures are left to the final sync, which reports them.
            let handle = std::thread::spawn(move || rx.iter().for_each(|()| drop(clone.sync_data())));
            (tx, handle)
        });
        WritebackFile { file, unsynced: 0, syncer }
    }

    /// The file, for its final sync, once the syncing thread has stopped.
    pub(crate) fn into_file(mut self) -> File {
        if let Some((tx, handle)) = self.syncer.take() {
            drop(tx);
            let _ = handle.join();
        }
        self.file
    }

    fn sync_in_background(&mut self) {
        if self.unsynced < STRETCH {
            return;
        }
        if let Some((tx, _)) = &self.syncer {
            match tx.try_send(()) {
                Ok(()) | Err(TrySendError::Full(())) => self.unsynced = 0,
                Err(TrySendError::Disconnected(())) => self.syncer = None,
            }
        }
    }
}

impl Write for WritebackFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.file.write(buf)?;
        self.unsynced += n as u64;
        self.sync_in_background();
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
    }
}

impl Seek for WritebackFile {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.file.seek(pos)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Read;

    #[test]
    fn what_is_written_and_patched_is_what_the_file_holds() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f");
        let mut w = WritebackFile::new(File::create_new(&path).unwrap());
        let block: Vec<u8> = (0..=255u8).cycle().take(1 << 20).collect();
        for _ in 0..9 {
            w.write_all(&block).unwrap();
        }
        assert!(w.syncer.is_some(), "the syncing thread runs");
        w.seek(SeekFrom::Start(3)).unwrap();
        w.write_all(b"xyz").unwrap();
        w.seek(SeekFrom::End(0)).unwrap();
        w.write_all(b"end").unwrap();
        w.into_file().sync_all().unwrap();
        let mut back = Vec::new();
        File::open(&path).unwrap().read_to_end(&mut back).unwrap();
        assert_eq!(back.len(), 9 * block.len() + 3);
        assert_eq!(&back[..6], &[0, 1, 2, b'x', b'y', b'z']);
        assert_eq!(&back[6..block.len()], &block[6..]);
        assert_eq!(&back[back.len() - 3..], b"end");
    }
}
