//! The procedural street: geometry and its ray intersection.
//!
//! World frame = KITTI camera axes (x right, y down, z forward), origin at the rig (rectified
//! camera 0) of frame 0; the road is the plane `y = GROUND_Y` (the camera is 1.65 m above it) and
//! runs along +z. Road and raised pavements are analytic; everything else (facades, parked cars,
//! poles, lamp arms, tree trunks and canopies, picket fences, railings, a far wall) is a list of
//! simple shapes binned into a 2-D uniform grid over x-z and traversed with a DDA. A few cars move
//! independently (their shapes are offset by `velocity · time`).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Height of the rig above the road (KITTI's colour cameras are 1.65 m high).
pub const GROUND_Y: f32 = 1.65;
/// Kerb height of the pavements.
pub const CURB: f32 = 0.15;
/// Grid cell size in metres (x and z).
const CELL: f32 = 2.0;
/// Nothing of the world is higher than this above the road.
const MAX_HEIGHT: f32 = 40.0;
/// Rays end here (metres along the ray for unit-z camera rays).
pub const T_MAX: f32 = 400.0;
/// Lateral half-extent of the world grid.
const X_EXTENT: f32 = 60.0;
/// Distance from the start of the drive to the first buildings behind the camera.
const Z_BEFORE: f32 = 40.0;
/// Space after the last camera position before the far wall closes the street.
const Z_AFTER_MIN: f32 = 90.0;

/// Surface appearance; evaluated by `render::albedo`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Material {
    /// Road with lane markings.
    Asphalt,
    /// Paving tiles.
    Pavement,
    /// Kerb stones.
    Kerb,
    /// Building facade: `style` 0 brick + windows, 1 plaster + windows, 2 brick, 3 concrete panels.
    Facade {
        /// Style index.
        style: u8,
        /// Base colour.
        base: [f32; 3],
        /// Texture seed.
        seed: u32,
    },
    /// Car paint.
    CarBody([f32; 3]),
    /// Car windows.
    Glass,
    /// Tyres.
    Tyre,
    /// Painted metal (poles, railings).
    Metal([f32; 3]),
    /// Tree bark.
    Bark,
    /// Tree canopy.
    Foliage(u32),
    /// Fence wood.
    Wood([f32; 3]),
}

/// Kind of see-through plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Cutout {
    /// Picket fence: slats of width `slat` every `pitch` metres plus top and bottom rails.
    Picket {
        /// Slat spacing.
        pitch: f32,
        /// Slat width.
        slat: f32,
    },
    /// Railing: two horizontal bars and posts.
    Railing {
        /// Post spacing.
        pitch: f32,
        /// Post width.
        post: f32,
    },
}

/// A primitive shape.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// Axis-aligned box.
    Aabb {
        /// Minimum corner.
        min: [f32; 3],
        /// Maximum corner.
        max: [f32; 3],
    },
    /// Vertical cylinder (no caps) between heights `y0 < y1` (y down, so `y0` is the top).
    Cylinder {
        /// Centre x.
        cx: f32,
        /// Centre z.
        cz: f32,
        /// Radius.
        r: f32,
        /// Top.
        y0: f32,
        /// Bottom.
        y1: f32,
    },
    /// Sphere.
    Sphere {
        /// Centre.
        c: [f32; 3],
        /// Radius.
        r: f32,
    },
    /// A vertical plane `x = const` with a see-through pattern, over `y0..y1`, `z0..z1`.
    Plane {
        /// Plane position.
        x: f32,
        /// Top.
        y0: f32,
        /// Bottom.
        y1: f32,
        /// Start along the street.
        z0: f32,
        /// End along the street.
        z1: f32,
        /// Pattern.
        cutout: Cutout,
    },
}

/// A shape with a material.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Object {
    /// Geometry.
    pub shape: Shape,
    /// Appearance.
    pub material: Material,
}

/// A car driving at constant velocity along z.
#[derive(Debug, Clone, PartialEq)]
pub struct MovingCar {
    /// Parts at time 0.
    pub parts: Vec<Object>,
    /// Bounding box at time 0.
    pub bounds: ([f32; 3], [f32; 3]),
    /// Metres per frame along z.
    pub velocity: f32,
}

/// A ray hit.
#[derive(Debug, Clone, Copy)]
pub struct Hit {
    /// Ray parameter.
    pub t: f32,
    /// Surface normal (unit, facing the ray).
    pub n: [f32; 3],
    /// Material.
    pub material: Material,
    /// Object-space hit point (for moving cars: relative to the car at time 0).
    pub p: [f32; 3],
    /// Hit an independently moving object.
    pub dynamic: bool,
}

/// The whole street.
#[derive(Debug, Clone)]
pub struct World {
    /// Road half-width (kerb at `x = ±road_half`).
    pub road_half: f32,
    /// Lateral position of the camera lane centre.
    pub lane_x: f32,
    /// Static objects.
    pub objects: Vec<Object>,
    /// Moving cars.
    pub cars: Vec<MovingCar>,
    grid_z0: f32,
    nx: usize,
    nz: usize,
    cell_start: Vec<u32>,
    cell_items: Vec<u32>,
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn car_parts(x: f32, z: f32, len: f32, width: f32, height: f32, color: [f32; 3]) -> Vec<Object> {
    let g = GROUND_Y;
    let (hw, hl) = (width / 2.0, len / 2.0);
    let bx = |x0: f32, x1: f32, y0: f32, y1: f32, z0: f32, z1: f32, m: Material| Object {
        shape: Shape::Aabb {
            min: [x + x0, y0, z + z0],
            max: [x + x1, y1, z + z1],
        },
        material: m,
    };
    let mut parts = vec![
        bx(-hw, hw, g - 1.0, g - 0.3, -hl, hl, Material::CarBody(color)),
        bx(
            -hw + 0.12,
            hw - 0.12,
            g - height,
            g - 1.0,
            -hl + 0.9,
            hl - 1.2,
            Material::Glass,
        ),
    ];
    for (sx, sz) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
        let wz = sz * (hl - 0.8);
        let (x0, x1) = if sx < 0.0 {
            (-hw + 0.02, -hw + 0.26)
        } else {
            (hw - 0.26, hw - 0.02)
        };
        parts.push(bx(
            x0,
            x1,
            g - 0.64,
            g,
            wz - 0.32,
            wz + 0.32,
            Material::Tyre,
        ));
    }
    parts
}

fn bounds_of(shape: &Shape) -> ([f32; 3], [f32; 3]) {
    match *shape {
        Shape::Aabb { min, max } => (min, max),
        Shape::Cylinder { cx, cz, r, y0, y1 } => ([cx - r, y0, cz - r], [cx + r, y1, cz + r]),
        Shape::Sphere { c, r } => (
            [c[0] - r, c[1] - r, c[2] - r],
            [c[0] + r, c[1] + r, c[2] + r],
        ),
        Shape::Plane {
            x, y0, y1, z0, z1, ..
        } => ([x - 0.01, y0, z0], [x + 0.01, y1, z1]),
    }
}

fn random_colour(rng: &mut ChaCha8Rng, lo: f32, hi: f32) -> [f32; 3] {
    [
        rng.random_range(lo..hi),
        rng.random_range(lo..hi),
        rng.random_range(lo..hi),
    ]
}

impl World {
    /// Generates a street for a drive of `length` metres whose moving cars start around it.
    pub fn generate(seed: u64, length: f32, moving_cars: usize) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let road_half: f32 = rng.random_range(5.8..6.8);
        let lane_x = (road_half - 2.0) / 2.0;
        let pave_top = GROUND_Y - CURB;
        let z_start = -Z_BEFORE;
        let z_end = length + Z_AFTER_MIN + rng.random_range(0.0..60.0);
        let mut objects = Vec::new();
        for side in [-1.0f32, 1.0] {
            let pave_w: f32 = rng.random_range(2.5..4.0);
            let face = road_half + pave_w;
            // Facades, with alleys that show buildings further back.
            let mut z = z_start;
            while z < z_end {
                let len: f32 = rng.random_range(8.0..25.0);
                if rng.random::<f32>() < 0.15 {
                    let gap = rng.random_range(3.0..8.0);
                    let back = face + rng.random_range(12.0..20.0);
                    let h = rng.random_range(8.0..25.0);
                    let (x0, x1) = if side > 0.0 {
                        (back, back + 10.0)
                    } else {
                        (-back - 10.0, -back)
                    };
                    objects.push(Object {
                        shape: Shape::Aabb {
                            min: [x0, pave_top - h, z - 5.0],
                            max: [x1, pave_top, z + gap + 5.0],
                        },
                        material: Material::Facade {
                            style: rng.random_range(0..4),
                            base: random_colour(&mut rng, 0.35, 0.8),
                            seed: rng.random(),
                        },
                    });
                    z += gap;
                    continue;
                }
                let setback = if rng.random::<f32>() < 0.3 {
                    0.0
                } else {
                    rng.random_range(0.0..2.0)
                };
                let h = rng.random_range(5.0..20.0);
                let fx = face + setback;
                let (x0, x1) = if side > 0.0 {
                    (fx, fx + 12.0)
                } else {
                    (-fx - 12.0, -fx)
                };
                let style: u8 = rng.random_range(0..4);
                let base = match style {
                    0 | 2 => [
                        rng.random_range(0.45..0.7),
                        rng.random_range(0.2..0.35),
                        rng.random_range(0.12..0.25),
                    ],
                    _ => random_colour(&mut rng, 0.45, 0.85),
                };
                objects.push(Object {
                    shape: Shape::Aabb {
                        min: [x0, pave_top - h, z],
                        max: [x1, pave_top, z + len],
                    },
                    material: Material::Facade {
                        style,
                        base,
                        seed: rng.random(),
                    },
                });
                if setback > 0.7 && rng.random::<f32>() < 0.4 {
                    let fh = rng.random_range(1.0..1.3);
                    objects.push(Object {
                        shape: Shape::Plane {
                            x: side * (fx - 0.5),
                            y0: pave_top - fh,
                            y1: pave_top,
                            z0: z + 0.5,
                            z1: z + len - 0.5,
                            cutout: Cutout::Picket {
                                pitch: rng.random_range(0.14..0.25),
                                slat: rng.random_range(0.05..0.09),
                            },
                        },
                        material: Material::Wood(random_colour(&mut rng, 0.4, 0.85)),
                    });
                }
                z += len;
            }
            // Parked cars in the parking lane.
            let mut z = z_start;
            while z < z_end {
                let len = rng.random_range(3.8..4.6);
                if rng.random::<f32>() < 0.55 {
                    let w = rng.random_range(1.7..1.9);
                    let h = rng.random_range(1.4..1.6);
                    let colour = random_colour(&mut rng, 0.05, 0.9);
                    objects.extend(car_parts(
                        side * (road_half - 1.1),
                        z + len / 2.0,
                        len,
                        w,
                        h,
                        colour,
                    ));
                    z += len + rng.random_range(0.8..6.0);
                } else {
                    z += rng.random_range(5.0..10.0);
                }
            }
            // Street lamps: thin poles with an arm over the road.
            let mut z = z_start + rng.random_range(0.0..10.0);
            while z < z_end {
                let (r, h) = (rng.random_range(0.06..0.11), rng.random_range(5.0..8.0));
                let px = side * (road_half + 0.45);
                objects.push(Object {
                    shape: Shape::Cylinder {
                        cx: px,
                        cz: z,
                        r,
                        y0: pave_top - h,
                        y1: pave_top,
                    },
                    material: Material::Metal([0.35, 0.37, 0.4]),
                });
                let arm = rng.random_range(1.2..2.0);
                let (ax0, ax1) = if side > 0.0 {
                    (px - arm, px)
                } else {
                    (px, px + arm)
                };
                objects.push(Object {
                    shape: Shape::Aabb {
                        min: [ax0, pave_top - h, z - 0.05],
                        max: [ax1, pave_top - h + 0.1, z + 0.05],
                    },
                    material: Material::Metal([0.35, 0.37, 0.4]),
                });
                z += rng.random_range(12.0..25.0);
            }
            // Trees on wide pavements.
            if pave_w > 2.8 {
                let mut z = z_start + rng.random_range(0.0..8.0);
                while z < z_end {
                    if rng.random::<f32>() < 0.6 {
                        let (r, h) = (rng.random_range(0.12..0.25), rng.random_range(2.5..3.5));
                        let tx = side * (road_half + 1.6);
                        objects.push(Object {
                            shape: Shape::Cylinder {
                                cx: tx,
                                cz: z,
                                r,
                                y0: pave_top - h,
                                y1: pave_top,
                            },
                            material: Material::Bark,
                        });
                        let cr = rng.random_range(1.3..2.2);
                        objects.push(Object {
                            shape: Shape::Sphere {
                                c: [tx, pave_top - h - 0.5 * cr, z],
                                r: cr,
                            },
                            material: Material::Foliage(rng.random()),
                        });
                    }
                    z += rng.random_range(7.0..16.0);
                }
            }
            // Railings along the kerb.
            let mut z = z_start;
            while z < z_end {
                let len = rng.random_range(6.0..15.0);
                if rng.random::<f32>() < 0.25 {
                    objects.push(Object {
                        shape: Shape::Plane {
                            x: side * (road_half + 0.25),
                            y0: pave_top - 1.0,
                            y1: pave_top,
                            z0: z,
                            z1: z + len,
                            cutout: Cutout::Railing {
                                pitch: rng.random_range(1.2..2.0),
                                post: 0.05,
                            },
                        },
                        material: Material::Metal(random_colour(&mut rng, 0.1, 0.5)),
                    });
                }
                z += len + rng.random_range(5.0..20.0);
            }
        }
        // The far wall closing the street.
        let wall_h = rng.random_range(15.0..30.0);
        objects.push(Object {
            shape: Shape::Aabb {
                min: [-X_EXTENT, pave_top - wall_h, z_end],
                max: [X_EXTENT, pave_top, z_end + 5.0],
            },
            material: Material::Facade {
                style: 1,
                base: random_colour(&mut rng, 0.5, 0.8),
                seed: rng.random(),
            },
        });
        let mut cars = Vec::new();
        for i in 0..moving_cars {
            let oncoming = i % 2 == 0;
            let (x, z0, v) = if oncoming {
                (
                    -lane_x,
                    rng.random_range(30.0..length.max(31.0) + 100.0),
                    -rng.random_range(0.8..1.6),
                )
            } else {
                // Faster than the fastest camera, so it pulls away and never collides.
                (
                    lane_x,
                    rng.random_range(12.0..25.0),
                    rng.random_range(1.7..2.1),
                )
            };
            let len = rng.random_range(3.8..4.6);
            let parts = car_parts(
                x,
                z0,
                len,
                rng.random_range(1.7..1.9),
                rng.random_range(1.4..1.6),
                random_colour(&mut rng, 0.05, 0.9),
            );
            let mut lo = [f32::MAX; 3];
            let mut hi = [f32::MIN; 3];
            for p in &parts {
                let (a, b) = bounds_of(&p.shape);
                for k in 0..3 {
                    lo[k] = lo[k].min(a[k]);
                    hi[k] = hi[k].max(b[k]);
                }
            }
            cars.push(MovingCar {
                parts,
                bounds: (lo, hi),
                velocity: v,
            });
        }
        let mut w = World {
            road_half,
            lane_x,
            objects,
            cars,
            grid_z0: z_start - 10.0,
            nx: 0,
            nz: 0,
            cell_start: vec![],
            cell_items: vec![],
        };
        w.build_grid(z_end + 10.0);
        w
    }

    fn build_grid(&mut self, z1: f32) {
        self.nx = (2.0 * X_EXTENT / CELL).ceil() as usize;
        self.nz = ((z1 - self.grid_z0) / CELL).ceil() as usize;
        let mut cells: Vec<Vec<u32>> = vec![Vec::new(); self.nx * self.nz];
        for (i, o) in self.objects.iter().enumerate() {
            let (lo, hi) = bounds_of(&o.shape);
            let cx0 = self.cell_x(lo[0]);
            let cx1 = self.cell_x(hi[0]);
            let cz0 = self.cell_z(lo[2]);
            let cz1 = self.cell_z(hi[2]);
            for cz in cz0..=cz1 {
                for cx in cx0..=cx1 {
                    cells[cz * self.nx + cx].push(i as u32);
                }
            }
        }
        self.cell_start = Vec::with_capacity(cells.len() + 1);
        self.cell_items.clear();
        for c in &cells {
            self.cell_start.push(self.cell_items.len() as u32);
            self.cell_items.extend_from_slice(c);
        }
        self.cell_start.push(self.cell_items.len() as u32);
    }

    fn cell_x(&self, x: f32) -> usize {
        (((x + X_EXTENT) / CELL).floor().max(0.0) as usize).min(self.nx - 1)
    }

    fn cell_z(&self, z: f32) -> usize {
        (((z - self.grid_z0) / CELL).floor().max(0.0) as usize).min(self.nz - 1)
    }

    /// Nearest hit along `o + t·d` for `t` in `(T_MIN, T_MAX)`, at frame time `time`.
    pub fn intersect(&self, o: [f32; 3], d: [f32; 3], time: f32) -> Option<Hit> {
        let mut best = self.terrain(o, d);
        let mut t_end = best.map_or(T_MAX, |h| h.t);
        if d[1] < 0.0 {
            t_end = t_end.min((GROUND_Y - MAX_HEIGHT - o[1]) / d[1]);
        }
        self.traverse(o, d, t_end, &mut best);
        for car in &self.cars {
            let off = car.velocity * time;
            let oc = [o[0], o[1], o[2] - off];
            let limit = best.map_or(T_MAX, |h| h.t);
            if aabb(oc, d, car.bounds.0, car.bounds.1, limit).is_none() {
                continue;
            }
            for part in &car.parts {
                let limit = best.map_or(T_MAX, |h| h.t);
                if let Some(mut h) = intersect_shape(&part.shape, oc, d, limit) {
                    h.material = part.material;
                    h.dynamic = true;
                    best = Some(h);
                }
            }
        }
        best
    }

    fn terrain(&self, o: [f32; 3], d: [f32; 3]) -> Option<Hit> {
        let rh = self.road_half;
        let pave_top = GROUND_Y - CURB;
        if d[1] > 1e-9 {
            let t = (pave_top - o[1]) / d[1];
            if t > 0.0 {
                let x = o[0] + t * d[0];
                if x.abs() >= rh {
                    let p = [x, pave_top, o[2] + t * d[2]];
                    return Some(Hit {
                        t,
                        n: [0.0, -1.0, 0.0],
                        material: Material::Pavement,
                        p,
                        dynamic: false,
                    });
                }
            }
            let t = (GROUND_Y - o[1]) / d[1];
            if t > 0.0 {
                let x = o[0] + t * d[0];
                if x.abs() < rh {
                    let p = [x, GROUND_Y, o[2] + t * d[2]];
                    return Some(Hit {
                        t,
                        n: [0.0, -1.0, 0.0],
                        material: Material::Asphalt,
                        p,
                        dynamic: false,
                    });
                }
                // Between the two planes the ray crossed a kerb face.
                let xk = rh * x.signum();
                let tk = (xk - o[0]) / d[0];
                let p = [xk, o[1] + tk * d[1], o[2] + tk * d[2]];
                return Some(Hit {
                    t: tk,
                    n: [-x.signum(), 0.0, 0.0],
                    material: Material::Kerb,
                    p,
                    dynamic: false,
                });
            }
        }
        None
    }

    fn traverse(&self, o: [f32; 3], d: [f32; 3], t_end: f32, best: &mut Option<Hit>) {
        let gx0 = -X_EXTENT;
        let gz0 = self.grid_z0;
        let (gx1, gz1) = (gx0 + self.nx as f32 * CELL, gz0 + self.nz as f32 * CELL);
        // Clip the ray to the grid's x-z rectangle.
        let mut t0 = 0.0f32;
        let mut t1 = t_end;
        for (oa, da, lo, hi) in [(o[0], d[0], gx0, gx1), (o[2], d[2], gz0, gz1)] {
            if da.abs() < 1e-12 {
                if oa < lo || oa > hi {
                    return;
                }
            } else {
                let (a, b) = ((lo - oa) / da, (hi - oa) / da);
                t0 = t0.max(a.min(b));
                t1 = t1.min(a.max(b));
            }
        }
        if t0 > t1 {
            return;
        }
        let px = o[0] + t0 * d[0];
        let pz = o[2] + t0 * d[2];
        let mut cx = self.cell_x(px) as i64;
        let mut cz = self.cell_z(pz) as i64;
        let step_x: i64 = if d[0] > 0.0 { 1 } else { -1 };
        let step_z: i64 = if d[2] > 0.0 { 1 } else { -1 };
        let next_bound = |c: i64, step: i64, g0: f32| g0 + (c + i64::from(step > 0)) as f32 * CELL;
        let mut tmx = if d[0].abs() > 1e-12 {
            (next_bound(cx, step_x, gx0) - o[0]) / d[0]
        } else {
            f32::INFINITY
        };
        let mut tmz = if d[2].abs() > 1e-12 {
            (next_bound(cz, step_z, gz0) - o[2]) / d[2]
        } else {
            f32::INFINITY
        };
        let tdx = if d[0].abs() > 1e-12 {
            CELL / d[0].abs()
        } else {
            f32::INFINITY
        };
        let tdz = if d[2].abs() > 1e-12 {
            CELL / d[2].abs()
        } else {
            f32::INFINITY
        };
        loop {
            let cell = cz as usize * self.nx + cx as usize;
            let (s, e) = (
                self.cell_start[cell] as usize,
                self.cell_start[cell + 1] as usize,
            );
            for &i in &self.cell_items[s..e] {
                let obj = &self.objects[i as usize];
                let limit = best.map_or(t_end, |h| h.t.min(t_end));
                if let Some(mut h) = intersect_shape(&obj.shape, o, d, limit) {
                    h.material = obj.material;
                    *best = Some(h);
                }
            }
            let exit = tmx.min(tmz);
            if best.is_some_and(|h| h.t <= exit) || exit > t1 {
                return;
            }
            if tmx < tmz {
                cx += step_x;
                tmx += tdx;
                if cx < 0 || cx >= self.nx as i64 {
                    return;
                }
            } else {
                cz += step_z;
                tmz += tdz;
                if cz < 0 || cz >= self.nz as i64 {
                    return;
                }
            }
        }
    }
}

/// Smallest ray parameter accepted (avoids self-hits).
const T_MIN: f32 = 1e-3;

fn aabb(
    o: [f32; 3],
    d: [f32; 3],
    lo: [f32; 3],
    hi: [f32; 3],
    limit: f32,
) -> Option<(f32, usize, f32)> {
    let mut tn = f32::MIN;
    let mut tf = f32::MAX;
    let mut axis = 0;
    let mut sign = 0.0;
    for k in 0..3 {
        if d[k].abs() < 1e-12 {
            if o[k] < lo[k] || o[k] > hi[k] {
                return None;
            }
            continue;
        }
        let inv = 1.0 / d[k];
        let (mut a, mut b) = ((lo[k] - o[k]) * inv, (hi[k] - o[k]) * inv);
        let mut s = -1.0;
        if a > b {
            std::mem::swap(&mut a, &mut b);
            s = 1.0;
        }
        if a > tn {
            tn = a;
            axis = k;
            sign = s;
        }
        tf = tf.min(b);
    }
    if tn > tf || tn < T_MIN || tn >= limit {
        return None;
    }
    Some((tn, axis, sign))
}

fn intersect_shape(shape: &Shape, o: [f32; 3], d: [f32; 3], limit: f32) -> Option<Hit> {
    let at = |t: f32| [o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]];
    let dummy = Material::Tyre;
    match *shape {
        Shape::Aabb { min, max } => {
            let (t, axis, sign) = aabb(o, d, min, max, limit)?;
            let mut n = [0.0; 3];
            n[axis] = sign;
            Some(Hit {
                t,
                n,
                material: dummy,
                p: at(t),
                dynamic: false,
            })
        }
        Shape::Cylinder { cx, cz, r, y0, y1 } => {
            let (ox, oz) = (o[0] - cx, o[2] - cz);
            let a = d[0] * d[0] + d[2] * d[2];
            if a < 1e-12 {
                return None;
            }
            let b = ox * d[0] + oz * d[2];
            let c = ox * ox + oz * oz - r * r;
            let disc = b * b - a * c;
            if disc < 0.0 {
                return None;
            }
            let t = (-b - disc.sqrt()) / a;
            if t < T_MIN || t >= limit {
                return None;
            }
            let p = at(t);
            if p[1] < y0 || p[1] > y1 {
                return None;
            }
            Some(Hit {
                t,
                n: [(p[0] - cx) / r, 0.0, (p[2] - cz) / r],
                material: dummy,
                p,
                dynamic: false,
            })
        }
        Shape::Sphere { c, r } => {
            let oc = [o[0] - c[0], o[1] - c[1], o[2] - c[2]];
            let a = dot(d, d);
            let b = dot(oc, d);
            let disc = b * b - a * (dot(oc, oc) - r * r);
            if disc < 0.0 {
                return None;
            }
            let t = (-b - disc.sqrt()) / a;
            if t < T_MIN || t >= limit {
                return None;
            }
            let p = at(t);
            Some(Hit {
                t,
                n: [(p[0] - c[0]) / r, (p[1] - c[1]) / r, (p[2] - c[2]) / r],
                material: dummy,
                p,
                dynamic: false,
            })
        }
        Shape::Plane {
            x,
            y0,
            y1,
            z0,
            z1,
            cutout,
        } => {
            if d[0].abs() < 1e-12 {
                return None;
            }
            let t = (x - o[0]) / d[0];
            if t < T_MIN || t >= limit {
                return None;
            }
            let p = at(t);
            if p[1] < y0 || p[1] > y1 || p[2] < z0 || p[2] > z1 {
                return None;
            }
            let (u, h) = (p[2] - z0, y1 - p[1]);
            let solid = match cutout {
                Cutout::Picket { pitch, slat } => {
                    u.rem_euclid(pitch) < slat || (h > 0.15 && h < 0.22) || (y1 - y0 - h) < 0.07
                }
                Cutout::Railing { pitch, post } => {
                    u.rem_euclid(pitch) < post
                        || (h - 0.45).abs() < 0.03
                        || (h - (y1 - y0 - 0.03)).abs() < 0.03
                }
            };
            if !solid {
                return None;
            }
            Some(Hit {
                t,
                n: [-d[0].signum(), 0.0, 0.0],
                material: dummy,
                p,
                dynamic: false,
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ground_and_grid_hits_agree_with_brute_force() {
        let w = World::generate(7, 60.0, 2);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut hits = 0;
        for _ in 0..400 {
            let o = [w.lane_x, 0.0, rng.random_range(0.0..60.0)];
            let d = [
                rng.random_range(-1.0..1.0),
                rng.random_range(-0.3..0.3),
                1.0,
            ];
            let fast = w.intersect(o, d, 3.0);
            // Brute force over all static objects + terrain + cars.
            let mut best = w.terrain(o, d);
            for obj in &w.objects {
                let lim = best.map_or(T_MAX, |h| h.t);
                if let Some(h) = intersect_shape(&obj.shape, o, d, lim) {
                    best = Some(h);
                }
            }
            for car in &w.cars {
                let oc = [o[0], o[1], o[2] - car.velocity * 3.0];
                for p in &car.parts {
                    let lim = best.map_or(T_MAX, |h| h.t);
                    if let Some(h) = intersect_shape(&p.shape, oc, d, lim) {
                        best = Some(h);
                    }
                }
            }
            match (fast, best) {
                (Some(a), Some(b)) => {
                    assert!(
                        (a.t - b.t).abs() < 1e-3 * b.t.max(1.0),
                        "{} vs {}",
                        a.t,
                        b.t
                    );
                    hits += 1;
                }
                (None, None) => {}
                (a, b) => {
                    // Brute force has no height cut-off; only sky rays may differ.
                    assert!(
                        a.is_none() && d[1] < 0.0,
                        "{:?} vs {:?}",
                        a.map(|h| h.t),
                        b.map(|h| h.t)
                    );
                }
            }
        }
        assert!(hits > 300, "{hits}");
    }
}
