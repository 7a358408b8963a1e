//! Service runner (being written).
