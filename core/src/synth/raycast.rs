//! CPU ray casting of synthetic scenes: shaded RGB with shadows, exact depth, an object-id buffer,
//! a simulated depth sensor (noise, holes) and point-visibility tests for ground-truth tracks.
//!
//! Rays are cast with an unnormalised direction whose camera-frame z component is 1, so the ray
//! parameter of a hit equals its depth along the optical axis.

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};

use super::objects::{Part, Shape};
use super::scene::{SynthScene, TableTexture, FLOOR_Z_M};
use crate::rng::Rng;
use crate::scene::RgbImage;

/// A part ready for intersection tests: the inverse pose and a world-space bounding sphere.
#[derive(Clone, Copy, Debug)]
pub struct Prim {
    pub part_from_world: Isometry3<f64>,
    pub world_from_part_rotation: UnitQuaternion<f64>,
    pub shape: Shape,
    pub albedo: [f64; 3],
    /// Index of the object in `SynthScene::objects`.
    pub object: usize,
    pub centre_world: Point3<f64>,
    pub radius_m: f64,
}

/// Prepares every part of every object at the given object poses (`world_from_object` per object).
pub fn prepare(scene: &SynthScene, world_from_objects: &[Isometry3<f64>]) -> Vec<Prim> {
    let mut prims = Vec::new();
    for (i, obj) in scene.objects.iter().enumerate() {
        let world_from_object = world_from_objects
            .get(i)
            .copied()
            .unwrap_or(obj.world_from_object);
        for Part {
            object_from_part,
            shape,
            albedo,
        } in &obj.parts
        {
            let world_from_part = world_from_object * object_from_part;
            prims.push(Prim {
                part_from_world: world_from_part.inverse(),
                world_from_part_rotation: world_from_part.rotation,
                shape: *shape,
                albedo: *albedo,
                object: i,
                centre_world: world_from_part * Point3::origin(),
                radius_m: shape.bounding_radius_m() + 1e-4,
            });
        }
    }
    prims
}

/// Object poses as placed in the scene.
pub fn rest_poses(scene: &SynthScene) -> Vec<Isometry3<f64>> {
    scene.objects.iter().map(|o| o.world_from_object).collect()
}

const T_MIN: f64 = 1e-6;

fn quadratic(a: f64, b: f64, c: f64) -> Option<(f64, f64)> {
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 || a.abs() < 1e-18 {
        return None;
    }
    let s = disc.sqrt();
    Some(((-b - s) / (2.0 * a), (-b + s) / (2.0 * a)))
}

/// Nearest hit of a ray with a shape in its part frame: `(t, outward normal)`.
pub fn intersect_shape(
    shape: &Shape,
    o: &Point3<f64>,
    d: &Vector3<f64>,
) -> Option<(f64, Vector3<f64>)> {
    let mut best: Option<(f64, Vector3<f64>)> = None;
    let mut consider = |t: f64, n: Vector3<f64>| {
        if t > T_MIN && best.is_none_or(|(bt, _)| t < bt) {
            best = Some((t, n));
        }
    };
    match *shape {
        Shape::Cuboid { half_m } => {
            let mut t_near = f64::NEG_INFINITY;
            let mut t_far = f64::INFINITY;
            let mut axis = 0;
            let mut sign = 1.0;
            for k in 0..3 {
                if d[k].abs() < 1e-15 {
                    if o[k].abs() > half_m[k] {
                        return None;
                    }
                    continue;
                }
                let t1 = (-half_m[k] - o[k]) / d[k];
                let t2 = (half_m[k] - o[k]) / d[k];
                let (lo, hi, s) = if t1 < t2 {
                    (t1, t2, -1.0)
                } else {
                    (t2, t1, 1.0)
                };
                if lo > t_near {
                    t_near = lo;
                    axis = k;
                    sign = s;
                }
                t_far = t_far.min(hi);
            }
            if t_near <= t_far && t_near > T_MIN {
                let mut n = Vector3::zeros();
                n[axis] = sign;
                consider(t_near, n);
            }
        }
        Shape::Sphere { radius_m } => {
            let oc = o.coords;
            if let Some((t0, t1)) =
                quadratic(d.dot(d), 2.0 * oc.dot(d), oc.dot(&oc) - radius_m * radius_m)
            {
                let t = if t0 > T_MIN { t0 } else { t1 };
                consider(t, (oc + d * t) / radius_m);
            }
        }
        Shape::Cylinder {
            radius_m,
            half_height_m,
        }
        | Shape::Cup {
            radius_m,
            half_height_m,
        } => {
            let open_top = matches!(shape, Shape::Cup { .. });
            let a = d.x * d.x + d.y * d.y;
            let b = 2.0 * (o.x * d.x + o.y * d.y);
            let c = o.x * o.x + o.y * o.y - radius_m * radius_m;
            if let Some((t0, t1)) = quadratic(a, b, c) {
                let z0 = o.z + d.z * t0;
                if z0.abs() <= half_height_m {
                    consider(
                        t0,
                        Vector3::new(o.x + d.x * t0, o.y + d.y * t0, 0.0) / radius_m,
                    );
                }
                if open_top {
                    let z1 = o.z + d.z * t1;
                    if z1.abs() <= half_height_m {
                        consider(
                            t1,
                            -Vector3::new(o.x + d.x * t1, o.y + d.y * t1, 0.0) / radius_m,
                        );
                    }
                }
            }
            if d.z.abs() > 1e-15 {
                let caps: &[(f64, f64)] = if open_top {
                    &[(-1.0, 1.0)]
                } else {
                    &[(-1.0, -1.0), (1.0, 1.0)]
                };
                for &(zs, ns) in caps {
                    let t = (zs * half_height_m - o.z) / d.z;
                    let (x, y) = (o.x + d.x * t, o.y + d.y * t);
                    if x * x + y * y <= radius_m * radius_m {
                        // The cup's floor faces up from inside and down from below.
                        let n = if open_top && d.z > 0.0 { -1.0 } else { ns };
                        consider(t, Vector3::new(0.0, 0.0, n));
                    }
                }
            }
        }
        Shape::Bowl { radius_m, depth_m } => {
            // Half-ellipsoid x²/r² + y²/r² + z²/depth² = 1, z ≤ 0; scale z to a sphere.
            let s = depth_m / radius_m;
            let os = Vector3::new(o.x, o.y, o.z / s);
            let ds = Vector3::new(d.x, d.y, d.z / s);
            if let Some((t0, t1)) = quadratic(
                ds.dot(&ds),
                2.0 * os.dot(&ds),
                os.dot(&os) - radius_m * radius_m,
            ) {
                for (t, sign) in [(t0, 1.0), (t1, -1.0)] {
                    let p = o.coords + d * t;
                    if p.z <= 0.0 {
                        let n = Vector3::new(p.x, p.y, p.z / (s * s)).normalize() * sign;
                        consider(t, n);
                    }
                }
            }
        }
    }
    best
}

/// A ray hit with an object part.
#[derive(Clone, Copy, Debug)]
pub struct Hit {
    pub t: f64,
    pub normal_world: Vector3<f64>,
    pub prim: usize,
}

fn misses_sphere(p: &Prim, o: &Point3<f64>, d: &Vector3<f64>, t_max: f64) -> bool {
    let w = p.centre_world - o;
    let dd = d.dot(d);
    let tca = w.dot(d) / dd;
    let r2 = p.radius_m * p.radius_m;
    let dist2 = w.dot(&w) - tca * tca * dd;
    if dist2 > r2 {
        return true;
    }
    // Sphere entirely behind the origin or beyond t_max.
    let half = ((r2 - dist2).max(0.0) / dd).sqrt();
    tca + half < T_MIN || tca - half > t_max
}

/// Nearest hit of a world ray with the objects, up to `t_max`.
pub fn intersect_prims(
    prims: &[Prim],
    o: &Point3<f64>,
    d: &Vector3<f64>,
    t_max: f64,
) -> Option<Hit> {
    let mut best: Option<Hit> = None;
    for (i, p) in prims.iter().enumerate() {
        let limit = best.map_or(t_max, |b| b.t);
        if misses_sphere(p, o, d, limit) {
            continue;
        }
        let ol = p.part_from_world * o;
        let dl = p.part_from_world.rotation * d;
        if let Some((t, n)) = intersect_shape(&p.shape, &ol, &dl) {
            if t < limit {
                best = Some(Hit {
                    t,
                    normal_world: p.world_from_part_rotation * n,
                    prim: i,
                });
            }
        }
    }
    best
}

/// Whether anything blocks the segment from `o` to `o + d · t_max`.
pub fn blocked(prims: &[Prim], o: &Point3<f64>, d: &Vector3<f64>, t_max: f64) -> bool {
    prims.iter().any(|p| {
        if misses_sphere(p, o, d, t_max) {
            return false;
        }
        let ol = p.part_from_world * o;
        let dl = p.part_from_world.rotation * d;
        intersect_shape(&p.shape, &ol, &dl).is_some_and(|(t, _)| t < t_max)
    })
}

/// A cheap deterministic hash of a lattice cell to [0, 1).
fn hash01(i: i64, j: i64, salt: u64) -> f64 {
    let mut z = (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (j as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ salt;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
}

fn table_albedo(texture: &TableTexture, x: f64, y: f64) -> [f64; 3] {
    let grain = hash01((x * 400.0).floor() as i64, (y * 400.0).floor() as i64, 17);
    match *texture {
        TableTexture::Wood {
            light,
            dark,
            stripes_per_m,
        } => {
            let v = 0.5 + 0.5 * (y * stripes_per_m + 1.5 * (x * 4.0 + y * 2.0).sin()).sin();
            let g = 0.92 + 0.08 * grain;
            [0, 1, 2].map(|k| (light[k] * v + dark[k] * (1.0 - v)) * g)
        }
        TableTexture::Checker { a, b, cell_m } => {
            let parity =
                ((x / cell_m).floor() as i64 + (y / cell_m).floor() as i64).rem_euclid(2) == 0;
            let c = if parity { a } else { b };
            let g = 0.95 + 0.05 * grain;
            c.map(|v| v * g)
        }
        TableTexture::Speckled { base } => {
            let g = 0.85 + 0.15 * grain;
            base.map(|v| v * g)
        }
    }
}

/// What a camera ray hits among the table, the floor and the wall: `(t, normal, albedo)`.
fn hit_background(
    scene: &SynthScene,
    o: &Point3<f64>,
    d: &Vector3<f64>,
) -> Option<(f64, Vector3<f64>, [f64; 3])> {
    let mut best: Option<(f64, Vector3<f64>, [f64; 3])> = None;
    if d.z.abs() > 1e-12 {
        let t = -o.z / d.z;
        let p = o + d * t;
        if t > T_MIN
            && p.x.abs() <= scene.table.half_x_m
            && p.y.abs() <= scene.table.half_y_m
            && o.z > 0.0
        {
            best = Some((
                t,
                Vector3::z(),
                table_albedo(&scene.table.texture, p.x, p.y),
            ));
        }
        let t = (FLOOR_Z_M - o.z) / d.z;
        if t > T_MIN && best.is_none_or(|b| t < b.0) {
            best = Some((t, Vector3::z(), scene.floor_albedo));
        }
    }
    if let Some(wall) = scene.wall {
        if d.y.abs() > 1e-12 {
            let t = (wall.y_m - o.y) / d.y;
            if t > T_MIN && best.is_none_or(|b| t < b.0) {
                let p = o + d * t;
                let shade = 0.97 + 0.03 * hash01((p.x * 200.0) as i64, (p.z * 200.0) as i64, 5);
                best = Some((t, -Vector3::y(), wall.albedo.map(|v| v * shade)));
            }
        }
    }
    best
}

/// A rendered frame: colour, exact depth, which object each pixel shows and how obliquely.
#[derive(Clone, Debug)]
pub struct Render {
    pub rgb: RgbImage,
    /// Row-major exact depth along z, metres; 0 where the ray escaped.
    pub depth_m: Vec<f32>,
    /// Row-major object index per pixel; −1 for table, floor, wall or nothing.
    pub object_id: Vec<i16>,
    /// |cos| of the angle between the surface normal and the viewing ray.
    pub cos_view: Vec<f32>,
}

fn linear_to_srgb8(v: f64) -> u8 {
    let v = v.clamp(0.0, 1.0);
    let s = if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0 + 0.5) as u8
}

/// Camera-frame ray direction (z = 1) of pixel `(x, y)`, rotated into the world.
pub fn pixel_ray_world(scene: &SynthScene, x: f64, y: f64) -> Vector3<f64> {
    let cam = &scene.camera;
    let d_cam = Vector3::new((x - cam.cx) / cam.fx, (y - cam.cy) / cam.fy, 1.0);
    scene.world_from_camera.rotation * d_cam
}

/// Renders the scene with objects at `prims`; `rng` adds a little sensor noise to the colour.
pub fn render(scene: &SynthScene, prims: &[Prim], rng: &mut Rng) -> Render {
    let (w, h) = (scene.camera.width as usize, scene.camera.height as usize);
    let o = Point3::from(scene.world_from_camera.translation.vector);
    let light = scene.lighting;
    let mut rgb = RgbImage::new(w as u32, h as u32);
    let mut depth_m = vec![0f32; w * h];
    let mut object_id = vec![-1i16; w * h];
    let mut cos_view = vec![0f32; w * h];
    let noise_amp = rng.range(0.5, 2.5);
    for y in 0..h {
        for x in 0..w {
            let d = pixel_ray_world(scene, x as f64, y as f64);
            let bg = hit_background(scene, &o, &d);
            let t_bg = bg.map_or(f64::INFINITY, |b| b.0);
            let obj = intersect_prims(prims, &o, &d, t_bg);
            let (t, n, albedo, shiny, id) = match (obj, bg) {
                (Some(hit), _) => {
                    let p = &prims[hit.prim];
                    (hit.t, hit.normal_world, p.albedo, 0.25, p.object as i16)
                }
                (None, Some((t, n, a))) => (t, n, a, 0.03, -1),
                (None, None) => (0.0, Vector3::z(), [0.1, 0.1, 0.12], 0.0, -1),
            };
            let i = y * w + x;
            let mut colour = [
                albedo[0] * light.ambient,
                albedo[1] * light.ambient,
                albedo[2] * light.ambient,
            ];
            if t > 0.0 {
                let p = o + d * t;
                let view = -d.normalize();
                // Face the normal towards the viewer (insides of cups and bowls).
                let n = if n.dot(&view) < 0.0 { -n } else { n };
                let ndl = n.dot(&light.to_light);
                if ndl > 0.0 {
                    let origin = p + n * 1e-4;
                    let lit = !blocked(prims, &origin, &light.to_light, 10.0);
                    if lit {
                        let half = (light.to_light + view).normalize();
                        let spec = shiny * n.dot(&half).max(0.0).powi(32);
                        for k in 0..3 {
                            colour[k] += (albedo[k] * ndl + spec) * light.intensity * light.tint[k];
                        }
                    }
                }
                depth_m[i] = t as f32;
                object_id[i] = id;
                cos_view[i] = n.dot(&view).abs() as f32;
            }
            let px = rgb.get_pixel_mut(x as u32, y as u32);
            for (out, c) in px.0.iter_mut().zip(colour) {
                let v = linear_to_srgb8(c) as f64 + rng.range(-noise_amp, noise_amp);
                *out = v.round().clamp(0.0, 255.0) as u8;
            }
        }
    }
    Render {
        rgb,
        depth_m,
        object_id,
        cos_view,
    }
}

/// Simulates a structured-light / ToF sensor on the exact depth: noise growing with distance,
/// millimetre quantisation, dropouts at depth edges and grazing angles, and a few random holes.
/// Returns raw millimetres (0 = no reading).
pub fn sensor_depth_mm(
    render: &Render,
    width: usize,
    height: usize,
    noisy: bool,
    rng: &mut Rng,
) -> Vec<u16> {
    let to_mm = |z: f32| -> u16 { (z as f64 * 1000.0).round().clamp(0.0, 65535.0) as u16 };
    if !noisy {
        return render.depth_m.iter().map(|&z| to_mm(z)).collect();
    }
    let mut out = vec![0u16; width * height];
    for y in 0..height {
        for x in 0..width {
            let i = y * width + x;
            let z = render.depth_m[i];
            if z <= 0.0 || z > 4.0 {
                continue;
            }
            let mut edge = false;
            for (dx, dy) in [(1i64, 0i64), (0, 1), (-1, 0), (0, -1)] {
                let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                if nx >= 0 && ny >= 0 && (nx as usize) < width && (ny as usize) < height {
                    let zn = render.depth_m[ny as usize * width + nx as usize];
                    // A depth edge: neighbours more than 3 % apart (mixed pixels, shadowed projector).
                    if zn <= 0.0 || (zn - z).abs() > 0.03 * z {
                        edge = true;
                    }
                }
            }
            if edge && rng.chance(0.5) {
                continue;
            }
            if render.cos_view[i] < 0.12 && rng.chance(0.8) {
                continue;
            }
            let zf = z as f64;
            let sigma = 0.0012 + 0.0019 * (zf - 0.4).max(0.0).powi(2);
            out[i] = to_mm((zf + sigma * rng.normal()) as f32);
        }
    }
    let blobs = rng.below(4);
    let scale = width as f64 / 128.0;
    for _ in 0..blobs {
        let cx = rng.range(0.0, width as f64);
        let cy = rng.range(0.0, height as f64);
        let r = rng.range(1.5, 5.0) * scale;
        let (x0, x1) = (
            (cx - r).floor().max(0.0) as usize,
            ((cx + r).ceil() as usize).min(width),
        );
        let (y0, y1) = (
            (cy - r).floor().max(0.0) as usize,
            ((cy + r).ceil() as usize).min(height),
        );
        for y in y0..y1 {
            for x in x0..x1 {
                if (x as f64 - cx).powi(2) + (y as f64 - cy).powi(2) <= r * r {
                    out[y * width + x] = 0;
                }
            }
        }
    }
    out
}

/// Whether a world point on an object's surface is seen by the camera given the objects at `prims`:
/// in front of the camera and not hidden by any part closer than it (2 mm tolerance).
pub fn point_visible(scene: &SynthScene, prims: &[Prim], p_world: &Point3<f64>) -> bool {
    let o = Point3::from(scene.world_from_camera.translation.vector);
    let d = p_world - o;
    let len = d.norm();
    if len < 1e-6 {
        return false;
    }
    let t_max = 1.0 - 0.002 / len;
    !blocked(prims, &o, &d, t_max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_are_hit_where_expected() {
        let o = Point3::new(0.0, 0.0, 1.0);
        let d = Vector3::new(0.0, 0.0, -2.0);
        let (t, n) = intersect_shape(
            &Shape::Cuboid {
                half_m: [0.1, 0.1, 0.2],
            },
            &o,
            &d,
        )
        .unwrap();
        assert!((t - 0.4).abs() < 1e-12 && n.z == 1.0);
        let (t, _) = intersect_shape(&Shape::Sphere { radius_m: 0.5 }, &o, &d).unwrap();
        assert!((t - 0.25).abs() < 1e-12);
        let (t, n) = intersect_shape(
            &Shape::Cylinder {
                radius_m: 0.1,
                half_height_m: 0.3,
            },
            &o,
            &d,
        )
        .unwrap();
        assert!((t - 0.35).abs() < 1e-12 && n.z == 1.0);
        // Looking into an open cup from above reaches its floor.
        let (t, _) = intersect_shape(
            &Shape::Cup {
                radius_m: 0.1,
                half_height_m: 0.3,
            },
            &o,
            &d,
        )
        .unwrap();
        assert!((t - 0.65).abs() < 1e-12);
        // A bowl (rim at z=0) is hit at its inner bottom, z = -depth.
        let (t, _) = intersect_shape(
            &Shape::Bowl {
                radius_m: 0.2,
                depth_m: 0.1,
            },
            &o,
            &d,
        )
        .unwrap();
        assert!((t - 0.55).abs() < 1e-9, "{t}");
        // Side hit on a cylinder.
        let (t, n) = intersect_shape(
            &Shape::Cylinder {
                radius_m: 0.1,
                half_height_m: 0.3,
            },
            &Point3::new(-1.0, 0.0, 0.0),
            &Vector3::new(1.0, 0.0, 0.0),
        )
        .unwrap();
        assert!((t - 0.9).abs() < 1e-12 && (n.x + 1.0).abs() < 1e-12);
        assert!(intersect_shape(
            &Shape::Sphere { radius_m: 0.1 },
            &o,
            &Vector3::new(1.0, 0.0, 0.0)
        )
        .is_none());
    }
}
