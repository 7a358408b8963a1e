//! zenoh session set-up (being written).
