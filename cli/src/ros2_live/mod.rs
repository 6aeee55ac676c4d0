//! The ROS 2 live transport on zenoh (feature `ros2-live`): [`zenoh_bus`] is the one place
//! the binary touches zenoh; everything else is core's, sans IO (`field::ros2`), and
//! [`emulate`] plays the emulated lab on it.

pub(crate) mod emulate;
pub(crate) mod zenoh_bus;
