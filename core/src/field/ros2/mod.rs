//! Live capture on a ROS 2 graph over zenoh, as rmw_zenoh speaks it (docs/ROS2.md "Live"):
//! the Centre is a ROS 2 node publishing each robot's velocity topic and subscribing to
//! each pose topic. [`names`] holds rmw_zenoh's conventions (keys, liveliness tokens, QoS,
//! GIDs, attachments), [`bus`] the sans-IO view of a zenoh session, [`graph`] what the
//! tokens say, [`link`] the node and the admission of samples, [`world`] the
//! [`crate::runtime::World`] of a capture and [`capture`] the whole procedure.

pub mod bus;
pub mod capture;
pub mod graph;
pub mod link;
pub mod names;
pub mod world;

pub use bus::{Bus, BusError, BusEvent};
pub use capture::{await_graph, run as capture, GraphError, Ros2Capture};
pub use link::Ros2Link;
pub use world::Ros2World;
