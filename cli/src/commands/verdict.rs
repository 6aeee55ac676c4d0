//! The calibration's verdict beside a prediction from a field recording (`compare FIELD`,
//! `replay FIELD --strategy`, the report): an untrusted world marks its prediction
//! untrusted, with its reasons, in text and JSON; `--require-fit` makes that exit 5.

use crate::exit::Code;
use formlog_core::calibrate::Verdict;
use serde_json::{json, Value};

/// The verdict as JSON: `trusted`, the fit check's sentence, every reason it failed and
/// the residual ratio.
pub(crate) fn value(v: &Verdict) -> Value {
    json!({"trusted": v.trusted, "verdict": v.verdict, "reasons": v.reasons, "residual_ratio": v.residual_ratio})
}

/// The lines printed before a prediction: one when the world is trusted; when not, a
/// warning and each reason on a line of its own.
pub(crate) fn text(v: &Verdict) -> String {
    if v.trusted {
        return format!("calibration: trusted: {}\n", v.verdict);
    }
    let mut out = String::from(
        "UNTRUSTED PREDICTION: the calibrated world failed its checks, so what follows should not be \
         believed:\n",
    );
    for r in &v.reasons {
        out += &format!("  - {r}\n");
    }
    out
}

/// The word marking a predicted line: empty when trusted.
pub(crate) fn mark(v: Option<&Verdict>) -> &'static str {
    match v {
        Some(v) if !v.trusted => " (UNTRUSTED: the calibrated world failed its checks)",
        _ => "",
    }
}

/// [`Code::Untrusted`] when `--require-fit` was given and the world failed its checks, else
/// success.
pub(crate) fn code(v: Option<&Verdict>, require_fit: bool) -> Code {
    match v {
        Some(v) if require_fit && !v.trusted => Code::Untrusted,
        _ => Code::Ok,
    }
}
