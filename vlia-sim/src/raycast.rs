//! Analytic ray casting of the few primitives GazeWorld is made of. Hand-written: a
//! general renderer (or a ray-tracing crate) would be far slower than these closed-form
//! intersections for scenes of ~30 primitives at 64x64, where the target is thousands of
//! frames per second on one core.

use nalgebra::{Matrix3, Vector3};

pub type V3 = Vector3<f32>;

/// A surface the renderer can hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Primitive {
    Sphere {
        centre: V3,
        radius: f32,
    },
    /// A cylinder with hemispherical ends, between `a` and `b`.
    Capsule {
        a: V3,
        b: V3,
        radius: f32,
    },
    /// A flat-capped cylinder between `a` and `b`.
    Cylinder {
        a: V3,
        b: V3,
        radius: f32,
    },
    /// A box: `axes` columns are its local x, y, z in world coordinates.
    Cuboid {
        centre: V3,
        axes: Matrix3<f32>,
        half: V3,
    },
}

/// Where a ray hit: distance along the (unit) ray and the outward unit normal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f32,
    pub normal: V3,
}

const EPS: f32 = 1e-6;

impl Primitive {
    /// Centre and radius of a sphere enclosing the primitive.
    pub fn bounding_sphere(&self) -> (V3, f32) {
        match *self {
            Primitive::Sphere { centre, radius } => (centre, radius),
            Primitive::Capsule { a, b, radius } => ((a + b) / 2.0, (b - a).norm() / 2.0 + radius),
            Primitive::Cylinder { a, b, radius } => {
                let half = (b - a).norm() / 2.0;
                ((a + b) / 2.0, (half * half + radius * radius).sqrt())
            }
            Primitive::Cuboid { centre, half, .. } => (centre, half.norm()),
        }
    }

    /// The nearest hit in front of `origin` along unit direction `dir`.
    pub fn intersect(&self, origin: V3, dir: V3) -> Option<Hit> {
        match *self {
            Primitive::Sphere { centre, radius } => sphere(origin, dir, centre, radius),
            Primitive::Capsule { a, b, radius } => capsule(origin, dir, a, b, radius),
            Primitive::Cylinder { a, b, radius } => cylinder(origin, dir, a, b, radius),
            Primitive::Cuboid { centre, axes, half } => cuboid(origin, dir, centre, &axes, half),
        }
    }
}

fn sphere(origin: V3, dir: V3, centre: V3, radius: f32) -> Option<Hit> {
    let oc = origin - centre;
    let b = oc.dot(&dir);
    let c = oc.norm_squared() - radius * radius;
    let h = b * b - c;
    if h < 0.0 {
        return None;
    }
    let t = -b - h.sqrt();
    (t > EPS).then(|| Hit {
        t,
        normal: (origin + dir * t - centre) / radius,
    })
}

fn capsule(origin: V3, dir: V3, a: V3, b: V3, radius: f32) -> Option<Hit> {
    let ba = b - a;
    let oa = origin - a;
    let baba = ba.norm_squared();
    let bard = ba.dot(&dir);
    let baoa = ba.dot(&oa);
    let k2 = baba - bard * bard;
    let k1 = baba * oa.dot(&dir) - baoa * bard;
    let k0 = baba * oa.norm_squared() - baoa * baoa - radius * radius * baba;
    let h = k1 * k1 - k2 * k0;
    if h < 0.0 {
        return None;
    }
    let mut t = f32::INFINITY;
    if k2 > EPS {
        let tb = (-k1 - h.sqrt()) / k2;
        let y = baoa + tb * bard;
        if y > 0.0 && y < baba && tb > EPS {
            t = tb;
        }
    }
    if !t.is_finite() {
        // The body was missed or the ray runs along the axis: try both end spheres.
        let ends = [
            sphere(origin, dir, a, radius),
            sphere(origin, dir, b, radius),
        ];
        t = ends
            .iter()
            .flatten()
            .map(|h| h.t)
            .fold(f32::INFINITY, f32::min);
    }
    if !t.is_finite() {
        return None;
    }
    let p = origin + dir * t - a;
    let s = (p.dot(&ba) / baba).clamp(0.0, 1.0);
    Some(Hit {
        t,
        normal: (p - ba * s) / radius,
    })
}

fn cylinder(origin: V3, dir: V3, a: V3, b: V3, radius: f32) -> Option<Hit> {
    let ba = b - a;
    let oc = origin - a;
    let baba = ba.norm_squared();
    let bard = ba.dot(&dir);
    let baoc = ba.dot(&oc);
    let k2 = baba - bard * bard;
    let k1 = baba * oc.dot(&dir) - baoc * bard;
    let k0 = baba * oc.norm_squared() - baoc * baoc - radius * radius * baba;
    let mut best: Option<Hit> = None;
    let mut consider = |hit: Hit| {
        if hit.t > EPS && best.is_none_or(|b| hit.t < b.t) {
            best = Some(hit);
        }
    };
    if k2 > EPS {
        let h = k1 * k1 - k2 * k0;
        if h < 0.0 {
            return None;
        }
        let t = (-k1 - h.sqrt()) / k2;
        let y = baoc + t * bard;
        if y > 0.0 && y < baba {
            consider(Hit {
                t,
                normal: (oc + dir * t - ba * (y / baba)) / radius,
            });
        }
    }
    // The caps: planes through a and b, hit within the radius.
    if bard.abs() > EPS {
        let axis = ba / baba.sqrt();
        for (end, sign) in [(a, -1.0f32), (b, 1.0)] {
            let t = (end - origin).dot(&ba) / bard;
            let p = origin + dir * t;
            let radial = (p - end) - axis * (p - end).dot(&axis);
            if radial.norm_squared() <= radius * radius {
                consider(Hit {
                    t,
                    normal: axis * sign,
                });
            }
        }
    }
    best
}

fn cuboid(origin: V3, dir: V3, centre: V3, axes: &Matrix3<f32>, half: V3) -> Option<Hit> {
    let o = axes.transpose() * (origin - centre);
    let d = axes.transpose() * dir;
    let (mut t_near, mut t_far) = (f32::NEG_INFINITY, f32::INFINITY);
    let mut near_axis = 0;
    let mut near_sign = 1.0f32;
    for i in 0..3 {
        if d[i].abs() < EPS {
            if o[i].abs() > half[i] {
                return None;
            }
            continue;
        }
        let inv = 1.0 / d[i];
        let (t0, t1) = ((-half[i] - o[i]) * inv, (half[i] - o[i]) * inv);
        let (lo, hi, sign) = if t0 < t1 {
            (t0, t1, -1.0)
        } else {
            (t1, t0, 1.0)
        };
        if lo > t_near {
            t_near = lo;
            near_axis = i;
            near_sign = sign;
        }
        t_far = t_far.min(hi);
        if t_near > t_far {
            return None;
        }
    }
    if t_near <= EPS {
        return None;
    }
    let normal = axes.column(near_axis) * near_sign;
    Some(Hit { t: t_near, normal })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ray_z() -> (V3, V3) {
        (V3::zeros(), V3::new(0.0, 0.0, 1.0))
    }

    #[test]
    fn hits_at_known_distances_with_outward_normals() {
        let (o, d) = ray_z();
        let far = V3::new(0.0, 0.0, 5.0);
        let cases = [
            (
                Primitive::Sphere {
                    centre: far,
                    radius: 1.0,
                },
                4.0,
            ),
            (
                Primitive::Capsule {
                    a: V3::new(-1.0, 0.0, 5.0),
                    b: V3::new(1.0, 0.0, 5.0),
                    radius: 0.5,
                },
                4.5,
            ),
            (
                Primitive::Cylinder {
                    a: V3::new(0.0, -1.0, 5.0),
                    b: V3::new(0.0, 1.0, 5.0),
                    radius: 0.25,
                },
                4.75,
            ),
            (
                Primitive::Cuboid {
                    centre: far,
                    axes: Matrix3::identity(),
                    half: V3::new(1.0, 1.0, 0.5),
                },
                4.5,
            ),
        ];
        for (p, expected) in cases {
            let hit = p.intersect(o, d).unwrap_or_else(|| panic!("{p:?} missed"));
            assert!((hit.t - expected).abs() < 1e-5, "{p:?}: {}", hit.t);
            assert!(
                (hit.normal - V3::new(0.0, 0.0, -1.0)).norm() < 1e-4,
                "{p:?}: {:?}",
                hit.normal
            );
            // Just beside the bounding sphere, every primitive is missed.
            let (c, r) = p.bounding_sphere();
            let aside = V3::new(c.x + r + 0.01, 0.0, 0.0);
            assert!(p.intersect(aside, d).is_none(), "{p:?}");
        }
    }

    #[test]
    fn caps_and_ends_are_hit_along_the_axis() {
        let (o, d) = ray_z();
        let cyl = Primitive::Cylinder {
            a: V3::new(0.0, 0.0, 3.0),
            b: V3::new(0.0, 0.0, 4.0),
            radius: 0.5,
        };
        let hit = cyl.intersect(o, d).unwrap();
        assert!((hit.t - 3.0).abs() < 1e-5 && hit.normal.z < -0.99);
        let cap = Primitive::Capsule {
            a: V3::new(0.0, 0.0, 3.0),
            b: V3::new(0.0, 0.0, 4.0),
            radius: 0.5,
        };
        assert!((cap.intersect(o, d).unwrap().t - 2.5).abs() < 1e-5);
        // A rotated box: 45 deg about y, hit on an edge-on face.
        let r =
            nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), std::f32::consts::FRAC_PI_4);
        let b = Primitive::Cuboid {
            centre: V3::new(0.0, 0.0, 5.0),
            axes: *r.matrix(),
            half: V3::new(0.5, 0.5, 0.5),
        };
        let hit = b.intersect(o, d).unwrap();
        assert!(
            (hit.t - (5.0 - 0.5 * 2f32.sqrt())).abs() < 1e-4,
            "{}",
            hit.t
        );
        // Behind the origin: nothing.
        let behind = Primitive::Sphere {
            centre: V3::new(0.0, 0.0, -5.0),
            radius: 1.0,
        };
        assert!(behind.intersect(o, d).is_none());
    }
}
