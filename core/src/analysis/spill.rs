//! The diff's backlog of one topic on one side: a first-in first-out queue of messages that
//! keeps what fits a memory budget shared by every queue of the diff and appends the rest to
//! a temporary file, so a topic on which one recording runs far ahead of the other costs
//! disk, not memory. The file has no name (`tempfile::tempfile`): the system frees it when
//! the process ends, however it ends (Ctrl-C exits without running destructors).

use std::collections::VecDeque;
use std::fs::File;
use std::io::{self, BufReader, BufWriter, Read, Seek, SeekFrom, Write};

/// One message waiting for its partner in the other recording.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Pending {
    /// Log time, ns.
    pub log_time: u64,
    /// The channel's message encoding is JSON.
    pub json: bool,
    /// The payload.
    pub raw: Vec<u8>,
}

impl Pending {
    /// Bytes of memory this message counts for against the budget: payload and bookkeeping.
    fn cost(&self) -> usize {
        self.raw.len() + std::mem::size_of::<Pending>()
    }
}

/// The memory every queue of one diff shares, in bytes of held messages.
#[derive(Debug)]
pub(crate) struct Budget {
    limit: usize,
    held: usize,
}

impl Budget {
    /// A budget of `limit` bytes, none of it used.
    pub fn new(limit: usize) -> Self {
        Budget { limit, held: 0 }
    }

    /// Bytes held in memory now.
    #[cfg(test)]
    pub fn held(&self) -> usize {
        self.held
    }

    fn fits(&self, p: &Pending) -> bool {
        self.held + p.cost() <= self.limit
    }
}

/// Bytes before each spilled payload: log time (u64), JSON flag (u8), length (u32).
const HEADER: usize = 13;
/// Write buffer of a spill file.
const WRITE_BUFFER: usize = 64 << 10;

/// A first-in first-out queue of messages, in memory up to the shared budget, then on disk.
/// Every message in memory is older than every message on disk, so order is kept.
#[derive(Debug, Default)]
pub(crate) struct SpillQueue {
    mem: VecDeque<Pending>,
    disk: Option<Disk>,
    len: u64,
}

impl SpillQueue {
    /// Messages in the queue, in memory and on disk.
    pub fn len(&self) -> u64 {
        self.len
    }

    /// Appends a message: to memory when nothing waits on disk and the budget has room,
    /// else to the spill file (created the first time).
    pub fn push(&mut self, p: Pending, budget: &mut Budget) -> io::Result<()> {
        self.len += 1;
        let on_disk = self.disk.as_ref().map_or(0, |d| d.unread);
        if on_disk == 0 && budget.fits(&p) {
            budget.held += p.cost();
            self.mem.push_back(p);
            return Ok(());
        }
        let disk = match &mut self.disk {
            Some(d) => d,
            None => self.disk.insert(Disk::new()?),
        };
        disk.append(&p)
    }

    /// Removes and returns the oldest message.
    pub fn pop(&mut self, budget: &mut Budget) -> io::Result<Option<Pending>> {
        self.load(budget, usize::MAX)?;
        let p = self.mem.pop_front();
        if let Some(p) = &p {
            budget.held -= p.cost();
            self.len -= 1;
        }
        Ok(p)
    }

    /// The oldest message, left in the queue (read back alone if it was on disk).
    pub fn front(&mut self, budget: &mut Budget) -> io::Result<Option<&Pending>> {
        self.load(budget, 1)?;
        Ok(self.mem.front())
    }

    /// Bytes in the spill file now (0 when nothing was spilled or all of it was read back).
    #[cfg(test)]
    pub fn disk_bytes(&mut self) -> io::Result<u64> {
        match &mut self.disk {
            Some(d) => {
                d.writer.flush()?;
                Ok(d.writer.get_ref().metadata()?.len())
            }
            None => Ok(0),
        }
    }

    /// When memory is empty, reads up to `most` of the next messages back from disk.
    fn load(&mut self, budget: &mut Budget, most: usize) -> io::Result<()> {
        match &mut self.disk {
            Some(d) if self.mem.is_empty() && d.unread > 0 => d.refill(&mut self.mem, budget, most),
            _ => Ok(()),
        }
    }
}

/// The spilled part of a queue: records appended at the end, read back from `read_at`.
#[derive(Debug)]
struct Disk {
    writer: BufWriter<File>,
    read_at: u64,
    unread: u64,
}

impl Disk {
    fn new() -> io::Result<Self> {
        Ok(Disk {
            writer: BufWriter::with_capacity(WRITE_BUFFER, tempfile::tempfile()?),
            read_at: 0,
            unread: 0,
        })
    }

    fn append(&mut self, p: &Pending) -> io::Result<()> {
        let len = u32::try_from(p.raw.len()).map_err(|_| io::Error::other("message over 4 GiB"))?;
        self.writer.write_all(&p.log_time.to_le_bytes())?;
        self.writer.write_all(&[u8::from(p.json)])?;
        self.writer.write_all(&len.to_le_bytes())?;
        self.writer.write_all(&p.raw)?;
        self.unread += 1;
        Ok(())
    }

    /// Moves up to `most` messages from disk to `mem` (empty) while the budget has room, at
    /// least one.
    /// Once everything spilled has been read back the file is emptied, so it holds at most
    /// what has waited on disk since it last ran dry.
    fn refill(&mut self, mem: &mut VecDeque<Pending>, budget: &mut Budget, most: usize) -> io::Result<()> {
        self.writer.flush()?;
        let file = self.writer.get_mut();
        file.seek(SeekFrom::Start(self.read_at))?;
        let mut r = BufReader::new(&*file);
        while self.unread > 0 && mem.len() < most {
            let mut head = [0u8; HEADER];
            r.read_exact(&mut head)?;
            let len = u32::from_le_bytes(head[9..13].try_into().expect("4 bytes")) as usize;
            let mut p = Pending {
                log_time: u64::from_le_bytes(head[..8].try_into().expect("8 bytes")),
                json: head[8] != 0,
                raw: Vec::new(),
            };
            if !mem.is_empty() && budget.held + len + std::mem::size_of::<Pending>() > budget.limit {
                break;
            }
            p.raw.resize(len, 0);
            r.read_exact(&mut p.raw)?;
            self.read_at += (HEADER + len) as u64;
            self.unread -= 1;
            budget.held += p.cost();
            mem.push_back(p);
        }
        drop(r);
        if self.unread == 0 {
            file.set_len(0)?;
            self.read_at = 0;
        }
        // Appends continue at the end.
        file.seek(SeekFrom::End(0))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn msg(k: u64, size: usize) -> Pending {
        Pending { log_time: k, json: k.is_multiple_of(2), raw: vec![(k % 251) as u8; size] }
    }

    /// What one message costs with a payload of `size` bytes.
    fn cost(size: usize) -> usize {
        size + std::mem::size_of::<Pending>()
    }

    #[test]
    fn over_budget_goes_to_disk_and_comes_back_in_order() {
        // Room for exactly two 100-byte messages: the third and later go to disk.
        let mut budget = Budget::new(2 * cost(100));
        let mut q = SpillQueue::default();
        for k in 0..5 {
            q.push(msg(k, 100), &mut budget).unwrap();
        }
        assert_eq!(budget.held(), 2 * cost(100));
        assert_eq!(q.disk_bytes().unwrap(), 3 * (HEADER as u64 + 100));
        assert_eq!(q.len(), 5);
        let out: Vec<Pending> = std::iter::from_fn(|| q.pop(&mut budget).unwrap()).collect();
        assert_eq!(out, (0..5).map(|k| msg(k, 100)).collect::<Vec<_>>());
        // Everything read back: no memory held, the file emptied.
        assert_eq!((budget.held(), q.disk_bytes().unwrap(), q.len()), (0, 0, 0));
    }

    #[test]
    fn a_message_larger_than_the_budget_still_passes() {
        let mut budget = Budget::new(10);
        let mut q = SpillQueue::default();
        q.push(msg(7, 1000), &mut budget).unwrap();
        assert_eq!(budget.held(), 0);
        assert_eq!(q.front(&mut budget).unwrap(), Some(&msg(7, 1000)));
        assert_eq!(q.pop(&mut budget).unwrap(), Some(msg(7, 1000)));
        assert_eq!(q.pop(&mut budget).unwrap(), None);
    }

    proptest! {
        #![proptest_config(ProptestConfig { rng_algorithm: proptest::test_runner::RngAlgorithm::ChaCha, rng_seed: proptest::test_runner::RngSeed::Fixed(0x5eed_5b11), ..ProptestConfig::default() })]
        /// Any sequence of pushes, pops and looks at the front on two queues sharing a small
        /// budget gives what two plain in-memory queues give, and the budget is never
        /// exceeded by more than one message read back.
        #[test]
        fn behaves_as_a_plain_queue(ops in proptest::collection::vec((0u8..4, 0usize..300), 0..400)) {
            let limit = 3 * cost(150);
            let mut budget = Budget::new(limit);
            let mut queues = [SpillQueue::default(), SpillQueue::default()];
            let mut model: [VecDeque<Pending>; 2] = Default::default();
            for (k, (op, size)) in ops.into_iter().enumerate() {
                let which = size % 2;
                if op == 0 {
                    prop_assert_eq!(queues[which].pop(&mut budget).unwrap(), model[which].pop_front());
                } else if op == 1 {
                    prop_assert_eq!(queues[which].front(&mut budget).unwrap(), model[which].front());
                } else {
                    queues[which].push(msg(k as u64, size), &mut budget).unwrap();
                    model[which].push_back(msg(k as u64, size));
                }
                prop_assert!(budget.held() <= limit + cost(300));
                prop_assert_eq!(queues[which].len(), model[which].len() as u64);
            }
            for which in 0..2 {
                let rest: Vec<Pending> = std::iter::from_fn(|| queues[which].pop(&mut budget).unwrap()).collect();
                prop_assert_eq!(rest, Vec::from(std::mem::take(&mut model[which])));
            }
            prop_assert_eq!(budget.held(), 0);
        }
    }
}
