//! What is computed from message streams and recordings: the run metrics, field-level JSON
//! comparison, channel schemas compared, the two-recording diff, the series of the paper's figures and the
//! Pareto front of a sweep.

mod align;
pub mod diff;
pub mod explain;
pub mod jsondiff;
pub mod metrics;
pub mod pareto;
pub mod plotdata;
pub mod schemadiff;
mod spill;
