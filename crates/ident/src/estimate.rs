//! The estimators behind one interface: what a fit of one segment returns, and which method made it.

use serde::Serialize;

use crate::error::IdentError;
use crate::mode::ModeFit;
use crate::{logdec, nls};

/// How a segment is fitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Nonlinear least squares of a damped sinusoid + offset + drift ([`nls::fit`]): the default.
    #[default]
    Nls,
    /// The seed paper's two-peak logarithmic decrement ([`logdec::paper`]); biased low on zeta
    /// (docs/reference.md, *Identification accuracy*).
    Logdec,
    /// The refined log decrement over every cycle ([`logdec::refined`]).
    Refined,
    /// Forced segments fitted as the whole response to the logged command with the servo's delay
    /// as a parameter ([`crate::response::fit`]); free segments, and [`Method::fit`] which has no
    /// command, use [`Method::Nls`].
    Response,
}

impl Method {
    /// The accepted names, for help and error texts.
    pub const NAMES: &'static str = "nls, logdec, refined, response";

    /// The method's name, as accepted by [`Method::from_name`].
    pub fn name(self) -> &'static str {
        match self {
            Method::Nls => "nls",
            Method::Logdec => "logdec",
            Method::Refined => "refined",
            Method::Response => "response",
        }
    }

    /// Parse a method name.
    pub fn from_name(s: &str) -> Option<Self> {
        match s {
            "nls" => Some(Method::Nls),
            "logdec" => Some(Method::Logdec),
            "refined" => Some(Method::Refined),
            "response" => Some(Method::Response),
            _ => None,
        }
    }

    /// Fit `(t, y)` with this method; `level` is the equilibrium (the commanded angle, rad), used
    /// only by the seed paper's method, which reads its peaks from it.
    pub fn fit(self, t: &[f64], y: &[f64], level: f64) -> Result<ModeFit, IdentError> {
        match self {
            Method::Nls | Method::Response => nls::fit(t, y).map(|f| f.mode),
            Method::Logdec => logdec::paper(t, y, level),
            Method::Refined => logdec::refined(t, y),
        }
    }
}
