//! Command shaping for a lightly damped second-order mode: `no_std`, no allocation.
//!
//! - [`SecondOrder`]: the vibrating mode, its exact responses and an exact discrete-time stepper.
//! - [`ShaperType`]: the designs (ZV .. ZVDDD, MZV, EI, 2/3-hump EI, UM-ZV), one table row each
//!   (name, [`Family`], [`DampingRange`], design), giving [`Impulses`], which also takes custom
//!   lists and evaluates the residual vibration `V(w, zeta)`.
//! - [`sensitivity`]: `V` over a frequency range and the band where it stays under a tolerance.
//! - [`StreamingShaper`] / [`ShaperBank`]: the per-sample shaper of the control loop, with live
//!   redesign and enable/disable without a jump.
//! - [`segments`]: a shaped ramp as constant-velocity segments for a servo's profile interface.
//!
//! Units: rad, rad/s, s; sample rates in Hz.
#![no_std]

mod design;
mod error;
mod impulses;
mod limits;
mod model;
pub mod segments;
pub mod sensitivity;
mod streaming;

pub use design::{Family, Names, ShaperType, DEFAULT_VTOL};
pub use error::{ShaperError, UnknownName};
pub use impulses::{DesignMode, Impulses, MAX_IMPULSES};
pub use limits::DampingRange;
pub use model::{DiscretePlant, Hold, SecondOrder};
pub use segments::{shaped_ramp, Segment, Segments, MAX_SEGMENTS};
pub use sensitivity::{band, sensitivity_curve, Band};
pub use streaming::{
    buffer_len, Change, ShaperBank, Split, StreamingShaper, DEFAULT_RATE, MAX_LAYERS,
};
