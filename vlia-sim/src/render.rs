//! Renders GazeWorld frames: a textured table, a background, the plate, the objects and
//! the acting body (human hand or robot arms), with Lambert shading, a directional light
//! and soft blob shadows on the table. Deterministic: the same inputs give the same bytes.

use nalgebra::{Isometry3, Point3, Vector3};

use vlia_core::camera::PinholeIntrinsics;
use vlia_core::{CoreError, Image, ImageSize, Result};

use crate::catalogue::Surface;
use crate::raycast::{Primitive, V3};

/// Half extents of the table top (x, y ranges in the world frame), metres.
pub const TABLE_X: (f64, f64) = (-0.6, 0.6);
pub const TABLE_Y: (f64, f64) = (-0.45, 0.6);
const FLOOR_RGB: [f32; 3] = [0.32, 0.30, 0.28];
/// Shadow strength (share of direct light blocked) under a shadow caster.
const SHADOW: f32 = 0.55;

/// Something to draw.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Body {
    pub primitive: Primitive,
    pub albedo: [f32; 3],
    /// Whether it darkens the table below it.
    pub casts_shadow: bool,
}

/// A directional light plus ambient light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lighting {
    /// Unit vector pointing towards the light.
    pub direction: Vector3<f64>,
    pub intensity: f32,
    pub ambient: f32,
}

/// Everything a frame shows besides the bodies.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stage {
    pub table: Surface,
    pub background: [f32; 3],
    pub lighting: Lighting,
}

/// A renderer for one image size and field of view, keeping its buffers between frames.
#[derive(Clone, Debug)]
pub struct Renderer {
    intrinsics: PinholeIntrinsics,
    /// Unit ray through each pixel centre, in the camera frame.
    camera_rays: Vec<V3>,
    /// The same rays in the world frame, recomputed once per frame.
    world_rays: Vec<V3>,
    depth: Vec<f32>,
    hit_body: Vec<u32>,
    normals: Vec<V3>,
}

const NO_HIT: u32 = u32::MAX;

impl Renderer {
    /// A renderer of `size` images with a horizontal field of view in degrees.
    pub fn new(size: ImageSize, fov_deg: f64) -> Result<Self> {
        let intrinsics = PinholeIntrinsics::from_horizontal_fov(size, fov_deg)?;
        let mut camera_rays = Vec::with_capacity(size.width as usize * size.height as usize);
        for v in 0..size.height {
            for u in 0..size.width {
                let ray = intrinsics.ray(vlia_core::GazePoint::new(u as f32 + 0.5, v as f32 + 0.5));
                camera_rays.push(ray.cast::<f32>());
            }
        }
        let n = camera_rays.len();
        Ok(Renderer {
            intrinsics,
            camera_rays,
            world_rays: vec![V3::zeros(); n],
            depth: vec![0.0; n],
            hit_body: vec![NO_HIT; n],
            normals: vec![V3::zeros(); n],
        })
    }

    pub fn intrinsics(&self) -> &PinholeIntrinsics {
        &self.intrinsics
    }

    /// Renders one frame seen from `world_from_camera`.
    pub fn render(
        &mut self,
        stage: &Stage,
        bodies: &[Body],
        world_from_camera: &Isometry3<f64>,
    ) -> Image {
        let size = self.intrinsics.size;
        let (w, h) = (size.width as usize, size.height as usize);
        let rotation = world_from_camera
            .rotation
            .to_rotation_matrix()
            .matrix()
            .cast::<f32>();
        let eye: V3 = world_from_camera.translation.vector.cast::<f32>();
        let camera_from_world = world_from_camera.inverse();

        for (world, camera) in self.world_rays.iter_mut().zip(&self.camera_rays) {
            *world = rotation * camera;
        }
        self.depth.fill(f32::INFINITY);
        self.hit_body.fill(NO_HIT);
        for (index, body) in bodies.iter().enumerate() {
            let (x0, x1, y0, y1) = self.screen_rect(&body.primitive, &camera_from_world);
            for y in y0..y1 {
                for x in x0..x1 {
                    let i = y * w + x;
                    if let Some(hit) = body.primitive.intersect(eye, self.world_rays[i])
                        && hit.t < self.depth[i]
                    {
                        self.depth[i] = hit.t;
                        self.hit_body[i] = index as u32;
                        self.normals[i] = hit.normal;
                    }
                }
            }
        }

        let light: V3 = stage.lighting.direction.cast::<f32>();
        let shadow_casters: Vec<(V3, f32)> = bodies
            .iter()
            .filter(|b| b.casts_shadow)
            .map(|b| b.primitive.bounding_sphere())
            .collect();
        let mut image = Image::black(size);
        let data = image.data_mut();
        for i in 0..w * h {
            let dir = self.world_rays[i];
            let rgb = if self.hit_body[i] != NO_HIT {
                let body = &bodies[self.hit_body[i] as usize];
                shade(body.albedo, self.normals[i], light, &stage.lighting, 1.0)
            } else if let Some(p) = table_hit(eye, dir) {
                let shadowed = shadow_casters
                    .iter()
                    .any(|&(c, r)| in_shadow(p, light, c, r));
                let albedo = surface_albedo(&stage.table, p);
                shade(
                    albedo,
                    V3::z(),
                    light,
                    &stage.lighting,
                    if shadowed { 1.0 - SHADOW } else { 1.0 },
                )
            } else if dir.z < 0.0 {
                FLOOR_RGB.map(|c| c * (stage.lighting.ambient + 0.5 * stage.lighting.intensity))
            } else {
                stage
                    .background
                    .map(|c| c * (0.6 + 0.4 * stage.lighting.intensity.min(1.2)))
            };
            for c in 0..3 {
                data[3 * i + c] = (rgb[c].clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
            }
        }
        image
    }

    /// Pixel rectangle `(x0, x1, y0, y1)` (exclusive ends) that can contain the primitive:
    /// the projection of its bounding sphere, or for long shapes (capsules, cylinders) the
    /// union of the projections of spheres around both ends, which is much tighter.
    fn screen_rect(
        &self,
        primitive: &Primitive,
        camera_from_world: &Isometry3<f64>,
    ) -> (usize, usize, usize, usize) {
        let spheres = match *primitive {
            Primitive::Capsule { a, b, radius } | Primitive::Cylinder { a, b, radius } => {
                [(a, radius), (b, radius)]
            }
            _ => {
                let s = primitive.bounding_sphere();
                [s, s]
            }
        };
        let [ra, rb] = spheres.map(|(c, r)| self.sphere_rect(c, r, camera_from_world));
        match (ra, rb) {
            (Some(a), Some(b)) => (a.0.min(b.0), a.1.max(b.1), a.2.min(b.2), a.3.max(b.3)),
            _ => (
                0,
                self.intrinsics.size.width as usize,
                0,
                self.intrinsics.size.height as usize,
            ),
        }
    }

    /// Pixel rectangle of a sphere's projection, `None` when the sphere reaches the camera
    /// plane (then anything may be covered).
    fn sphere_rect(
        &self,
        centre: V3,
        radius: f32,
        camera_from_world: &Isometry3<f64>,
    ) -> Option<(usize, usize, usize, usize)> {
        let size = self.intrinsics.size;
        let c = camera_from_world * Point3::from(centre.cast::<f64>());
        let r = f64::from(radius);
        if c.z - r < 0.02 {
            return None;
        }
        let p = self.intrinsics.project(&c)?;
        // The projected radius of a sphere is at most f * r / (z - r).
        let rp = self.intrinsics.fx.max(self.intrinsics.fy) * r / (c.z - r) + 1.0;
        let clamp = |v: f64, max: u32| v.clamp(0.0, f64::from(max)) as usize;
        Some((
            clamp(f64::from(p.x) - rp, size.width),
            clamp(f64::from(p.x) + rp + 1.0, size.width),
            clamp(f64::from(p.y) - rp, size.height),
            clamp(f64::from(p.y) + rp + 1.0, size.height),
        ))
    }
}

/// Where a ray meets the table top, if it does.
fn table_hit(eye: V3, dir: V3) -> Option<V3> {
    if dir.z >= -1e-6 || eye.z <= 0.0 {
        return None;
    }
    let p = eye + dir * (-eye.z / dir.z);
    let inside = f64::from(p.x) >= TABLE_X.0
        && f64::from(p.x) <= TABLE_X.1
        && f64::from(p.y) >= TABLE_Y.0
        && f64::from(p.y) <= TABLE_Y.1;
    inside.then_some(p)
}

/// Whether table point `p` lies in the shadow of a sphere (centre `c`, radius `r`).
fn in_shadow(p: V3, light: V3, c: V3, r: f32) -> bool {
    let v = c - p;
    let along = v.dot(&light);
    along > 0.0 && v.norm_squared() - along * along < 0.8 * r * r
}

fn surface_albedo(surface: &Surface, p: V3) -> [f32; 3] {
    match surface.checker {
        Some((second, cell)) => {
            let cell = cell as f32;
            let parity = ((p.x / cell).floor() as i64 + (p.y / cell).floor() as i64).rem_euclid(2);
            if parity == 0 { surface.base } else { second }
        }
        None => surface.base,
    }
}

fn shade(
    albedo: [f32; 3],
    normal: V3,
    light: V3,
    lighting: &Lighting,
    direct_share: f32,
) -> [f32; 3] {
    let diffuse = normal.dot(&light).max(0.0) * lighting.intensity * direct_share;
    let k = lighting.ambient + diffuse;
    albedo.map(|a| a * k)
}

/// A renderer error for impossible image sizes, surfaced to configs.
pub fn check_render_size(size: ImageSize) -> Result<()> {
    if size.width > 1024 || size.height > 1024 {
        return Err(CoreError::invalid(format!(
            "GazeWorld renders at most 1024x1024, asked for {}x{}",
            size.width, size.height
        )));
    }
    Ok(())
}
