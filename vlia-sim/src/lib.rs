//! # vlia-sim
//!
//! GazeWorld, the embedded egocentric benchmark world. Empty until the GazeWorld issue
//! lands; the crate exists so the workspace has its final shape.
