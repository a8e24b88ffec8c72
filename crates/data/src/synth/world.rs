//! The procedural street: geometry and its ray intersection.
//!
//! World frame = KITTI camera axes (x right, y down, z forward), origin at the rig (rectified
//! camera 0) of frame 0; the road is the plane `y = GROUND_Y` (the camera is 1.65 m above it) and
//! runs along +z. Road and raised pavements are analytic; everything else (facades, parked cars,
//! poles, lamp arms, tree trunks and canopies, picket fences, railings, a far wall) is a list of
//! simple shapes binned into a 2-D uniform grid over x-z and traversed with a DDA. A few cars move
//! independently (their shapes are offset by `velocity · time`). [`World::generate_with`] lays the
//! street out in named steps, drawing every size, spacing and chance from [`WorldParams`].

use std::ops::Range;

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

/// Number of facade styles `render::albedo` draws (see [`Material::Facade`]).
const FACADE_STYLES: u8 = 4;
/// Height of the pavements' top surface (y down).
const PAVE_TOP: f32 = GROUND_Y - CURB;
/// How far the grid reaches past both ends of the street (past the far wall's back).
const GRID_MARGIN: f32 = 10.0;

/// The numbers [`World::generate_with`] draws a street from, grouped by the step that uses them.
///
/// Ranges are sampled uniformly, `*_p` fields are probabilities, lengths are metres (heights up
/// from the road or pavement), speeds are metres per frame and colours are linear RGB in `0..1`.
/// Distances "from the kerb" point away from the road unless said otherwise. [`Default`] holds the
/// values every synthetic dataset has been generated with.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldParams {
    // Layout.
    /// Road half-width (centre line to kerb).
    pub road_half: Range<f32>,
    /// Width of the parking lane along each kerb; the camera lane is centred in the rest of the
    /// half road.
    pub parking_lane: f32,
    /// Street built behind the first camera position.
    pub before: f32,
    /// Least street after the last camera position, before the far wall.
    pub after_min: f32,
    /// Street after `after_min`, drawn once.
    pub after_extra: Range<f32>,
    /// Pavement width (kerb to facade line), drawn per side.
    pub pavement: Range<f32>,

    // Facades: a row of buildings, some slots being alleys.
    /// Length of one building slot along the street.
    pub building_length: Range<f32>,
    /// Chance that a slot is an alley with a building further back.
    pub alley_p: f32,
    /// Alley width along the street.
    pub alley_width: Range<f32>,
    /// Distance of the building behind an alley from the facade line.
    pub alley_back: Range<f32>,
    /// Height of the building behind an alley.
    pub alley_height: Range<f32>,
    /// Depth (across the street) of the building behind an alley.
    pub alley_depth: f32,
    /// How far the building behind an alley reaches past the alley at both ends.
    pub alley_overlap: f32,
    /// Colour range of the building behind an alley (each channel).
    pub alley_colour: Range<f32>,
    /// Chance that a building stands right on the facade line.
    pub flush_p: f32,
    /// Setback of the other buildings behind the facade line.
    pub setback: Range<f32>,
    /// Building height.
    pub building_height: Range<f32>,
    /// Building depth (across the street).
    pub building_depth: f32,
    /// Brick colour ranges (red, green, blue) of the brick styles.
    pub brick_colour: [Range<f32>; 3],
    /// Colour range of the plaster and concrete styles (each channel).
    pub plaster_colour: Range<f32>,

    // Picket fences in front of set-back buildings.
    /// Least setback with room for a front fence.
    pub fence_min_setback: f32,
    /// Chance of a front fence where there is room.
    pub fence_p: f32,
    /// Fence height.
    pub fence_height: Range<f32>,
    /// Distance of the fence in front of the facade.
    pub fence_offset: f32,
    /// How far the fence's ends stop short of the building's ends.
    pub fence_inset: f32,
    /// Slat spacing.
    pub picket_pitch: Range<f32>,
    /// Slat width.
    pub picket_slat: Range<f32>,
    /// Fence colour range (each channel).
    pub fence_colour: Range<f32>,

    // Cars, parked and moving.
    /// Car length.
    pub car_length: Range<f32>,
    /// Car width.
    pub car_width: Range<f32>,
    /// Car height (roof).
    pub car_height: Range<f32>,
    /// Paint colour range (each channel).
    pub car_colour: Range<f32>,
    /// Chance that a parking slot holds a car.
    pub parked_p: f32,
    /// Distance of a parked car's centre line from the kerb, towards the road.
    pub parked_from_kerb: f32,
    /// Gap after a parked car.
    pub parked_gap: Range<f32>,
    /// Length of an empty parking slot.
    pub parking_empty: Range<f32>,
    /// Nearest start of an oncoming car (in the other lane).
    pub oncoming_start: f32,
    /// Shortest drive length the oncoming cars' start range is sized for.
    pub oncoming_min_length: f32,
    /// Farthest start of an oncoming car past the end of the drive.
    pub oncoming_beyond: f32,
    /// Speed of an oncoming car (towards the camera).
    pub oncoming_speed: Range<f32>,
    /// Start of a car ahead in the camera lane.
    pub ahead_start: Range<f32>,
    /// Speed of a car ahead; faster than the fastest camera, so it pulls away and never collides.
    pub ahead_speed: Range<f32>,

    // Street lamps: a pole with an arm over the road.
    /// Position of the first lamp after the start of the street.
    pub lamp_first: Range<f32>,
    /// Spacing of the lamps.
    pub lamp_spacing: Range<f32>,
    /// Distance of the poles from the kerb.
    pub lamp_from_kerb: f32,
    /// Pole radius.
    pub lamp_radius: Range<f32>,
    /// Pole height.
    pub lamp_height: Range<f32>,
    /// Length of the arm over the road.
    pub lamp_arm: Range<f32>,
    /// Thickness of the arm (square section).
    pub lamp_arm_thickness: f32,
    /// Pole and arm colour.
    pub lamp_colour: [f32; 3],

    // Trees.
    /// Least pavement width with trees.
    pub tree_min_pavement: f32,
    /// Position of the first tree slot after the start of the street.
    pub tree_first: Range<f32>,
    /// Spacing of the tree slots.
    pub tree_spacing: Range<f32>,
    /// Chance that a slot holds a tree.
    pub tree_p: f32,
    /// Distance of the trunks from the kerb.
    pub tree_from_kerb: f32,
    /// Trunk radius.
    pub trunk_radius: Range<f32>,
    /// Trunk height.
    pub trunk_height: Range<f32>,
    /// Canopy (sphere) radius.
    pub canopy_radius: Range<f32>,
    /// Height of the canopy's centre above the trunk's top, in canopy radii.
    pub canopy_rise: f32,

    // Railings along the kerb.
    /// Length of one railing slot.
    pub railing_length: Range<f32>,
    /// Chance that a slot holds a railing.
    pub railing_p: f32,
    /// Gap after a slot.
    pub railing_gap: Range<f32>,
    /// Distance of the railings from the kerb.
    pub railing_from_kerb: f32,
    /// Railing height.
    pub railing_height: f32,
    /// Post spacing.
    pub railing_pitch: Range<f32>,
    /// Post width.
    pub railing_post: f32,
    /// Railing colour range (each channel).
    pub railing_colour: Range<f32>,

    // The far wall closing the street.
    /// Wall height.
    pub wall_height: Range<f32>,
    /// Wall depth along the street.
    pub wall_depth: f32,
    /// Wall colour range (each channel).
    pub wall_colour: Range<f32>,
}

impl Default for WorldParams {
    fn default() -> Self {
        Self {
            road_half: 5.8..6.8,
            parking_lane: 2.0,
            before: 40.0,
            after_min: 90.0,
            after_extra: 0.0..60.0,
            pavement: 2.5..4.0,

            building_length: 8.0..25.0,
            alley_p: 0.15,
            alley_width: 3.0..8.0,
            alley_back: 12.0..20.0,
            alley_height: 8.0..25.0,
            alley_depth: 10.0,
            alley_overlap: 5.0,
            alley_colour: 0.35..0.8,
            flush_p: 0.3,
            setback: 0.0..2.0,
            building_height: 5.0..20.0,
            building_depth: 12.0,
            brick_colour: [0.45..0.7, 0.2..0.35, 0.12..0.25],
            plaster_colour: 0.45..0.85,

            fence_min_setback: 0.7,
            fence_p: 0.4,
            fence_height: 1.0..1.3,
            fence_offset: 0.5,
            fence_inset: 0.5,
            picket_pitch: 0.14..0.25,
            picket_slat: 0.05..0.09,
            fence_colour: 0.4..0.85,

            car_length: 3.8..4.6,
            car_width: 1.7..1.9,
            car_height: 1.4..1.6,
            car_colour: 0.05..0.9,
            parked_p: 0.55,
            parked_from_kerb: 1.1,
            parked_gap: 0.8..6.0,
            parking_empty: 5.0..10.0,
            oncoming_start: 30.0,
            oncoming_min_length: 31.0,
            oncoming_beyond: 100.0,
            oncoming_speed: 0.8..1.6,
            ahead_start: 12.0..25.0,
            ahead_speed: 1.7..2.1,

            lamp_first: 0.0..10.0,
            lamp_spacing: 12.0..25.0,
            lamp_from_kerb: 0.45,
            lamp_radius: 0.06..0.11,
            lamp_height: 5.0..8.0,
            lamp_arm: 1.2..2.0,
            lamp_arm_thickness: 0.1,
            lamp_colour: [0.35, 0.37, 0.4],

            tree_min_pavement: 2.8,
            tree_first: 0.0..8.0,
            tree_spacing: 7.0..16.0,
            tree_p: 0.6,
            tree_from_kerb: 1.6,
            trunk_radius: 0.12..0.25,
            trunk_height: 2.5..3.5,
            canopy_radius: 1.3..2.2,
            canopy_rise: 0.5,

            railing_length: 6.0..15.0,
            railing_p: 0.25,
            railing_gap: 5.0..20.0,
            railing_from_kerb: 0.25,
            railing_height: 1.0,
            railing_pitch: 1.2..2.0,
            railing_post: 0.05,
            railing_colour: 0.1..0.5,

            wall_height: 15.0..30.0,
            wall_depth: 5.0,
            wall_colour: 0.5..0.8,
        }
    }
}

/// Axis-aligned box from `[x0, x1] × [y0, y1] × [z0, z1]`.
fn aabb_shape(x: (f32, f32), y: (f32, f32), z: (f32, f32)) -> Shape {
    Shape::Aabb {
        min: [x.0, y.0, z.0],
        max: [x.1, y.1, z.1],
    }
}

/// What the generation steps share. Every step draws from the one random stream in turn, so the
/// steps' order and each step's order of draws are part of what a seed means.
struct Street<'a> {
    p: &'a WorldParams,
    rng: ChaCha8Rng,
    road_half: f32,
    z_start: f32,
    z_end: f32,
    objects: Vec<Object>,
}

impl Street<'_> {
    fn draw(&mut self, range: &Range<f32>) -> f32 {
        self.rng.random_range(range.clone())
    }

    fn chance(&mut self, p: f32) -> bool {
        self.rng.random::<f32>() < p
    }

    fn colour(&mut self, range: &Range<f32>) -> [f32; 3] {
        [self.draw(range), self.draw(range), self.draw(range)]
    }

    fn push(&mut self, shape: Shape, material: Material) {
        self.objects.push(Object { shape, material });
    }

    /// One side of the street (`side` is -1 left, +1 right): its pavement width, then each step.
    fn side(&mut self, side: f32) {
        let pave_w = self.draw(&self.p.pavement);
        self.facades(side, self.road_half + pave_w);
        self.parked_cars(side);
        self.lamps(side);
        if pave_w > self.p.tree_min_pavement {
            self.trees(side);
        }
        self.railings(side);
    }

    /// The row of buildings whose facade line is at `|x| = face`, with alleys.
    fn facades(&mut self, side: f32, face: f32) {
        let mut z = self.z_start;
        while z < self.z_end {
            // Drawn before the alley decision although an alley ignores it: keeps the seeds' worlds.
            let len = self.draw(&self.p.building_length);
            z += if self.chance(self.p.alley_p) {
                self.alley(side, face, z)
            } else {
                self.building(side, face, z, len);
                len
            };
        }
    }

    /// An alley starting at `z` that shows a building further back; returns its width.
    fn alley(&mut self, side: f32, face: f32, z: f32) -> f32 {
        let p = self.p;
        let gap = self.draw(&p.alley_width);
        let back = face + self.draw(&p.alley_back);
        let h = self.draw(&p.alley_height);
        let x = if side > 0.0 {
            (back, back + p.alley_depth)
        } else {
            (-back - p.alley_depth, -back)
        };
        let material = Material::Facade {
            style: self.rng.random_range(0..FACADE_STYLES),
            base: self.colour(&p.alley_colour),
            seed: self.rng.random(),
        };
        let z = (z - p.alley_overlap, z + gap + p.alley_overlap);
        self.push(aabb_shape(x, (PAVE_TOP - h, PAVE_TOP), z), material);
        gap
    }

    /// A building over `z..z + len`, maybe set back and fenced.
    fn building(&mut self, side: f32, face: f32, z: f32, len: f32) {
        let p = self.p;
        let setback = if self.chance(p.flush_p) {
            0.0
        } else {
            self.draw(&p.setback)
        };
        let h = self.draw(&p.building_height);
        let fx = face + setback;
        let x = if side > 0.0 {
            (fx, fx + p.building_depth)
        } else {
            (-fx - p.building_depth, -fx)
        };
        let style = self.rng.random_range(0..FACADE_STYLES);
        let base = match style {
            0 | 2 => {
                let [r, g, b] = &p.brick_colour;
                [self.draw(r), self.draw(g), self.draw(b)]
            }
            _ => self.colour(&p.plaster_colour),
        };
        let material = Material::Facade {
            style,
            base,
            seed: self.rng.random(),
        };
        self.push(
            aabb_shape(x, (PAVE_TOP - h, PAVE_TOP), (z, z + len)),
            material,
        );
        if setback > p.fence_min_setback && self.chance(p.fence_p) {
            self.front_fence(side, fx, z, len);
        }
    }

    /// A picket fence in front of the building at `|x| = fx` over `z..z + len`.
    fn front_fence(&mut self, side: f32, fx: f32, z: f32, len: f32) {
        let p = self.p;
        let fh = self.draw(&p.fence_height);
        let pitch = self.draw(&p.picket_pitch);
        let slat = self.draw(&p.picket_slat);
        let colour = self.colour(&p.fence_colour);
        let shape = Shape::Plane {
            x: side * (fx - p.fence_offset),
            y0: PAVE_TOP - fh,
            y1: PAVE_TOP,
            z0: z + p.fence_inset,
            z1: z + len - p.fence_inset,
            cutout: Cutout::Picket { pitch, slat },
        };
        self.push(shape, Material::Wood(colour));
    }

    /// Parked cars in the parking lane, with empty slots.
    fn parked_cars(&mut self, side: f32) {
        let p = self.p;
        let mut z = self.z_start;
        while z < self.z_end {
            let len = self.draw(&p.car_length);
            if self.chance(p.parked_p) {
                let w = self.draw(&p.car_width);
                let h = self.draw(&p.car_height);
                let colour = self.colour(&p.car_colour);
                let x = side * (self.road_half - p.parked_from_kerb);
                self.objects
                    .extend(car_parts(x, z + len / 2.0, len, w, h, colour));
                z += len + self.draw(&p.parked_gap);
            } else {
                z += self.draw(&p.parking_empty);
            }
        }
    }

    /// Street lamps: thin poles on the pavement with an arm over the road.
    fn lamps(&mut self, side: f32) {
        let p = self.p;
        let mut z = self.z_start + self.draw(&p.lamp_first);
        while z < self.z_end {
            let r = self.draw(&p.lamp_radius);
            let h = self.draw(&p.lamp_height);
            let px = side * (self.road_half + p.lamp_from_kerb);
            let pole = Shape::Cylinder {
                cx: px,
                cz: z,
                r,
                y0: PAVE_TOP - h,
                y1: PAVE_TOP,
            };
            self.push(pole, Material::Metal(p.lamp_colour));
            let arm = self.draw(&p.lamp_arm);
            let x = if side > 0.0 {
                (px - arm, px)
            } else {
                (px, px + arm)
            };
            let t = p.lamp_arm_thickness;
            let arm = aabb_shape(
                x,
                (PAVE_TOP - h, PAVE_TOP - h + t),
                (z - t / 2.0, z + t / 2.0),
            );
            self.push(arm, Material::Metal(p.lamp_colour));
            z += self.draw(&p.lamp_spacing);
        }
    }

    /// Trees on the pavement: a trunk under a round canopy.
    fn trees(&mut self, side: f32) {
        let p = self.p;
        let mut z = self.z_start + self.draw(&p.tree_first);
        while z < self.z_end {
            if self.chance(p.tree_p) {
                let r = self.draw(&p.trunk_radius);
                let h = self.draw(&p.trunk_height);
                let tx = side * (self.road_half + p.tree_from_kerb);
                let trunk = Shape::Cylinder {
                    cx: tx,
                    cz: z,
                    r,
                    y0: PAVE_TOP - h,
                    y1: PAVE_TOP,
                };
                self.push(trunk, Material::Bark);
                let cr = self.draw(&p.canopy_radius);
                let canopy = Shape::Sphere {
                    c: [tx, PAVE_TOP - h - p.canopy_rise * cr, z],
                    r: cr,
                };
                let foliage = Material::Foliage(self.rng.random());
                self.push(canopy, foliage);
            }
            z += self.draw(&p.tree_spacing);
        }
    }

    /// Railings along the kerb, in slots with gaps.
    fn railings(&mut self, side: f32) {
        let p = self.p;
        let mut z = self.z_start;
        while z < self.z_end {
            let len = self.draw(&p.railing_length);
            if self.chance(p.railing_p) {
                let pitch = self.draw(&p.railing_pitch);
                let colour = self.colour(&p.railing_colour);
                let shape = Shape::Plane {
                    x: side * (self.road_half + p.railing_from_kerb),
                    y0: PAVE_TOP - p.railing_height,
                    y1: PAVE_TOP,
                    z0: z,
                    z1: z + len,
                    cutout: Cutout::Railing {
                        pitch,
                        post: p.railing_post,
                    },
                };
                self.push(shape, Material::Metal(colour));
            }
            z += len + self.draw(&p.railing_gap);
        }
    }

    /// The wall across the whole grid that closes the street at `z_end`.
    fn far_wall(&mut self) {
        let p = self.p;
        let h = self.draw(&p.wall_height);
        let material = Material::Facade {
            style: 1,
            base: self.colour(&p.wall_colour),
            seed: self.rng.random(),
        };
        let z = (self.z_end, self.z_end + p.wall_depth);
        self.push(
            aabb_shape((-X_EXTENT, X_EXTENT), (PAVE_TOP - h, PAVE_TOP), z),
            material,
        );
    }

    /// A car oncoming in the other lane or driving ahead in the camera lane (centred at
    /// `x = lane_x`) of a drive `length` metres long.
    fn moving_car(&mut self, oncoming: bool, lane_x: f32, length: f32) -> MovingCar {
        let p = self.p;
        let (x, z0, velocity) = if oncoming {
            let far = length.max(p.oncoming_min_length) + p.oncoming_beyond;
            let z0 = self.draw(&(p.oncoming_start..far));
            (-lane_x, z0, -self.draw(&p.oncoming_speed))
        } else {
            let z0 = self.draw(&p.ahead_start);
            (lane_x, z0, self.draw(&p.ahead_speed))
        };
        let len = self.draw(&p.car_length);
        let w = self.draw(&p.car_width);
        let h = self.draw(&p.car_height);
        let colour = self.colour(&p.car_colour);
        let parts = car_parts(x, z0, len, w, h, colour);
        let mut lo = [f32::MAX; 3];
        let mut hi = [f32::MIN; 3];
        for part in &parts {
            let (a, b) = bounds_of(&part.shape);
            for k in 0..3 {
                lo[k] = lo[k].min(a[k]);
                hi[k] = hi[k].max(b[k]);
            }
        }
        MovingCar {
            parts,
            bounds: (lo, hi),
            velocity,
        }
    }
}

impl World {
    /// Generates a street for a drive of `length` metres whose moving cars start around it, from
    /// [`WorldParams::default`].
    pub fn generate(seed: u64, length: f32, moving_cars: usize) -> Self {
        Self::generate_with(&WorldParams::default(), seed, length, moving_cars)
    }

    /// Generates a street from `params`: per side (left, then right) the facades, parked cars,
    /// lamps, trees and railings, then the far wall and the moving cars.
    ///
    /// # Panics
    ///
    /// If a range of `params` is empty. Spacings and lengths must be positive, or the street
    /// never ends.
    pub fn generate_with(params: &WorldParams, seed: u64, length: f32, moving_cars: usize) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let road_half = rng.random_range(params.road_half.clone());
        let z_start = -params.before;
        let z_end = length + params.after_min + rng.random_range(params.after_extra.clone());
        let mut street = Street {
            p: params,
            rng,
            road_half,
            z_start,
            z_end,
            objects: Vec::new(),
        };
        for side in [-1.0, 1.0] {
            street.side(side);
        }
        street.far_wall();
        let lane_x = (road_half - params.parking_lane) / 2.0;
        let cars = (0..moving_cars)
            .map(|i| street.moving_car(i.is_multiple_of(2), lane_x, length))
            .collect();
        let mut w = World {
            road_half,
            lane_x,
            objects: street.objects,
            cars,
            grid_z0: z_start - GRID_MARGIN,
            nx: 0,
            nz: 0,
            cell_start: vec![],
            cell_items: vec![],
        };
        w.build_grid(z_end + GRID_MARGIN);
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
    let (t, n, p) = match *shape {
        Shape::Aabb { min, max } => {
            let (t, axis, sign) = aabb(o, d, min, max, limit)?;
            let mut n = [0.0; 3];
            n[axis] = sign;
            (t, n, point_at(o, d, t))
        }
        Shape::Cylinder { cx, cz, r, y0, y1 } => cylinder(o, d, limit, (cx, cz, r), (y0, y1))?,
        Shape::Sphere { c, r } => sphere(o, d, limit, c, r)?,
        Shape::Plane {
            x,
            y0,
            y1,
            z0,
            z1,
            cutout,
        } => plane(o, d, limit, x, (y0, y1, z0, z1), cutout)?,
    };
    Some(Hit {
        t,
        n,
        // The shape's own material is filled in by the caller.
        material: Material::Tyre,
        p,
        dynamic: false,
    })
}

/// Where the ray `o + t·d` is at `t`.
fn point_at(o: [f32; 3], d: [f32; 3], t: f32) -> [f32; 3] {
    [o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]]
}

/// The nearer root `t` of `a·t² + 2b·t + c = 0`, unless it is complex, before [`T_MIN`] or at
/// or past `limit`.
fn nearer_root(a: f32, b: f32, c: f32, limit: f32) -> Option<f32> {
    let disc = b * b - a * c;
    if disc < 0.0 {
        return None;
    }
    let t = (-b - disc.sqrt()) / a;
    if t < T_MIN || t >= limit {
        return None;
    }
    Some(t)
}

/// (t, normal, point) where the ray enters a vertical cylinder of radius `r` around `(cx, cz)`
/// between heights `y0` and `y1`, before `limit`.
fn cylinder(
    o: [f32; 3],
    d: [f32; 3],
    limit: f32,
    (cx, cz, r): (f32, f32, f32),
    (y0, y1): (f32, f32),
) -> Option<(f32, [f32; 3], [f32; 3])> {
    let (ox, oz) = (o[0] - cx, o[2] - cz);
    let a = d[0] * d[0] + d[2] * d[2];
    if a < 1e-12 {
        return None;
    }
    let b = ox * d[0] + oz * d[2];
    let c = ox * ox + oz * oz - r * r;
    let t = nearer_root(a, b, c, limit)?;
    let p = point_at(o, d, t);
    if p[1] < y0 || p[1] > y1 {
        return None;
    }
    Some((t, [(p[0] - cx) / r, 0.0, (p[2] - cz) / r], p))
}

/// (t, normal, point) where the ray enters the sphere of centre `c` and radius `r`.
fn sphere(
    o: [f32; 3],
    d: [f32; 3],
    limit: f32,
    c: [f32; 3],
    r: f32,
) -> Option<(f32, [f32; 3], [f32; 3])> {
    let oc = [o[0] - c[0], o[1] - c[1], o[2] - c[2]];
    let a = dot(d, d);
    let b = dot(oc, d);
    let t = nearer_root(a, b, dot(oc, oc) - r * r, limit)?;
    let p = point_at(o, d, t);
    Some((
        t,
        [(p[0] - c[0]) / r, (p[1] - c[1]) / r, (p[2] - c[2]) / r],
        p,
    ))
}

/// (t, normal, point) where the ray meets the solid part of a fence or railing in the plane
/// `x`, spanning `y0..y1` and `z0..z1`.
fn plane(
    o: [f32; 3],
    d: [f32; 3],
    limit: f32,
    x: f32,
    (y0, y1, z0, z1): (f32, f32, f32, f32),
    cutout: Cutout,
) -> Option<(f32, [f32; 3], [f32; 3])> {
    if d[0].abs() < 1e-12 {
        return None;
    }
    let t = (x - o[0]) / d[0];
    if t < T_MIN || t >= limit {
        return None;
    }
    let p = point_at(o, d, t);
    if p[1] < y0 || p[1] > y1 || p[2] < z0 || p[2] > z1 {
        return None;
    }
    // Along the fence from its start, and down from its top.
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
    solid.then_some((t, [-d[0].signum(), 0.0, 0.0], p))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// FNV-1a over the bits of every number that defines a world (shapes, materials, moving cars
    /// and the grid), so equal digests mean bit-identical worlds.
    fn digest(w: &World) -> u64 {
        struct Fnv(u64);
        impl Fnv {
            fn u(&mut self, x: u32) {
                for b in x.to_le_bytes() {
                    self.0 = (self.0 ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
                }
            }
            fn f(&mut self, xs: &[f32]) {
                xs.iter().for_each(|x| self.u(x.to_bits()));
            }
        }
        let mut h = Fnv(0xcbf2_9ce4_8422_2325);
        let object = |h: &mut Fnv, o: &Object| {
            match o.shape {
                Shape::Aabb { min, max } => {
                    h.u(0);
                    h.f(&min);
                    h.f(&max);
                }
                Shape::Cylinder { cx, cz, r, y0, y1 } => {
                    h.u(1);
                    h.f(&[cx, cz, r, y0, y1]);
                }
                Shape::Sphere { c, r } => {
                    h.u(2);
                    h.f(&c);
                    h.f(&[r]);
                }
                Shape::Plane {
                    x,
                    y0,
                    y1,
                    z0,
                    z1,
                    cutout,
                } => {
                    h.u(3);
                    h.f(&[x, y0, y1, z0, z1]);
                    match cutout {
                        Cutout::Picket { pitch, slat } => h.f(&[0.0, pitch, slat]),
                        Cutout::Railing { pitch, post } => h.f(&[1.0, pitch, post]),
                    }
                }
            }
            match o.material {
                Material::Asphalt => h.u(10),
                Material::Pavement => h.u(11),
                Material::Kerb => h.u(12),
                Material::Facade { style, base, seed } => {
                    h.u(13);
                    h.u(u32::from(style));
                    h.f(&base);
                    h.u(seed);
                }
                Material::CarBody(c) => {
                    h.u(14);
                    h.f(&c);
                }
                Material::Glass => h.u(15),
                Material::Tyre => h.u(16),
                Material::Metal(c) => {
                    h.u(17);
                    h.f(&c);
                }
                Material::Bark => h.u(18),
                Material::Foliage(s) => {
                    h.u(19);
                    h.u(s);
                }
                Material::Wood(c) => {
                    h.u(20);
                    h.f(&c);
                }
            }
        };
        h.f(&[w.road_half, w.lane_x, w.grid_z0]);
        w.objects.iter().for_each(|o| object(&mut h, o));
        for car in &w.cars {
            h.f(&car.bounds.0);
            h.f(&car.bounds.1);
            h.f(&[car.velocity]);
            car.parts.iter().for_each(|o| object(&mut h, o));
        }
        for n in [w.nx, w.nz, w.objects.len(), w.cars.len()] {
            h.u(n as u32);
        }
        w.cell_start
            .iter()
            .chain(&w.cell_items)
            .for_each(|&i| h.u(i));
        h.0
    }

    #[test]
    fn default_params_draw_the_same_worlds() {
        // (seed, length, moving cars, objects, digest), the digests taken from the pre-refactor
        // `generate` (one function of inline ranges): a change here changes every dataset.
        let cases = [
            (1, 0.0, 0, 196, 0x5f17_48a4_f50a_c5ea),
            (7, 60.0, 2, 294, 0xb586_4815_85c9_1f97),
            (0x5752_4c44, 120.0, 2, 456, 0xdaa7_5287_6a70_9369),
            (42, 333.3, 5, 653, 0x88da_d10f_31bb_3148),
            (u64::MAX, 900.0, 5, 1645, 0xf2a5_e156_bceb_3609),
        ];
        for (seed, length, cars, objects, want) in cases {
            let w = World::generate(seed, length, cars);
            assert_eq!(
                (w.objects.len(), digest(&w)),
                (objects, want),
                "seed {seed}"
            );
            let with = World::generate_with(&WorldParams::default(), seed, length, cars);
            assert_eq!(digest(&with), want, "seed {seed}");
        }
        // The digest sees a change as small as one lamp arm's thickness.
        let params = WorldParams {
            lamp_arm_thickness: 0.11,
            ..WorldParams::default()
        };
        assert_ne!(
            digest(&World::generate_with(&params, 7, 60.0, 2)),
            cases[1].4
        );
    }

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
