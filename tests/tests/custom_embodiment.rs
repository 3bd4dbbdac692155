//! A user's own robot, defined outside the VLIA crates, registered next to the built-ins
//! and used through a TOML config: nothing in the core changes.

use std::sync::Arc;

use vlia_core::action_layout::{zero_pad, zero_unpad};
use vlia_core::embodiment::check_native_len;
use vlia_core::{
    ActionMask, Embodiment, JointSpec, LayoutKind, Registry, Result, UnifiedVector, parse_config,
};
use vlia_train::ExperimentConfig;

/// A single 5-DoF arm with a gripper (6 native values), as a user would write it.
#[derive(Debug)]
struct DeskArm {
    joints: Vec<JointSpec>,
}

impl DeskArm {
    fn new() -> Self {
        let mut joints: Vec<JointSpec> = (1..=5)
            .map(|i| JointSpec::new(format!("joint_{i}"), -2.0, 2.0, "rad"))
            .collect();
        joints.push(JointSpec::new("gripper", 0.0, 1.0, "normalised"));
        DeskArm { joints }
    }
}

impl Embodiment for DeskArm {
    fn name(&self) -> &str {
        "desk_arm"
    }
    fn layout(&self) -> LayoutKind {
        LayoutKind::ZeroPad
    }
    fn joints(&self) -> &[JointSpec] {
        &self.joints
    }
    fn to_unified(&self, native: &[f32]) -> Result<UnifiedVector> {
        check_native_len(self, native)?;
        zero_pad(native)
    }
    fn from_unified(&self, unified: &UnifiedVector, _seed: Option<&[f32]>) -> Result<Vec<f32>> {
        zero_unpad(unified, self.action_dim())
    }
    fn action_mask(&self) -> ActionMask {
        ActionMask::first(6).expect("6 <= 48")
    }
}

fn registry_with_desk_arm() -> Registry {
    let mut registry = vlia_embodiments::builtin_registry();
    registry
        .register(
            "desk_arm",
            "a 5-DoF desk arm with a gripper (6)",
            &[LayoutKind::ZeroPad],
            |_| Ok(Arc::new(DeskArm::new()) as Arc<dyn Embodiment>),
        )
        .unwrap();
    registry
}

const CONFIG: &str = r#"
[run]
name = "desk-arm-finetune"

[[embodiments]]
name = "human_hands"

[[embodiments]]
name = "desk_arm"
"#;

#[test]
fn custom_embodiment_is_used_through_config() {
    let registry = registry_with_desk_arm();
    let config: ExperimentConfig = parse_config(CONFIG, "desk.toml", &registry).unwrap();
    let bodies: Vec<_> = config
        .embodiments
        .iter()
        .map(|spec| registry.build(&spec.name, spec.layout).unwrap())
        .collect();
    let arm = &bodies[1];
    assert_eq!(arm.name(), "desk_arm");
    let native = [0.1, -0.2, 0.3, -0.4, 0.5, 0.9];
    let unified = arm.to_unified(&native).unwrap();
    assert_eq!(arm.from_unified(&unified, None).unwrap(), native);
    assert_eq!(arm.action_mask().count(), 6);
    // The same config against the built-ins alone is rejected, naming the entry.
    let err = parse_config::<ExperimentConfig>(
        CONFIG,
        "desk.toml",
        &vlia_embodiments::builtin_registry(),
    )
    .unwrap_err();
    assert!(
        err.to_string()
            .contains("desk.toml:9:1: `embodiments[1].name`: unknown embodiment `desk_arm`"),
        "{err}"
    );
}

#[test]
fn names_cannot_be_taken_twice_or_be_malformed() {
    let mut registry = registry_with_desk_arm();
    let factory = |_| Ok(Arc::new(DeskArm::new()) as Arc<dyn Embodiment>);
    assert!(
        registry
            .register("aloha", "again", &[LayoutKind::ZeroPad], factory)
            .is_err()
    );
    assert!(
        registry
            .register("Desk Arm", "bad name", &[LayoutKind::ZeroPad], factory)
            .is_err()
    );
    // A factory that builds a body under another name is caught at build time.
    registry
        .register("impostor", "wrong name", &[LayoutKind::ZeroPad], factory)
        .unwrap();
    let err = registry
        .build("impostor", LayoutKind::ZeroPad)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("built an embodiment named `desk_arm`"),
        "{err}"
    );
}
