//! End-to-end tests of the `formlog` binary (placeholder replaced below).
