//! # vlia-heads
//!
//! Intention heads, the flow-matching action expert and the composed VLIA model. Empty
//! until the model issue lands; the crate exists so the workspace has its final shape.
