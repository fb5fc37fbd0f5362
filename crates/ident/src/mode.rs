//! What every estimator returns: the leaf the estimators, their uncertainty and the pooling share.

use serde::Serialize;

/// A mode estimate from one record, with standard errors when the method gives them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ModeFit {
    /// Natural frequency (rad/s).
    pub wn: f64,
    /// Damping ratio.
    pub zeta: f64,
    /// Standard error of `wn` (rad/s).
    pub wn_std: Option<f64>,
    /// Standard error of `zeta`.
    pub zeta_std: Option<f64>,
}
