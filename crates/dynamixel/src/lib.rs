//! Dynamixel Protocol 2.0.
#![cfg_attr(not(feature = "std"), no_std)]
