//! Env checker.
