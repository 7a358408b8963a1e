//! The solver service: the kinematics of `paul-kinematics` answered on
//! `<ns>/solver/{fk,ik,suggest,info}` (DESIGN §9), live samples from
//! `<ns>/dataset/sample` joining its table ([`service`]).

pub mod service;

pub use service::{dataset_paths, run};
