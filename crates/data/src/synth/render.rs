//! Ray casting of the synthetic street: camera images (with exact z-depth and a mask of moving
//! objects) and 64-beam velodyne scans. Shading is Lambertian under a fixed sun plus ambient
//! light, so a static surface looks the same from every viewpoint up to the frame's exposure —
//! photometric consistency holds exactly where the geometry is visible.

use rayon::prelude::*;

use super::texture::{detail, fbm, hash01, mix, scale, stripe_coverage};
use super::world::{CURB, GROUND_Y, Hit, Material, World};
use crate::rgb::Rgb8;
use crate::velodyne::VeloPoint;

/// Unit direction towards the sun (y down: the sun is up, to the right and ahead).
const SUN: [f32; 3] = [0.372_678, -0.745_356, 0.552_771];
/// Ambient light.
const AMBIENT: f32 = 0.55;
/// Direct sunlight.
const SUNLIGHT: f32 = 0.6;
/// Depth beyond which ground truth is not written (KITTI-like range; also the lidar range).
pub const MAX_GT_DEPTH: f32 = 120.0;

/// A pinhole camera in the world: `cam_to_world` is row-major 3x4 `[R | C]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// Rotation (camera → world) and centre.
    pub cam_to_world: [[f32; 4]; 3],
    /// `[fx, fy, cx, cy]`, pixel centres at integer coordinates.
    pub k: [f32; 4],
    /// Width.
    pub width: usize,
    /// Height.
    pub height: usize,
}

/// A rendered camera frame.
#[derive(Debug, Clone)]
pub struct Rendered {
    /// 8-bit image after exposure and gamma.
    pub rgb: Rgb8,
    /// z-depth in the camera frame, 0 for sky, row-major.
    pub depth: Vec<f32>,
    /// Pixels showing an independently moving car.
    pub dynamic: Vec<bool>,
}

fn albedo(h: &Hit, fp: f32) -> [f32; 3] {
    let p = h.p;
    match h.material {
        Material::Asphalt => {
            let n = fbm(p[0], p[2], 11, 2.0, 5, fp);
            let mut c = scale([0.26, 0.26, 0.27], 0.75 + 0.5 * n);
            // Dashed centre line and solid edge lines.
            let dash = stripe_coverage(p[2], 6.0, 3.0, fp.max(1e-3));
            let centre = stripe_coverage(p[0], 1000.0, 0.12, fp) * dash;
            let edge = stripe_coverage(p[0].abs() - 4.0, 1000.0, 0.12, fp);
            c = mix(c, [0.85, 0.85, 0.82], (centre + edge).min(1.0));
            c
        }
        Material::Pavement => {
            let joints = 1.0
                - (1.0 - stripe_coverage(p[0], 0.5, 0.02, fp))
                    * (1.0 - stripe_coverage(p[2], 0.5, 0.02, fp));
            let tile = hash01((p[0] / 0.5).floor() as i32, (p[2] / 0.5).floor() as i32, 23);
            let v = 0.55
                + 0.15 * (tile - 0.5) * detail(0.5, fp)
                + 0.1 * (fbm(p[0], p[2], 29, 1.0, 3, fp) - 0.5);
            mix([v, v * 0.97, v * 0.93], [0.3, 0.3, 0.3], joints)
        }
        Material::Kerb => {
            let v = 0.62 + 0.1 * (fbm(p[2], p[1], 31, 0.5, 3, fp) - 0.5);
            [v, v, v * 0.98]
        }
        Material::Facade { style, base, seed } => facade(p, h.n, style, base, seed, fp),
        Material::CarBody(c) => {
            let trim = stripe_coverage(p[1] - (GROUND_Y - 0.55), 1000.0, 0.08, fp);
            mix(
                scale(c, 0.9 + 0.2 * fbm(p[0] + p[2], p[1], 37, 0.7, 2, fp)),
                [0.1, 0.1, 0.1],
                trim,
            )
        }
        Material::Glass => {
            let v = 0.12 + 0.12 * fbm(p[0] + p[2], p[1], 41, 0.6, 3, fp);
            [v, v * 1.05, v * 1.2]
        }
        Material::Tyre => [0.06, 0.06, 0.06],
        Material::Metal(c) => scale(c, 0.85 + 0.3 * fbm(p[1], p[0] + p[2], 43, 0.4, 2, fp)),
        Material::Bark => {
            let ang = p[0] + p[2];
            let v = 0.7 + 0.6 * fbm(ang * 4.0, p[1] * 0.6, 47, 0.5, 3, fp);
            scale([0.32, 0.22, 0.14], v)
        }
        Material::Foliage(seed) => {
            let n = fbm(p[0] + p[1] * 0.7, p[2] - p[1] * 0.3, seed, 0.8, 4, fp);
            mix([0.08, 0.22, 0.06], [0.35, 0.55, 0.18], n)
        }
        Material::Wood(c) => {
            let v = 0.85 + 0.3 * fbm(p[2] * 6.0, p[1], 53, 0.5, 2, fp);
            scale(c, v)
        }
    }
}

fn facade(p: [f32; 3], n: [f32; 3], style: u8, base: [f32; 3], seed: u32, fp: f32) -> [f32; 3] {
    // Horizontal coordinate along the face, height above the pavement.
    let u = if n[0].abs() > 0.5 { p[2] } else { p[0] };
    let v = GROUND_Y - CURB - p[1];
    let noise = fbm(u, v, seed, 3.0, 4, fp);
    let wall = match style {
        0 | 2 => {
            let (bw, bh) = (0.24, 0.075);
            let row = (v / bh).floor();
            let shift = if (row as i32) % 2 == 0 { 0.0 } else { 0.5 * bw };
            let mortar = 1.0
                - (1.0 - stripe_coverage(v, bh, 0.012, fp))
                    * (1.0 - stripe_coverage(u + shift, bw, 0.012, fp));
            let brick = hash01(((u + shift) / bw).floor() as i32, row as i32, seed);
            let c = scale(
                base,
                0.8 + 0.35 * (brick - 0.5) * detail(bh, fp) + 0.3 * (noise - 0.5),
            );
            mix(c, [0.7, 0.68, 0.62], mortar * 0.8)
        }
        1 => scale(base, 0.85 + 0.4 * (noise - 0.5)),
        _ => {
            let joints = 1.0
                - (1.0 - stripe_coverage(v, 1.5, 0.03, fp))
                    * (1.0 - stripe_coverage(u, 2.0, 0.03, fp));
            mix(
                scale(base, 0.9 + 0.3 * (noise - 0.5)),
                scale(base, 0.5),
                joints,
            )
        }
    };
    if style >= 2 {
        return wall;
    }
    // Windows on every floor above the ground floor's door height.
    let (floor_h, pitch, ww, wh, sill) = (3.0, 2.6, 1.2, 1.5, 0.9);
    let fu = u.rem_euclid(pitch);
    let fv = v.rem_euclid(floor_h);
    let in_win = fu > (pitch - ww) / 2.0
        && fu < (pitch + ww) / 2.0
        && fv > sill
        && fv < sill + wh
        && v > 2.0;
    if !in_win {
        return wall;
    }
    let fade = detail(0.3, fp);
    let cell = hash01(
        (u / pitch).floor() as i32,
        (v / floor_h).floor() as i32,
        seed ^ 0x55,
    );
    let glass = [0.1 + 0.25 * cell, 0.13 + 0.25 * cell, 0.18 + 0.3 * cell];
    let frame = 1.0
        - (1.0
            - stripe_coverage(fu - (pitch - ww) / 2.0, 1000.0, 0.12, fp).max(stripe_coverage(
                fu - (pitch + ww) / 2.0,
                1000.0,
                0.12,
                fp,
            )))
            * (1.0 - stripe_coverage(fv - sill - wh / 2.0, 1000.0, 0.06, fp));
    let win = mix(glass, [0.85, 0.85, 0.82], frame);
    mix(wall, win, fade.max(0.35))
}

/// Sky colour for a world direction (depends only on direction, so it never warps consistently).
fn sky(d: [f32; 3]) -> [f32; 3] {
    let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    let el = (-d[1] / len).clamp(-1.0, 1.0);
    let base = mix(
        [0.78, 0.84, 0.9],
        [0.32, 0.5, 0.82],
        (el * 2.5).clamp(0.0, 1.0),
    );
    let e = el.max(0.02) + 0.1;
    let cloud = fbm(d[0] / len / e * 3.0, d[2] / len / e * 3.0, 61, 2.0, 4, 0.0);
    mix(
        base,
        [0.95, 0.95, 0.97],
        ((cloud - 0.55) * 3.0).clamp(0.0, 1.0),
    )
}

fn shade(h: &Hit, fp: f32) -> [f32; 3] {
    let a = albedo(h, fp);
    let ndl = (h.n[0] * SUN[0] + h.n[1] * SUN[1] + h.n[2] * SUN[2]).max(0.0);
    // Cheap ambient occlusion towards the ground.
    let height = (GROUND_Y - h.p[1]).max(0.0);
    let ao = 0.8 + 0.2 * (height / 1.5).min(1.0);
    scale(a, (AMBIENT * ao + SUNLIGHT * ndl).min(1.2))
}

/// Linear radiance to 8 bits: exposure, then gamma 2 (square root), rounded.
fn encode(c: f32, exposure: f32) -> u8 {
    ((c * exposure).clamp(0.0, 1.0).sqrt() * 255.0).round() as u8
}

impl World {
    /// Renders a camera at frame time `time` with the given exposure multiplier.
    pub fn render(&self, view: &View, time: f32, exposure: f32) -> Rendered {
        let (w, h) = (view.width, view.height);
        let [fx, fy, cx, cy] = view.k;
        let r = view.cam_to_world;
        let o = [r[0][3], r[1][3], r[2][3]];
        let pixel_angle = 1.0 / fx.min(fy);
        let mut rgb = Rgb8::new(w, h);
        let mut depth = vec![0.0f32; w * h];
        let mut dynamic = vec![false; w * h];
        rgb.data
            .par_chunks_mut(w * 3)
            .zip(depth.par_chunks_mut(w))
            .zip(dynamic.par_chunks_mut(w))
            .enumerate()
            .for_each(|(y, ((row, drow), mrow))| {
                for x in 0..w {
                    let dc = [(x as f32 - cx) / fx, (y as f32 - cy) / fy, 1.0];
                    let d = [
                        r[0][0] * dc[0] + r[0][1] * dc[1] + r[0][2],
                        r[1][0] * dc[0] + r[1][1] * dc[1] + r[1][2],
                        r[2][0] * dc[0] + r[2][1] * dc[1] + r[2][2],
                    ];
                    let c = match self.intersect(o, d, time) {
                        Some(hit) => {
                            // Camera rays have unit z in the camera frame, so t is the z-depth.
                            drow[x] = hit.t;
                            mrow[x] = hit.dynamic;
                            let dl = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                            let cos = ((hit.n[0] * d[0] + hit.n[1] * d[1] + hit.n[2] * d[2]) / dl)
                                .abs()
                                .max(0.2);
                            shade(&hit, hit.t * dl * pixel_angle / cos)
                        }
                        None => sky(d),
                    };
                    for k in 0..3 {
                        row[x * 3 + k] = encode(c[k], exposure);
                    }
                }
            });
        Rendered {
            rgb,
            depth,
            dynamic,
        }
    }

    /// A 64-beam scan from a velodyne at `velo_to_world` (3x4, velodyne axes x fwd, y left, z up):
    /// elevations evenly from `+2°` to `−24.8°` (HDL-64E), azimuths `−half_fov..half_fov` every
    /// `step_deg`; returns points in the velodyne frame, reflectance = surface albedo luminance.
    pub fn lidar_scan(
        &self,
        velo_to_world: &[[f32; 4]; 3],
        time: f32,
        half_fov_deg: f32,
        step_deg: f32,
    ) -> Vec<VeloPoint> {
        const BEAMS: usize = 64;
        const ELEV_TOP: f32 = 2.0;
        const ELEV_BOTTOM: f32 = -24.8;
        let r = velo_to_world;
        let o = [r[0][3], r[1][3], r[2][3]];
        let n_az = (2.0 * half_fov_deg / step_deg).round() as usize + 1;
        let rows: Vec<Vec<VeloPoint>> = (0..BEAMS)
            .into_par_iter()
            .map(|b| {
                let el = (ELEV_TOP + (ELEV_BOTTOM - ELEV_TOP) * b as f32 / (BEAMS - 1) as f32)
                    .to_radians();
                let mut pts = Vec::with_capacity(n_az);
                for a in 0..n_az {
                    let az = (half_fov_deg - a as f32 * step_deg).to_radians();
                    let dv = [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
                    let d = [
                        r[0][0] * dv[0] + r[0][1] * dv[1] + r[0][2] * dv[2],
                        r[1][0] * dv[0] + r[1][1] * dv[1] + r[1][2] * dv[2],
                        r[2][0] * dv[0] + r[2][1] * dv[1] + r[2][2] * dv[2],
                    ];
                    if let Some(hit) = self.intersect(o, d, time)
                        && hit.t < MAX_GT_DEPTH
                    {
                        let a = albedo(&hit, 1.0);
                        let refl = (0.2989 * a[0] + 0.587 * a[1] + 0.114 * a[2]).clamp(0.0, 1.0);
                        pts.push(VeloPoint {
                            x: hit.t * dv[0],
                            y: hit.t * dv[1],
                            z: hit.t * dv[2],
                            reflectance: refl,
                        });
                    }
                }
                pts
            })
            .collect();
        rows.into_iter().flatten().collect()
    }
}
