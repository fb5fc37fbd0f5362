//! Identification of a lightly damped mode (wn, zeta) from thirdarm's MCAP logs, with honest
//! uncertainty, and the shaper that covers it.
//!
//! The chain: [`read`] a log (finished or cut short) into per-joint series, [`segment`] it into
//! forced and free ringing windows, fit each with an [`estimate`] method, combine them with their
//! [`uncertainty`], and [`recommend`] a shaper. Beside it, every joint's tracking [`lag`], which
//! the daemon times notes with.

pub mod error;
pub mod estimate;
pub mod extrema;
pub mod identify;
pub mod lag;
pub mod linreg;
pub mod logdec;
pub mod mode;
pub mod nls;
pub mod read;
pub mod recommend;
pub mod response;
pub mod schedule;
pub mod segment;
pub mod spectrum;
pub mod synth;
pub mod uncertainty;

pub use error::IdentError;
pub use identify::{identify, Identification};
