//! The seed paper's user study (docs/reference.md, *User study*) as data and arithmetic, with no
//! I/O, so that `thirdarm study run` and `thirdarm study summary` share one definition of the
//! protocol, the order of conditions, the ratings table and the statistics, and the statistics
//! are tested against closed forms and textbook values (docs/design.md, *User study*).
//!
//! - [`protocol`]: the protocol file (conditions, block script, rating items, subject data).
//! - [`order`]: counterbalancing: a balanced Latin square, or a seeded random order.
//! - [`table`]: the tidy CSV of answers, one row per rating, and what a resumed session skips.
//! - [`stats`]: means with t intervals, Wilson intervals, Wilcoxon signed-rank, Spearman.
//! - [`summary`]: the whole study summarised from the table.

pub mod order;
pub mod protocol;
pub mod stats;
pub mod summary;
pub mod table;
