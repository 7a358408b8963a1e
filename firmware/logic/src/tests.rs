//! Controller tests: a small harness, one unit test module per rule, and
//! the random-stream safety property.

mod bench;
mod props;
mod rules;
mod sequence;
