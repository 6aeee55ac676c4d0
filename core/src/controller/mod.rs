//! The controller layer: everything the remote centre computes, and nothing else. It reads
//! no clock, file or socket, and builds without the recording and simulation crates (mcap,
//! zstd, rayon, toml): `cargo check -p formlog-core --no-default-features` proves it.
//!
//! Data flows [`trajectory`] → [`estimation`] → [`control`] → [`trigger`] → [`centre`].

pub(crate) mod angle;
pub(crate) mod centre;
pub(crate) mod control;
pub(crate) mod estimation;
pub(crate) mod input;
pub(crate) mod safety;
pub(crate) mod trajectory;
pub(crate) mod trigger;

pub use centre::{Centre, Emitted, Output, Telemetry};
pub use control::{control_law, Gains};
pub use trigger::{Strategy, UnknownStrategy};
