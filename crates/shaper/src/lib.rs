//! Command shaping for a lightly damped second-order mode.
#![no_std]
