//! paul-logic.
