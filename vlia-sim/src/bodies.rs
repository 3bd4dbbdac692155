//! What things look like: the primitives that draw objects, the plate, a human hand and
//! the ALOHA arms.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Vector3};

use vlia_core::{Hand, HandPose};
use vlia_embodiments::aloha::Aloha;
use vlia_embodiments::viperx;

use crate::catalogue::{PLATE_HEIGHT, PLATE_RADIUS, PLATE_RGB, Shape};
use crate::raycast::{Primitive, V3};
use crate::render::Body;
use crate::scene::{Scene, SceneObject};

const SKIN_RGB: [f32; 3] = [0.86, 0.66, 0.52];
const SLEEVE_RGB: [f32; 3] = [0.25, 0.35, 0.55];
const ARM_RGB: [f32; 3] = [0.16, 0.16, 0.18];
const FINGER_RGB: [f32; 3] = [0.38, 0.38, 0.42];

fn v3(p: Point3<f64>) -> V3 {
    p.coords.cast::<f32>()
}

/// An object of the scene at `position`.
pub fn object_body(object: &SceneObject, position: Point3<f64>) -> Body {
    let c = v3(position);
    let albedo = object.kind.colour.rgb();
    let shape = object.kind.shape;
    let (w, h) = (shape.half_width() as f32, shape.centre_height() as f32);
    let primitive = match shape {
        Shape::Cube => {
            let axes = Rotation3::from_axis_angle(&Vector3::z_axis(), object.yaw as f32);
            Primitive::Cuboid {
                centre: c,
                axes: *axes.matrix(),
                half: V3::new(w, w, h),
            }
        }
        Shape::Sphere => Primitive::Sphere {
            centre: c,
            radius: w,
        },
        Shape::Cylinder => Primitive::Cylinder {
            a: c - V3::new(0.0, 0.0, h),
            b: c + V3::new(0.0, 0.0, h),
            radius: w,
        },
    };
    Body {
        primitive,
        albedo,
        casts_shadow: true,
    }
}

/// The plate, a thin disc on the table.
pub fn plate_body(centre: Point3<f64>) -> Body {
    let c = v3(centre);
    Body {
        primitive: Primitive::Cylinder {
            a: c,
            b: c + V3::new(0.0, 0.0, PLATE_HEIGHT as f32),
            radius: PLATE_RADIUS as f32,
        },
        albedo: PLATE_RGB,
        casts_shadow: false,
    }
}

/// The plate and the objects of `scene` at `positions` (one per object).
pub fn scene_bodies(scene: &Scene, positions: &[Point3<f64>]) -> Vec<Body> {
    let mut bodies = vec![plate_body(scene.plate)];
    for (object, position) in scene.objects.iter().zip(positions) {
        bodies.push(object_body(object, *position));
    }
    bodies
}

/// Where the fingers start on a hand, in the wrist frame (x towards the fingers, y to the
/// thumb side for a right hand, z out of the back of the hand). Thumb first.
pub fn knuckles(hand: Hand) -> [Vector3<f64>; 5] {
    let side = match hand {
        Hand::Right => 1.0,
        Hand::Left => -1.0,
    };
    [
        Vector3::new(0.03, 0.04 * side, -0.012),
        Vector3::new(0.085, 0.027 * side, 0.0),
        Vector3::new(0.088, 0.009 * side, 0.0),
        Vector3::new(0.085, -0.009 * side, 0.0),
        Vector3::new(0.078, -0.027 * side, 0.0),
    ]
}

/// A human hand and forearm for a pose in the world frame.
pub fn hand_bodies(pose: &HandPose, hand: Hand) -> Vec<Body> {
    let r = pose.wrist_rotation;
    let wrist = pose.wrist_position;
    let x = r * Vector3::x();
    let mut bodies = vec![
        Body {
            primitive: Primitive::Capsule {
                a: v3(wrist - x * 0.16),
                b: v3(wrist - x * 0.02),
                radius: 0.024,
            },
            albedo: SLEEVE_RGB,
            // A long capsule's bounding sphere would throw a shadow far larger than it.
            casts_shadow: false,
        },
        Body {
            primitive: Primitive::Cuboid {
                centre: v3(wrist + x * 0.045),
                axes: r.matrix().cast::<f32>(),
                half: V3::new(0.045, 0.04, 0.012),
            },
            albedo: SKIN_RGB,
            casts_shadow: true,
        },
    ];
    for (knuckle, tip) in knuckles(hand).iter().zip(pose.fingertips) {
        bodies.push(Body {
            primitive: Primitive::Capsule {
                a: v3(wrist + r * knuckle),
                b: v3(tip),
                radius: 0.009,
            },
            albedo: SKIN_RGB,
            casts_shadow: false,
        });
    }
    bodies
}

/// Both ALOHA arms for a native 14-D state.
pub fn aloha_bodies(aloha: &Aloha, native: &[f32]) -> Vec<Body> {
    let mut bodies = Vec::new();
    for hand in Hand::BOTH {
        let world_from_base = match hand {
            Hand::Left => aloha.rig().world_from_left_base,
            Hand::Right => aloha.rig().world_from_right_base,
        };
        let offset = match hand {
            Hand::Left => 0,
            Hand::Right => 7,
        };
        let mut q = [0.0f64; viperx::ARM_JOINTS];
        for (qi, v) in q.iter_mut().zip(&native[offset..offset + 6]) {
            *qi = f64::from(*v);
        }
        let opening = f64::from(native[offset + 6]);
        let base = v3(Point3::from(world_from_base.translation.vector));
        bodies.push(Body {
            primitive: Primitive::Cylinder {
                a: base,
                b: base + V3::new(0.0, 0.0, 0.07),
                radius: 0.05,
            },
            albedo: ARM_RGB,
            casts_shadow: false,
        });
        let points = viperx::link_points(&q).map(|p| world_from_base * p);
        for (i, pair) in points.windows(2).enumerate().take(viperx::ARM_JOINTS - 1) {
            let radius = if i < 3 { 0.022 } else { 0.017 };
            bodies.push(Body {
                primitive: Primitive::Capsule {
                    a: v3(pair[0]),
                    b: v3(pair[1]),
                    radius,
                },
                albedo: ARM_RGB,
                casts_shadow: true,
            });
        }
        let pinch = world_from_base * viperx::forward_kinematics(&q);
        bodies.extend(gripper_bodies(&pinch, opening));
    }
    bodies
}

fn gripper_bodies(pinch: &Isometry3<f64>, opening: f64) -> Vec<Body> {
    let rotation = pinch.rotation.to_rotation_matrix();
    let x = rotation * Vector3::x();
    let centre = Point3::from(pinch.translation.vector);
    let mut bodies = vec![Body {
        primitive: Primitive::Cuboid {
            centre: v3(centre - x * 0.075),
            axes: Matrix3::from(rotation.matrix().cast::<f32>()),
            half: V3::new(0.02, 0.062, 0.018),
        },
        albedo: ARM_RGB,
        casts_shadow: true,
    }];
    for tip in viperx::fingertips(pinch, opening.clamp(0.0, 1.0)) {
        bodies.push(Body {
            primitive: Primitive::Capsule {
                a: v3(tip - x * 0.05),
                b: v3(tip),
                radius: 0.008,
            },
            albedo: FINGER_RGB,
            casts_shadow: false,
        });
    }
    bodies
}
