//! paul-emulator.
