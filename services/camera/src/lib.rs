//! paul-camera.
