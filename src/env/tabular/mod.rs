//! Finite MDPs with explicit dynamics.
