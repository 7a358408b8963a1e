//! Wire protocol between host and valve bench (placeholder, being written).
