//! Identification of wn and zeta from thirdarm logs.
