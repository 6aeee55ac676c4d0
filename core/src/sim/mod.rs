//! The simulated world and what runs it: counter-based noise, robots, cameras and the
//! wireless channel, the discrete-event engine, and the studies of many runs.

pub mod engine;
pub mod noise;
pub mod study;
pub mod world;
