//! `paul-valves`: placeholder until the gateway service lands.
fn main() {}
