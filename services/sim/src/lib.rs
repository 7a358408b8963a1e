//! The simulated PAUL rig as a process (DESIGN §5): the twin's physics
//! (`paul-twin`) driven by the emulated bench behind a pseudo-terminal,
//! `<ns>/sim/truth`, and fault injection over `<ns>/sim/control`
//! ([`service`]).

pub mod service;
