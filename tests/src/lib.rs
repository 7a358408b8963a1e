//! paul-integration.
