//! # vlia-sim: GazeWorld
//!
//! The embedded egocentric benchmark world that lets the whole paper run on one CPU:
//! seeded tabletop scenes with in- and out-of-distribution splits ([`scene`],
//! [`catalogue`], [`language`]), a fast analytic renderer ([`render`], [`raycast`],
//! [`bodies`]), a kinematic ALOHA simulation ([`sim`]) driven in closed loop by any
//! [`vlia_core::Policy`] ([`eval`]), a scripted robot expert ([`expert`]) and a random
//! baseline ([`random_policy`]); wrist cameras on the arms ([`wrist_camera`]).

pub mod bodies;
pub mod catalogue;
pub mod config;
pub mod eval;
pub mod expert;
pub mod human_demo;
pub mod language;
pub mod preview;
pub mod random_policy;
pub mod raycast;
pub mod render;
pub mod robot_demo;
pub mod scene;
pub mod sim;
pub mod sources;
pub mod steering;
pub mod trace;
pub mod world;
pub mod world_preview;
pub mod wrist_camera;

/// Horizontal field of view of the head cameras, degrees.
pub const CAMERA_FOV_DEG: f64 = 60.0;
