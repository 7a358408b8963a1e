//! Controller tests: a small harness, unit tests per rule (timing, safety, sequence numbers), and
//! the random-stream safety property.

mod bench;
mod props;
mod safety;
mod sequence;
mod timing;
