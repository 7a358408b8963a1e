//! paul-recorder.
