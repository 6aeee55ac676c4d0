//! What is computed from recordings, above the recording layer: channel schemas compared,
//! the two-recording diff, the alignment of two runs, `explain`, the Pareto front of a
//! sweep. The run metrics and figure series it re-exports live in [`crate::metrics`], below
//! the runtime that counts them; JSON comparison in the recording layer; and the
//! 95 % intervals of everything formlog estimates ([`stats`]).

mod align;
pub(crate) mod diff;
pub(crate) mod explain;
pub(crate) mod pareto;
pub(crate) mod schemadiff;
mod spill;
pub mod stats;

pub use crate::metrics::plotdata::{PlotData, RobotSeries};
pub use crate::metrics::{FormationMetrics, MetricsAccumulator, RobotMetrics, RunMetrics};
pub use crate::recording::jsondiff::{first_difference, Tolerance};
pub use diff::{diff, DiffOptions, DiffReport, FiguresComparison, MetadataDifference};
pub use explain::why::reason_name;
pub use explain::{explain, explain_all, Explanation, FoldedMeasurement, Select};
pub use pareto::{best_under, pareto_optimal};
pub use schemadiff::SchemaDifference;
