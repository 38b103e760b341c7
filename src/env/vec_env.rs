//! Vectorized env.
