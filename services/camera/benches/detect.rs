#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test
fn main() {}
