//! A bounded queue that never blocks its writer: when full, the oldest item makes room and
//! is counted. The seam between the recorder and the live view's publisher thread.

use std::collections::VecDeque;
use std::sync::{Condvar, Mutex, MutexGuard};

/// Items waiting for the publisher, and how many were dropped to make room.
pub(crate) struct Ring<T> {
    state: Mutex<State<T>>,
    ready: Condvar,
    capacity: usize,
}

struct State<T> {
    items: VecDeque<T>,
    dropped: u64,
    closed: bool,
}

impl<T> Ring<T> {
    /// An empty ring holding at most `capacity` (≥ 1) items.
    pub(crate) fn new(capacity: usize) -> Self {
        assert!(capacity > 0, "a ring holds at least one item");
        let state = State { items: VecDeque::with_capacity(capacity), dropped: 0, closed: false };
        Ring { state: Mutex::new(state), ready: Condvar::new(), capacity }
    }

    fn lock(&self) -> MutexGuard<'_, State<T>> {
        // A publisher that panicked leaves plain data behind: keep using it.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Adds an item; drops (and counts) the oldest when full. Never waits for the reader.
    pub(crate) fn push(&self, item: T) {
        let mut s = self.lock();
        if s.items.len() == self.capacity {
            s.items.pop_front();
            s.dropped += 1;
        }
        s.items.push_back(item);
        drop(s);
        self.ready.notify_one();
    }

    /// Moves every waiting item into `out`, waiting for one if there is none. False once
    /// the ring is closed and empty: nothing more will come.
    pub(crate) fn take_all(&self, out: &mut Vec<T>) -> bool {
        let mut s = self.lock();
        while s.items.is_empty() && !s.closed {
            s = self.ready.wait(s).unwrap_or_else(|p| p.into_inner());
        }
        let more = !s.items.is_empty();
        out.extend(s.items.drain(..));
        more
    }

    /// No more items will be pushed; the reader drains what is left, then stops.
    pub(crate) fn close(&self) {
        self.lock().closed = true;
        self.ready.notify_all();
    }

    /// Items dropped so far to make room.
    pub(crate) fn dropped(&self) -> u64 {
        self.lock().dropped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_ring_drops_the_oldest_and_counts_them() {
        let r = Ring::new(3);
        for i in 1..=5 {
            r.push(i);
        }
        let mut out = Vec::new();
        assert!(r.take_all(&mut out));
        // 1 and 2 made room for 4 and 5.
        assert_eq!(out, [3, 4, 5]);
        assert_eq!(r.dropped(), 2);
    }

    #[test]
    fn a_closed_ring_gives_what_is_left_then_stops() {
        let r = Ring::new(4);
        r.push('a');
        r.close();
        let mut out = Vec::new();
        assert!(r.take_all(&mut out));
        assert_eq!(out, ['a']);
        assert!(!r.take_all(&mut out));
        assert_eq!(r.dropped(), 0);
    }

    #[test]
    fn the_reader_wakes_for_an_item_pushed_from_another_thread() {
        let r = std::sync::Arc::new(Ring::new(2));
        let writer = std::sync::Arc::clone(&r);
        let t = std::thread::spawn(move || {
            writer.push(7);
            writer.close();
        });
        let mut out = Vec::new();
        while r.take_all(&mut out) {}
        t.join().unwrap();
        assert_eq!(out, [7]);
    }
}
