//! Live capture: the Centre against real (or emulated) cameras and robots over UDP, wire
//! protocol v1 (docs/PROTOCOL.md). [`wire`] turns datagrams into checked envelopes and back;
//! [`emulator`] plays the devices.

pub mod emulator;
pub mod wire;
