//! `[safety]`: what the Centre must never do and must never believe. Commands stay inside
//! the robots' limits; a measurement outside the arena, or too far from what the UKF
//! expects, is refused as implausible. Every key has a default (the P3DX robots of the
//! paper's lab), so a scenario written before the section existed keeps working.

use super::{bad, num, positive, CameraConfig, Invalid};
use serde::{Deserialize, Serialize};

/// A P3DX's top forward speed, m/s (its manufacturer's figure).
pub const P3DX_V_MAX: f64 = 1.2;
/// A P3DX's top turn rate, rad/s (300°/s, its manufacturer's figure).
pub const P3DX_OMEGA_MAX: f64 = 5.235987755982989;
/// The default innovation gate: loose on purpose. The UKF assumes every command was
/// applied; after a lost command the robot's true pose is far from the filter's, and the
/// genuine measurement's normalized innovation is 10³ or more (1151 in the `lab-loss` golden
/// run). At a gate of 50 (χ² with 3 degrees of freedom: p = 8·10⁻¹¹ when the model holds)
/// or even 1000, refusing those measurements made a 5 %-loss run's formation error 2.3× the
/// loss-free run's (core/tests/loss.rs allows 2×). At 10⁶ only a pose metres off the
/// filter's belief is refused; tighten it where commands are never lost.
pub const DEFAULT_INNOVATION_GATE: f64 = 1e6;
/// How far beyond the cameras' views the default arena reaches, m: a pose just outside a
/// view, as noise puts it, is still plausible.
pub const ARENA_MARGIN_M: f64 = 1.0;

/// `[safety]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// The robots' top speed |v|, m/s: a command beyond it is scaled down (with ω, so the
    /// turning radius is kept) before it is sent or recorded.
    pub v_max: f64,
    /// The robots' top turn rate |ω|, rad/s; as `v_max`.
    pub omega_max: f64,
    /// The arena [x_min, x_max, y_min, y_max], m: a measured position outside it is
    /// implausible. Absent: the bounding box of the cameras' views, widened by
    /// [`ARENA_MARGIN_M`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub arena: Option<[f64; 4]>,
    /// The χ² threshold on a measurement's normalized innovation (3 degrees of freedom)
    /// beyond which it is implausible.
    pub innovation_gate: f64,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        SafetyConfig {
            v_max: P3DX_V_MAX,
            omega_max: P3DX_OMEGA_MAX,
            arena: None,
            innovation_gate: DEFAULT_INNOVATION_GATE,
        }
    }
}

impl SafetyConfig {
    /// The arena in force: the configured one, else the cameras' views' bounding box
    /// widened by [`ARENA_MARGIN_M`] (unbounded without cameras).
    pub fn arena(&self, cameras: &[CameraConfig]) -> [f64; 4] {
        if let Some(a) = self.arena {
            return a;
        }
        let m = ARENA_MARGIN_M;
        cameras.iter().fold([f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY], |a, c| {
            [a[0].min(c.x_min - m), a[1].max(c.x_max + m), a[2].min(c.y_min - m), a[3].max(c.y_max + m)]
        })
    }

    /// safety.*: positive limits and gate, an arena that is a rectangle.
    pub(super) fn check(&self) -> Result<(), Invalid> {
        positive("safety.v_max", self.v_max, f64::MAX, "")?;
        positive("safety.omega_max", self.omega_max, f64::MAX, "")?;
        positive("safety.innovation_gate", self.innovation_gate, f64::MAX, "")?;
        if let Some([x0, x1, y0, y1]) = self.arena {
            if !(x0 < x1 && y0 < y1) {
                return Err(bad(
                    "safety.arena",
                    format!(
                        "[x_min, x_max, y_min, y_max] must have x_min < x_max and y_min < \
                            y_max, got [{}, {}, {}, {}]",
                        num(x0),
                        num(x1),
                        num(y0),
                        num(y1)
                    ),
                ));
            }
        }
        Ok(())
    }
}
