//! One typed query to a rig service, as every `paulctl` command that asks
//! something does (the client side of `paul_common::query`).

pub use paul_common::query::{query, QueryError};
