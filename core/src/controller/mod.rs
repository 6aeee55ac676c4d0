//! The controller layer: everything the remote centre computes, and nothing else. It reads
//! no clock, file or socket, and builds without the recording and simulation crates (mcap,
//! zstd, rayon, toml): `cargo check -p formlog-core --no-default-features` proves it.
//!
//! Data flows [`trajectory`] → [`estimation`] → [`control`] → [`trigger`] → [`centre`].

pub mod angle;
pub mod centre;
pub mod control;
pub mod estimation;
pub mod input;
pub mod time;
pub mod trajectory;
pub mod trigger;
