//! MLP
