//! paul-ctl.
