//! The stop token a run is driven with: Ctrl-C, SIGTERM, SIGHUP or a fault of the caller's
//! sets it; the loop and the world look at it at the points where a run may end (a grid
//! instant of a simulation, every turn of a capture's receive loop).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// A shared flag asking a run to end early. Clones share the flag; it never resets.
#[derive(Debug, Clone, Default)]
pub struct StopToken {
    requested: Arc<AtomicBool>,
}

impl StopToken {
    /// A token nobody has set.
    pub fn new() -> Self {
        StopToken::default()
    }

    /// Asks every holder of this token (and of its clones) to stop.
    pub fn request(&self) {
        self.requested.store(true, Ordering::SeqCst);
    }

    /// True once [`StopToken::request`] was called on this token or a clone.
    pub fn is_requested(&self) -> bool {
        self.requested.load(Ordering::SeqCst)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_request_reaches_every_clone() {
        let a = StopToken::new();
        let b = a.clone();
        assert!(!b.is_requested());
        a.request();
        assert!(b.is_requested() && a.is_requested());
        assert!(!StopToken::new().is_requested(), "a new token is its own");
    }
}
