//! Pictures of playground states without a GPU: a small CPU rasteriser over MuJoCo's geoms.
//!
//! Why not MuJoCo's own renderer: it needs an OpenGL context (EGL or OSMesa), which the
//! machines this project targets (2 CPU cores, no display, only package registries) cannot be
//! relied on to provide. This module reads every geom's world pose and size from `MjData`,
//! turns boxes, cylinders and spheres into flat-shaded polygons and rasterises them with a
//! depth buffer (2× supersampled); tiny-skia holds the image and writes the PNG. It shows what matters for checking a
//! plan: the desk, drawer, cabinet and sliding door, the block's pose, the gripper, and the
//! button lights (drawn bright while lit, from the observation).

use crate::Playground;
use mujoco_rs::prelude::{MjModel, MjtGeomBase, MjtObjBase};
use std::path::Path;
use tiny_skia::{ColorU8, Pixmap};

/// A pinhole camera looking at `target` from `eye` (world coordinates, metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Camera position.
    pub eye: [f64; 3],
    /// Point looked at.
    pub target: [f64; 3],
    /// Vertical field of view in degrees.
    pub fov_deg: f64,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
}

impl Default for Camera {
    /// In front of the desk, above it, looking at the middle of the scene.
    fn default() -> Self {
        Self {
            eye: [0.2, -1.5, 1.0],
            target: [0.0, -0.1, 0.0],
            fov_deg: 40.0,
            width: 800,
            height: 600,
        }
    }
}

/// Errors of rendering.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RenderError {
    /// Image dimensions that cannot be allocated.
    #[error("cannot make a {width}x{height} image; width and height must be 1..=8192")]
    Size {
        /// Requested width.
        width: u32,
        /// Requested height.
        height: u32,
    },
    /// Writing the PNG failed.
    #[error("writing {path}: {message}")]
    Write {
        /// Target path.
        path: String,
        /// What went wrong.
        message: String,
    },
}

type V3 = [f64; 3];

fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn normalize(a: V3) -> V3 {
    let n = dot(a, a).sqrt().max(1e-12);
    [a[0] / n, a[1] / n, a[2] / n]
}

struct View {
    eye: V3,
    right: V3,
    up: V3,
    fwd: V3,
    focal: f64,
    cx: f64,
    cy: f64,
}

impl View {
    fn new(c: &Camera) -> Self {
        let fwd = normalize(sub(c.target, c.eye));
        let right = normalize(cross(fwd, [0.0, 0.0, 1.0]));
        let up = cross(right, fwd);
        let focal = f64::from(c.height) / 2.0 / (c.fov_deg.to_radians() / 2.0).tan();
        Self {
            eye: c.eye,
            right,
            up,
            fwd,
            focal,
            cx: f64::from(c.width) / 2.0,
            cy: f64::from(c.height) / 2.0,
        }
    }

    /// Pixel coordinates and depth, or `None` behind the camera.
    fn project(&self, p: V3) -> Option<(f32, f32, f64)> {
        let d = sub(p, self.eye);
        let z = dot(d, self.fwd);
        if z < 1e-3 {
            return None;
        }
        let x = self.cx + self.focal * dot(d, self.right) / z;
        let y = self.cy - self.focal * dot(d, self.up) / z;
        Some((x as f32, y as f32, z))
    }
}

/// One flat, convex polygon in screen space: (x, y, view depth) per vertex.
struct Face {
    points: Vec<(f32, f32, f64)>,
    rgb: [f32; 3],
}

/// Supersampling factor per axis (anti-aliased edges).
const SUPERSAMPLE: usize = 2;

/// A colour and depth buffer; triangles are drawn with a per-pixel depth test, so overlapping
/// geoms (a closed drawer under the desk top) hide each other correctly.
struct Raster {
    w: usize,
    h: usize,
    rgb: Vec<[f32; 3]>,
    inv_depth: Vec<f32>,
}

impl Raster {
    fn new(w: usize, h: usize, background: [f32; 3]) -> Self {
        Self {
            w,
            h,
            rgb: vec![background; w * h],
            inv_depth: vec![0.0; w * h],
        }
    }

    /// Fill triangle `a, b, c` (pixel coordinates, view depth) with `rgb` where it is nearest.
    fn triangle(
        &mut self,
        a: (f32, f32, f64),
        b: (f32, f32, f64),
        c: (f32, f32, f64),
        rgb: [f32; 3],
    ) {
        let area = (b.0 - a.0) * (c.1 - a.1) - (b.1 - a.1) * (c.0 - a.0);
        if area.abs() < 1e-6 {
            return;
        }
        let (iza, izb, izc) = ((1.0 / a.2) as f32, (1.0 / b.2) as f32, (1.0 / c.2) as f32);
        let x0 = a.0.min(b.0).min(c.0).floor().max(0.0) as usize;
        let y0 = a.1.min(b.1).min(c.1).floor().max(0.0) as usize;
        let x1 = (a.0.max(b.0).max(c.0).ceil().max(0.0) as usize).min(self.w);
        let y1 = (a.1.max(b.1).max(c.1).ceil().max(0.0) as usize).min(self.h);
        for y in y0..y1 {
            let py = y as f32 + 0.5;
            for x in x0..x1 {
                let px = x as f32 + 0.5;
                let w0 = ((b.0 - px) * (c.1 - py) - (b.1 - py) * (c.0 - px)) / area;
                let w1 = ((c.0 - px) * (a.1 - py) - (c.1 - py) * (a.0 - px)) / area;
                let w2 = 1.0 - w0 - w1;
                if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                    continue;
                }
                // 1/z is linear in screen space.
                let iz = w0 * iza + w1 * izb + w2 * izc;
                let i = y * self.w + x;
                if iz > self.inv_depth[i] {
                    self.inv_depth[i] = iz;
                    self.rgb[i] = rgb;
                }
            }
        }
    }
}

/// Polygons (in the geom's frame) of a geom's surface with their outward normals.
fn geom_polygons(kind: MjtGeomBase, size: V3) -> Vec<(Vec<V3>, V3)> {
    match kind {
        MjtGeomBase::mjGEOM_BOX => {
            let [sx, sy, sz] = size;
            let mut out = Vec::with_capacity(6);
            for axis in 0..3 {
                for sign in [-1.0, 1.0] {
                    let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
                    let mut corners = Vec::with_capacity(4);
                    for (a, b) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                        let mut p = [0.0; 3];
                        p[axis] = sign * size[axis];
                        p[u] = a * size[u];
                        p[v] = b * size[v];
                        corners.push(p);
                    }
                    let mut n = [0.0; 3];
                    n[axis] = sign;
                    out.push((corners, n));
                }
            }
            let _ = (sx, sy, sz);
            out
        }
        MjtGeomBase::mjGEOM_CYLINDER | MjtGeomBase::mjGEOM_CAPSULE => {
            let (r, h) = (size[0], size[1]);
            const SIDES: usize = 16;
            let ring = |z: f64| -> Vec<V3> {
                (0..SIDES)
                    .map(|k| {
                        let t = std::f64::consts::TAU * k as f64 / SIDES as f64;
                        [r * t.cos(), r * t.sin(), z]
                    })
                    .collect()
            };
            let (top, bottom) = (ring(h), ring(-h));
            let mut out = vec![
                (top.clone(), [0.0, 0.0, 1.0]),
                (bottom.iter().rev().copied().collect(), [0.0, 0.0, -1.0]),
            ];
            for k in 0..SIDES {
                let j = (k + 1) % SIDES;
                let t = std::f64::consts::TAU * (k as f64 + 0.5) / SIDES as f64;
                out.push((
                    vec![bottom[k], bottom[j], top[j], top[k]],
                    [t.cos(), t.sin(), 0.0],
                ));
            }
            out
        }
        MjtGeomBase::mjGEOM_SPHERE | MjtGeomBase::mjGEOM_ELLIPSOID => {
            // An octahedron-ish ball is enough at this scale: a 3-ring polyhedron.
            let r = size[0];
            geom_polygons(MjtGeomBase::mjGEOM_CYLINDER, [r * 0.9, r * 0.8, 0.0])
        }
        _ => Vec::new(),
    }
}

/// Render the environment's current state to an RGBA image.
pub fn render(env: &Playground, camera: &Camera) -> Result<Pixmap, RenderError> {
    // The size is checked before the pixels are allocated (100000 x 100000 would abort).
    let mut pixmap = (camera.width <= 8192 && camera.height <= 8192)
        .then(|| Pixmap::new(camera.width, camera.height))
        .flatten()
        .ok_or(RenderError::Size {
            width: camera.width,
            height: camera.height,
        })?;
    let data = env.mj_data();
    let model: &MjModel = data.model();
    let obs = env.observation();
    let view = View::new(camera);
    let light_dir = normalize([0.3, -0.5, 1.0]);
    let lamp_ids: Vec<Option<usize>> = ["lamp_red", "lamp_green", "lamp_blue"]
        .iter()
        .map(|n| model.name_to_id(MjtObjBase::mjOBJ_GEOM, n))
        .collect();
    let lamp_on_rgb = [[1.0, 0.15, 0.1], [0.2, 1.0, 0.2], [0.25, 0.45, 1.0]];

    let mut faces = Vec::new();
    let (types, sizes, rgbas, matids, groups) = (
        model.geom_type(),
        model.geom_size(),
        model.geom_rgba(),
        model.geom_matid(),
        model.geom_group(),
    );
    let mat_rgba = model.mat_rgba();
    let (xpos, xmat) = (data.geom_xpos(), data.geom_xmat());
    for g in 0..types.len() {
        // Group 1 holds markers (e.g. the end-effector site), not scene surfaces; the lamps
        // live there too, and are drawn.
        let is_lamp = lamp_ids.contains(&Some(g));
        if groups[g] == 1 && !is_lamp {
            continue;
        }
        let mut rgba = match usize::try_from(matids[g]) {
            Ok(m) if m < mat_rgba.len() => mat_rgba[m],
            _ => rgbas[g],
        };
        for (i, id) in lamp_ids.iter().enumerate() {
            if *id == Some(g) && obs.light_on(i) {
                rgba = [lamp_on_rgb[i][0], lamp_on_rgb[i][1], lamp_on_rgb[i][2], 1.0];
            }
        }
        if rgba[3] <= 0.01 {
            continue;
        }
        let (p, m) = (xpos[g], xmat[g]);
        let to_world = |l: V3| -> V3 {
            [
                p[0] + m[0] * l[0] + m[1] * l[1] + m[2] * l[2],
                p[1] + m[3] * l[0] + m[4] * l[1] + m[5] * l[2],
                p[2] + m[6] * l[0] + m[7] * l[1] + m[8] * l[2],
            ]
        };
        let rotate = |l: V3| -> V3 {
            [
                m[0] * l[0] + m[1] * l[1] + m[2] * l[2],
                m[3] * l[0] + m[4] * l[1] + m[5] * l[2],
                m[6] * l[0] + m[7] * l[1] + m[8] * l[2],
            ]
        };
        for (poly, n_local) in geom_polygons(types[g], sizes[g]) {
            let world: Vec<V3> = poly.iter().map(|&q| to_world(q)).collect();
            let n = rotate(n_local);
            let centre = world
                .iter()
                .fold([0.0; 3], |a, q| [a[0] + q[0], a[1] + q[1], a[2] + q[2]]);
            let centre = [
                centre[0] / world.len() as f64,
                centre[1] / world.len() as f64,
                centre[2] / world.len() as f64,
            ];
            if dot(n, sub(view.eye, centre)) <= 0.0 {
                continue; // back face
            }
            let Some(points) = world
                .iter()
                .map(|&q| {
                    view.project(q)
                        .map(|(x, y, z)| (x * SUPERSAMPLE as f32, y * SUPERSAMPLE as f32, z))
                })
                .collect::<Option<Vec<_>>>()
            else {
                continue;
            };
            let shade = (0.45 + 0.55 * dot(n, light_dir).max(0.0)) as f32;
            faces.push(Face {
                points,
                rgb: [rgba[0] * shade, rgba[1] * shade, rgba[2] * shade],
            });
        }
    }
    let (w, h) = (camera.width as usize, camera.height as usize);
    let background = [235.0 / 255.0, 238.0 / 255.0, 242.0 / 255.0];
    let mut raster = Raster::new(w * SUPERSAMPLE, h * SUPERSAMPLE, background);
    for f in &faces {
        for k in 1..f.points.len().saturating_sub(1) {
            raster.triangle(f.points[0], f.points[k], f.points[k + 1], f.rgb);
        }
    }
    // Box-filter the supersampled buffer down into the image.
    let n = (SUPERSAMPLE * SUPERSAMPLE) as f32;
    for (i, px) in pixmap.pixels_mut().iter_mut().enumerate() {
        let (x, y) = (i % w, i / w);
        let mut acc = [0.0f32; 3];
        for dy in 0..SUPERSAMPLE {
            for dx in 0..SUPERSAMPLE {
                let c = raster.rgb[(y * SUPERSAMPLE + dy) * raster.w + x * SUPERSAMPLE + dx];
                for k in 0..3 {
                    acc[k] += c[k];
                }
            }
        }
        let to8 = |v: f32| ((v / n).clamp(0.0, 1.0) * 255.0).round() as u8;
        *px = ColorU8::from_rgba(to8(acc[0]), to8(acc[1]), to8(acc[2]), 255).premultiply();
    }
    Ok(pixmap)
}

/// Render and write a PNG.
pub fn render_png(env: &Playground, camera: &Camera, path: &Path) -> Result<(), RenderError> {
    render(env, camera)?
        .save_png(path)
        .map_err(|e| RenderError::Write {
            path: path.display().to_string(),
            message: e.to_string(),
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_block_and_the_desk_are_in_the_picture() {
        let mut env = Playground::new().unwrap();
        env.reset_from_seed(3).unwrap();
        let img = render(
            &env,
            &Camera {
                width: 320,
                height: 240,
                ..Camera::default()
            },
        )
        .unwrap();
        let px = img.pixels();
        // The block is yellow-orange (0.9, 0.7, 0.1) and the desk brown; both must show.
        let yellowish = px
            .iter()
            .filter(|p| p.red() > 150 && p.green() > 100 && p.blue() < 60 && p.red() > p.green())
            .count();
        let desk = px
            .iter()
            .filter(|p| {
                p.red() > p.green() && p.green() > p.blue() && p.red() > 90 && p.blue() < 110
            })
            .count();
        assert!(yellowish > 20, "block pixels: {yellowish}");
        assert!(desk > px.len() / 5, "desk pixels: {desk} of {}", px.len());
        assert!(matches!(
            render(
                &env,
                &Camera {
                    width: 0,
                    ..Camera::default()
                }
            ),
            Err(RenderError::Size { .. })
        ));
    }
}
