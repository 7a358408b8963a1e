//! paul-valves.
