//! Benchmarks of `ident`.
fn main() {}
