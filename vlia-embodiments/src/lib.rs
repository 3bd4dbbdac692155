//! # vlia-embodiments
//!
//! The built-in embodiment plug-ins, one file each, registered by name:
//!
//! | name | native dims | layouts |
//! |---|---|---|
//! | `human_hands` | 48 | zero_pad, aligned (both the identity) |
//! | `aloha` | 14 | zero_pad, aligned |
//! | `av_aloha` | 21 | zero_pad |
//! | `unitree_g1` | 26 | zero_pad |
//!
//! Add your own by implementing [`vlia_core::Embodiment`] in your crate and calling
//! [`vlia_core::Registry::register`] on the registry from [`builtin_registry`].

pub mod aloha;
pub mod av_aloha;
pub mod human_hands;
pub mod unitree_g1;
pub mod viperx;
pub mod zero_pad;

use vlia_core::{LayoutKind, Registry, Result};
use zero_pad::ZeroPadBody;

/// Registers the built-in embodiments into `registry`.
pub fn register_builtins(registry: &mut Registry) -> Result<()> {
    use LayoutKind::{Aligned, ZeroPad};
    registry.register(
        human_hands::NAME,
        "two human hands: wrists, 6-D wrist rotations and fingertips (48), with gaze",
        &[ZeroPad, Aligned],
        human_hands::factory,
    )?;
    registry.register(
        aloha::NAME,
        "bimanual ALOHA: two ViperX-300 arms, 6 joints + gripper each (14)",
        &[ZeroPad, Aligned],
        aloha::factory,
    )?;
    registry.register(
        av_aloha::NAME,
        "AV-ALOHA: two ViperX-300 arms + a 7-joint camera arm (21)",
        &[ZeroPad],
        ZeroPadBody::factory(av_aloha::NAME, av_aloha::joints, av_aloha::NO_ALIGNED),
    )?;
    registry.register(
        unitree_g1::NAME,
        "Unitree G1: two 7-DoF arms + two 6-DoF Inspire hands (26)",
        &[ZeroPad],
        ZeroPadBody::factory(unitree_g1::NAME, unitree_g1::joints, unitree_g1::NO_ALIGNED),
    )?;
    Ok(())
}

/// A registry holding the built-in embodiments.
pub fn builtin_registry() -> Registry {
    let mut registry = Registry::new();
    // The built-in names are distinct constants, so registration cannot collide.
    register_builtins(&mut registry).expect("built-in embodiment names are distinct");
    registry
}

#[cfg(test)]
mod tests {
    use super::*;
    use vlia_core::UNIFIED_DIM;

    #[test]
    fn every_embodiment_round_trips_through_zero_padding() {
        let registry = builtin_registry();
        let expected = [
            ("aloha", 14),
            ("av_aloha", 21),
            ("human_hands", 48),
            ("unitree_g1", 26),
        ];
        assert_eq!(registry.names(), expected.map(|(n, _)| n.to_string()));
        for (name, dim) in expected {
            let body = registry.build(name, LayoutKind::ZeroPad).unwrap();
            assert_eq!(body.action_dim(), dim);
            assert_eq!(body.joints().len(), dim);
            assert_eq!(body.action_mask().count(), dim);
            let native: Vec<f32> = (0..dim).map(|i| (i as f32 * 0.37).sin()).collect();
            let unified = body.to_unified(&native).unwrap();
            assert!(unified[dim..].iter().all(|&v| v == 0.0), "{name}");
            assert_eq!(body.from_unified(&unified, None).unwrap(), native, "{name}");
            // Chunks round-trip too.
            let chunk = vec![unified; 3];
            assert_eq!(
                body.chunk_from_unified(&chunk, &native).unwrap(),
                vec![native.clone(); 3]
            );
            assert!(body.to_unified(&vec![0.0; dim + 1]).is_err(), "{name}");
            assert!(dim <= UNIFIED_DIM);
            for j in body.joints() {
                assert!(j.lower < j.upper, "{name}: {}", j.name);
            }
        }
    }

    #[test]
    fn unsupported_layouts_are_clear_errors() {
        let registry = builtin_registry();
        let err = registry
            .build("unitree_g1", LayoutKind::Aligned)
            .unwrap_err()
            .to_string();
        assert!(err.contains("offers layouts [zero_pad]"), "{err}");
        let err = registry
            .build("ur5", LayoutKind::ZeroPad)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("unknown embodiment `ur5`") && err.contains("aloha"),
            "{err}"
        );
        // The factories themselves also refuse, saying why.
        let factory = ZeroPadBody::factory(av_aloha::NAME, av_aloha::joints, av_aloha::NO_ALIGNED);
        let err = factory(LayoutKind::Aligned).unwrap_err().to_string();
        assert!(err.contains("camera arm"), "{err}");
    }

    #[test]
    fn clamping_respects_limits() {
        let registry = builtin_registry();
        let aloha = registry.build("aloha", LayoutKind::ZeroPad).unwrap();
        let mut native = vec![10.0; 14];
        aloha.clamp_to_limits(&mut native).unwrap();
        assert_eq!(native[6], 1.0);
        assert!((native[1] - 1.25664).abs() < 1e-6);
    }
}
