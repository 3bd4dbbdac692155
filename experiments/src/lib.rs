//! The `vlia` command's TOML-driven ablation runner, as a library so that the command, the
//! tests and users' own programs go through the same code.

pub mod ablation;
