//! Unit tests of the core on generated data (no zenoh).

mod core;
