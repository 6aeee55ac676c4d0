//! Live capture: the Centre against real (or emulated) cameras and robots over UDP, wire
//! protocol v1 (docs/PROTOCOL.md). [`wire`] turns datagrams into checked envelopes and back;
//! [`link`] is the Centre's socket and devices; [`clock`] their clocks; [`live`] the
//! [`crate::driver::World`] of a capture; [`capture`] the whole procedure; [`emulator`]
//! plays the devices; [`realtime`] schedules the control loop ahead of other work.

pub mod capture;
pub mod clock;
pub mod emulator;
pub mod link;
pub mod live;
pub mod queue;
pub mod realtime;
pub mod wire;
