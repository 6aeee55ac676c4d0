//! formlog-core: the system of the paper as a deterministic library.
//!
//! The pipeline, in the order data flows (DESIGN.md §1):
//! [`config`] → [`trajectory`] → [`estimation`] → [`control`] → [`trigger`] → [`centre`]
//! → [`world`] ⇄ [`engine`] → [`metrics`]. [`study`] runs many independent runs in parallel.
#![warn(missing_docs)]

pub mod angle;
pub mod centre;
pub mod config;
pub mod control;
pub mod diff;
pub mod engine;
pub mod estimation;
pub mod jsondiff;
pub mod log;
pub mod metrics;
pub mod noise;
pub mod plotdata;
pub mod replay;
pub mod study;
pub mod time;
pub mod trajectory;
pub mod trigger;
pub mod world;

pub use config::{Config, ConfigError};
pub use engine::{run, RunOutcome};
pub use formlog_schemas as schemas;
pub use trigger::Strategy;
