//! Articulated people: a body of boxes, cylinders and spheres (pelvis, torso, neck, head, upper
//! and lower arms, hands, thighs, shins, feet) posed by a walking gait (legs and arms swinging
//! with the distance walked, stride amplitude following the speed) or by a sitting pose with
//! small gestures, and moved by behaviours: walk along waypoints with smooth acceleration,
//! stop, turn in place and restart, looping; or sit on a seat.
//!
//! Person frame: x forward, y left, z up, origin on the floor under the pelvis.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::Result;
use crate::render::{Mapping, Material, MaterialLibrary};
use crate::shapes::{segment_pose, Primitive, Shape, V3};
use crate::texture::{Pattern, TextureBuilder};
use crate::wardrobe::BodyMaterials;

/// One step of a walking script.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Turn {
        at: [f64; 2],
        from_yaw: f64,
        to_yaw: f64,
        duration: f64,
    },
    Walk {
        from: [f64; 2],
        to: [f64; 2],
        yaw: f64,
        length: f64,
        duration: f64,
        cruise: f64,
        accel: f64,
    },
    Pause {
        at: [f64; 2],
        yaw: f64,
        duration: f64,
    },
}

impl Phase {
    fn duration(&self) -> f64 {
        match *self {
            Phase::Turn { duration, .. }
            | Phase::Walk { duration, .. }
            | Phase::Pause { duration, .. } => duration,
        }
    }
}

/// What a person does.
#[derive(Debug, Clone, PartialEq)]
pub enum Behaviour {
    /// Walks the closed polyline of `waypoints` at `speed` (m/s), pausing `pauses[i]` seconds
    /// at waypoint `i` and turning in place toward the next one.
    Walk {
        /// Floor positions (scene x, y).
        waypoints: Vec<[f64; 2]>,
        /// Cruise speed (m/s).
        speed: f64,
        /// Pause at each waypoint (s).
        pauses: Vec<f64>,
        /// Time offset into the loop at t = 0 (s).
        start_offset: f64,
    },
    /// Sits on a seat, talking and gesturing.
    Sit {
        /// Seat centre on the floor plane.
        seat: [f64; 2],
        /// Seat height (m).
        seat_height: f64,
        /// Heading the sitter faces (radians, scene frame, 0 = +x).
        yaw: f64,
    },
}

/// The state of a walker at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WalkState {
    /// Floor position.
    pub position: [f64; 2],
    /// Heading (radians, 0 = +x).
    pub yaw: f64,
    /// Distance-driven gait phase (radians).
    pub gait_phase: f64,
    /// Stride amplitude in [0, 1].
    pub amplitude: f64,
}

/// A person: body proportions, materials and behaviour.
#[derive(Debug, Clone)]
pub struct Person {
    /// Instance id (also the render label).
    pub instance_id: u32,
    /// Body height (m).
    pub height: f64,
    behaviour: Behaviour,
    phases: Vec<Phase>,
    phase_gait_start: Vec<f64>,
    loop_duration: f64,
    materials: BodyMaterials,
    gesture: [f64; 6],
}

const STRIDE: f64 = 1.4;
const TURN_RATE: f64 = 2.0;

impl Person {
    /// A person with procedural clothes and proportions drawn from `seed`; textures go into
    /// `library`.
    pub fn new(
        instance_id: u32,
        behaviour: Behaviour,
        seed: u64,
        library: &mut MaterialLibrary,
    ) -> Result<Self> {
        Self::dressed(instance_id, behaviour, seed, library, None)
    }

    /// [`new`](Self::new) wearing `outfit` (photo textures, see [`crate::wardrobe`]) when given.
    pub fn dressed(
        instance_id: u32,
        behaviour: Behaviour,
        seed: u64,
        library: &mut MaterialLibrary,
        outfit: Option<BodyMaterials>,
    ) -> Result<Self> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x9e09_1e00 ^ u64::from(instance_id) << 20);
        let mut texture = |pattern: Pattern,
                           base: [f32; 3],
                           mapping: Mapping,
                           rng: &mut ChaCha8Rng|
         -> Result<u16> {
            let t = TextureBuilder::new(256, rng.random()).build(pattern, base)?;
            let t = library.add_texture(t);
            Ok(library.add_material(Material {
                texture: t,
                mapping,
                tint: [1.0; 3],
            }))
        };
        let shirt_palette = [
            [0.8, 0.2, 0.15],
            [0.15, 0.35, 0.75],
            [0.9, 0.8, 0.3],
            [0.2, 0.6, 0.3],
            [0.85, 0.85, 0.85],
            [0.5, 0.2, 0.6],
        ];
        let shirt_colour = shirt_palette[rng.random_range(0..shirt_palette.len())];
        let trouser_palette = [
            [0.15, 0.18, 0.3],
            [0.3, 0.25, 0.2],
            [0.1, 0.1, 0.1],
            [0.4, 0.4, 0.45],
        ];
        let trouser_colour = trouser_palette[rng.random_range(0..trouser_palette.len())];
        let skin_palette = [[0.92, 0.75, 0.62], [0.75, 0.55, 0.4], [0.5, 0.35, 0.25]];
        let skin_colour = skin_palette[rng.random_range(0..skin_palette.len())];
        let materials = match outfit {
            Some(outfit) => {
                // The same draws as the five procedural textures: proportions and gestures do
                // not depend on what the person wears.
                for _ in 0..5 {
                    let _: u64 = rng.random();
                }
                outfit
            }
            None => {
                let shirt = texture(
                    Pattern::Clothing,
                    shirt_colour,
                    Mapping::Tiled { metres: 0.45 },
                    &mut rng,
                )?;
                let trousers = texture(
                    Pattern::Fabric,
                    trouser_colour,
                    Mapping::Tiled { metres: 0.35 },
                    &mut rng,
                )?;
                let skin = texture(
                    Pattern::Plaster,
                    skin_colour,
                    Mapping::Tiled { metres: 0.3 },
                    &mut rng,
                )?;
                let head = texture(Pattern::Head, skin_colour, Mapping::Stretched, &mut rng)?;
                let shoes = texture(
                    Pattern::Metal,
                    [0.15, 0.12, 0.1],
                    Mapping::Tiled { metres: 0.2 },
                    &mut rng,
                )?;
                BodyMaterials {
                    torso: [shirt; 6],
                    pelvis: [trousers; 6],
                    upper_arm: shirt,
                    forearm: skin,
                    hand: skin,
                    neck: skin,
                    head,
                    thigh: trousers,
                    shin: trousers,
                    shoes,
                }
            }
        };
        let height = rng.random_range(1.62..1.9);
        let gesture = [
            rng.random_range(0.9..1.6),
            rng.random_range(1.3..2.2),
            rng.random_range(0.0..TAU),
            rng.random_range(0.0..TAU),
            rng.random_range(0.3..0.6),
            rng.random_range(0.0..TAU),
        ];
        let mut person = Self {
            instance_id,
            height,
            behaviour: behaviour.clone(),
            phases: Vec::new(),
            phase_gait_start: Vec::new(),
            loop_duration: 0.0,
            materials,
            gesture,
        };
        if let Behaviour::Walk {
            waypoints,
            speed,
            pauses,
            ..
        } = &behaviour
        {
            person.plan_walk(waypoints, *speed, pauses);
        }
        Ok(person)
    }

    /// The behaviour.
    pub fn behaviour(&self) -> &Behaviour {
        &self.behaviour
    }

    fn plan_walk(&mut self, waypoints: &[[f64; 2]], speed: f64, pauses: &[f64]) {
        let n = waypoints.len();
        if n < 2 || speed <= 0.0 {
            if let Some(&at) = waypoints.first() {
                self.phases.push(Phase::Pause {
                    at,
                    yaw: 0.0,
                    duration: 1.0,
                });
                self.phase_gait_start.push(0.0);
                self.loop_duration = 1.0;
            }
            return;
        }
        let heading = |a: [f64; 2], b: [f64; 2]| (b[1] - a[1]).atan2(b[0] - a[0]);
        let accel = 1.2;
        let mut yaw = heading(waypoints[n - 1], waypoints[0]);
        let mut gait = 0.0;
        for i in 0..n {
            let from = waypoints[i];
            let to = waypoints[(i + 1) % n];
            let target = heading(from, to);
            let delta = wrap_angle(target - yaw);
            if delta.abs() > 1e-3 {
                let duration = delta.abs() / TURN_RATE + 0.3;
                self.phases.push(Phase::Turn {
                    at: from,
                    from_yaw: yaw,
                    to_yaw: yaw + delta,
                    duration,
                });
                self.phase_gait_start.push(gait);
                gait += delta.abs() * 0.35 / STRIDE * TAU;
            }
            yaw = target;
            let length = ((to[0] - from[0]).powi(2) + (to[1] - from[1]).powi(2)).sqrt();
            // Trapezoidal speed profile (triangular when too short to reach cruise speed).
            let cruise = speed.min((length * accel).sqrt());
            let duration = length / cruise + cruise / accel;
            self.phases.push(Phase::Walk {
                from,
                to,
                yaw,
                length,
                duration,
                cruise,
                accel,
            });
            self.phase_gait_start.push(gait);
            gait += length / STRIDE * TAU;
            let pause = pauses.get((i + 1) % n).copied().unwrap_or(0.0);
            if pause > 0.0 {
                self.phases.push(Phase::Pause {
                    at: to,
                    yaw,
                    duration: pause,
                });
                self.phase_gait_start.push(gait);
            }
        }
        self.loop_duration = self.phases.iter().map(Phase::duration).sum();
    }

    /// Where a walker is at time `t` (s). Sitters report their seat.
    pub fn walk_state(&self, t: f64) -> WalkState {
        let (offset, seat) = match &self.behaviour {
            Behaviour::Walk { start_offset, .. } => (*start_offset, None),
            Behaviour::Sit { seat, yaw, .. } => (0.0, Some((*seat, *yaw))),
        };
        if let Some((position, yaw)) = seat {
            return WalkState {
                position,
                yaw,
                gait_phase: 0.0,
                amplitude: 0.0,
            };
        }
        if self.loop_duration <= 0.0 {
            return WalkState {
                position: [0.0, 0.0],
                yaw: 0.0,
                gait_phase: 0.0,
                amplitude: 0.0,
            };
        }
        let cycles = ((t + offset) / self.loop_duration).floor();
        let mut local = (t + offset) - cycles * self.loop_duration;
        let gait_per_loop = self
            .phase_gait_start
            .first()
            .map_or(0.0, |_| self.total_gait());
        let gait_base = cycles * gait_per_loop;
        for (phase, &gait_start) in self.phases.iter().zip(&self.phase_gait_start) {
            let d = phase.duration();
            if local <= d {
                return match *phase {
                    Phase::Pause { at, yaw, .. } => WalkState {
                        position: at,
                        yaw,
                        gait_phase: gait_base + gait_start,
                        amplitude: 0.0,
                    },
                    Phase::Turn {
                        at,
                        from_yaw,
                        to_yaw,
                        duration,
                    } => {
                        let s = smoothstep(local / duration);
                        let turned = (to_yaw - from_yaw).abs() * s;
                        WalkState {
                            position: at,
                            yaw: from_yaw + (to_yaw - from_yaw) * s,
                            gait_phase: gait_base + gait_start + turned * 0.35 / STRIDE * TAU,
                            amplitude: 0.35 * (PI * local / duration).sin(),
                        }
                    }
                    Phase::Walk {
                        from,
                        to,
                        yaw,
                        length,
                        duration,
                        cruise,
                        accel,
                    } => {
                        let t_acc = cruise / accel;
                        let (s, v) = if local < t_acc {
                            (0.5 * accel * local * local, accel * local)
                        } else if local > duration - t_acc {
                            let r = duration - local;
                            (length - 0.5 * accel * r * r, accel * r)
                        } else {
                            (
                                0.5 * accel * t_acc * t_acc + cruise * (local - t_acc),
                                cruise,
                            )
                        };
                        let f = if length > 0.0 {
                            (s / length).clamp(0.0, 1.0)
                        } else {
                            1.0
                        };
                        WalkState {
                            position: [
                                from[0] + (to[0] - from[0]) * f,
                                from[1] + (to[1] - from[1]) * f,
                            ],
                            yaw,
                            gait_phase: gait_base + gait_start + s / STRIDE * TAU,
                            amplitude: (v / 1.1).clamp(0.0, 1.0),
                        }
                    }
                };
            }
            local -= d;
        }
        let last = self.walk_state_end();
        WalkState {
            gait_phase: gait_base + last.gait_phase,
            ..last
        }
    }

    fn total_gait(&self) -> f64 {
        let mut gait = 0.0;
        for phase in &self.phases {
            match *phase {
                Phase::Turn {
                    from_yaw, to_yaw, ..
                } => gait += (to_yaw - from_yaw).abs() * 0.35 / STRIDE * TAU,
                Phase::Walk { length, .. } => gait += length / STRIDE * TAU,
                Phase::Pause { .. } => {}
            }
        }
        gait
    }

    fn walk_state_end(&self) -> WalkState {
        match self.phases.last() {
            Some(Phase::Pause { at, yaw, .. }) => WalkState {
                position: *at,
                yaw: *yaw,
                gait_phase: self.total_gait(),
                amplitude: 0.0,
            },
            Some(Phase::Walk { to, yaw, .. }) => WalkState {
                position: *to,
                yaw: *yaw,
                gait_phase: self.total_gait(),
                amplitude: 0.0,
            },
            Some(Phase::Turn { at, to_yaw, .. }) => WalkState {
                position: *at,
                yaw: *to_yaw,
                gait_phase: self.total_gait(),
                amplitude: 0.0,
            },
            None => WalkState {
                position: [0.0, 0.0],
                yaw: 0.0,
                gait_phase: 0.0,
                amplitude: 0.0,
            },
        }
    }

    /// The body's primitives at time `t`, in the scene frame.
    pub fn primitives(&self, t: f64) -> Vec<Primitive> {
        let s = self.height / 1.75;
        let label = u16::try_from(self.instance_id).unwrap_or(u16::MAX);
        let m = self.materials;
        let g = self.gesture;
        let state = self.walk_state(t);
        let sitting = matches!(self.behaviour, Behaviour::Sit { .. });
        let (phi, amp) = (state.gait_phase, state.amplitude);

        // Joint angles (pitch, positive = limb swings forward).
        let (
            hip_l,
            hip_r,
            knee_l,
            knee_r,
            shoulder_l,
            shoulder_r,
            elbow_l,
            elbow_r,
            lean,
            twist,
            head_yaw,
            hip_height,
        );
        let thigh = 0.42 * s;
        let shin = 0.40 * s;
        if let Behaviour::Sit { seat_height, .. } = self.behaviour {
            hip_l = 1.45 + 0.05 * (0.7 * t + g[2]).sin();
            hip_r = 1.40;
            knee_l = 1.45;
            knee_r = 1.35 + 0.1 * (0.5 * t + g[3]).sin();
            shoulder_l = 0.45 + 0.35 * (g[0] * t + g[2]).sin().max(-0.3);
            shoulder_r = 0.35 + 0.25 * (g[1] * t + g[3]).sin();
            elbow_l = 1.1 + 0.35 * (g[1] * 1.3 * t + g[5]).sin();
            elbow_r = 0.9 + 0.4 * (g[0] * 0.8 * t + g[2]).sin();
            lean = 0.12 + 0.06 * (0.6 * t + g[5]).sin();
            twist = 0.12 * (g[4] * t + g[3]).sin();
            head_yaw = 0.45 * (g[4] * 1.2 * t + g[2]).sin();
            hip_height = seat_height + 0.07 * s;
        } else {
            hip_l = amp * 0.42 * phi.sin();
            hip_r = -amp * 0.42 * phi.sin();
            knee_l = amp * (0.08 + 0.55 * (0.5 - 0.5 * (phi - 0.9).cos()).powi(2));
            knee_r = amp * (0.08 + 0.55 * (0.5 + 0.5 * (phi - 0.9).cos()).powi(2));
            shoulder_l = -amp * 0.38 * phi.sin();
            shoulder_r = amp * 0.38 * phi.sin();
            elbow_l = 0.2 + amp * 0.25 * (0.5 - 0.5 * phi.sin());
            elbow_r = 0.2 + amp * 0.25 * (0.5 + 0.5 * phi.sin());
            lean = 0.04 * amp;
            twist = 0.08 * amp * phi.sin();
            head_yaw = if amp < 0.05 {
                0.3 * (0.4 * t + g[2]).sin()
            } else {
                0.0
            };
            // Stance-leg height: the straighter leg carries the pelvis.
            let leg = |hip: f64, knee: f64| thigh * hip.cos() + shin * (hip - knee).cos();
            hip_height = leg(hip_l, knee_l).max(leg(hip_r, knee_r)) + 0.075 * s;
        }

        let scene_from_person = Isometry3::from_parts(
            Translation3::new(state.position[0], state.position[1], 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), state.yaw),
        );
        let pelvis_top = Point3::new(0.0, 0.0, hip_height + 0.09 * s);
        let person_from_upper = Isometry3::from_parts(
            Translation3::from(pelvis_top.coords),
            UnitQuaternion::identity(),
        ) * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), twist)
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), lean)
            * Isometry3::from_parts(
                Translation3::from(-pelvis_top.coords),
                UnitQuaternion::identity(),
            );
        let to_scene = |p: &Isometry3<f64>| scene_from_person * p;
        let mut out = Vec::with_capacity(16);
        let mut push_faces = |shape: Shape, pose: Isometry3<f64>, faces: [u16; 6]| {
            let mut primitive = Primitive::new(shape, &to_scene(&pose), faces[0], label);
            primitive.materials = faces;
            out.push(primitive);
        };
        let cuboid = |x: f64, y: f64, z: f64| Shape::Cuboid {
            half: V3::new(x as f32, y as f32, z as f32) * 0.5,
        };
        let limb = |radius: f64, length: f64| Shape::Cylinder {
            radius: radius as f32,
            half_height: (length / 2.0) as f32,
        };
        // Direction of a limb pitched by `angle` (0 = straight down), in the person frame.
        let dir = |angle: f64| Vector3::new(angle.sin(), 0.0, -angle.cos());

        // Pelvis.
        push_faces(
            cuboid(0.24 * s, 0.34 * s, 0.18 * s),
            Isometry3::translation(0.0, 0.0, hip_height),
            m.pelvis,
        );
        // Legs.
        for (side, hip, knee) in [(1.0, hip_l, knee_l), (-1.0, hip_r, knee_r)] {
            let hip_joint = Point3::new(0.0, side * 0.095 * s, hip_height);
            let knee_joint = hip_joint + dir(hip) * thigh;
            let ankle = knee_joint + dir(hip - knee) * shin;
            push_faces(
                limb(0.075 * s, thigh),
                segment_pose(&hip_joint, &knee_joint),
                [m.thigh; 6],
            );
            push_faces(
                limb(0.055 * s, shin),
                segment_pose(&knee_joint, &ankle),
                [m.shin; 6],
            );
            let foot_pitch = if sitting {
                0.0
            } else {
                (hip - knee).min(0.3) * 0.5
            };
            let foot = Isometry3::from_parts(
                Translation3::from(ankle.coords + Vector3::new(0.06 * s, 0.0, -0.03 * s)),
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -foot_pitch),
            );
            push_faces(cuboid(0.25 * s, 0.1 * s, 0.07 * s), foot, [m.shoes; 6]);
        }
        // Upper body.
        let up = |pose: Isometry3<f64>| person_from_upper * pose;
        let torso_bottom = hip_height + 0.09 * s;
        let torso_height = 0.50 * s;
        push_faces(
            cuboid(0.26 * s, 0.38 * s, torso_height),
            up(Isometry3::translation(
                0.0,
                0.0,
                torso_bottom + torso_height / 2.0,
            )),
            m.torso,
        );
        let neck_bottom = Point3::new(0.0, 0.0, torso_bottom + torso_height - 0.01 * s);
        let neck_top = neck_bottom + Vector3::new(0.0, 0.0, 0.06 * s);
        push_faces(
            limb(0.05 * s, 0.1 * s),
            up(segment_pose(&neck_bottom, &neck_top)),
            [m.neck; 6],
        );
        let head = Isometry3::from_parts(
            Translation3::from(neck_top.coords + Vector3::new(0.0, 0.0, 0.095 * s)),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), head_yaw),
        );
        push_faces(
            Shape::Sphere {
                radius: (0.11 * s) as f32,
            },
            up(head),
            [m.head; 6],
        );
        let upper_arm = 0.3 * s;
        let forearm = 0.27 * s;
        for (side, shoulder, elbow) in [(1.0, shoulder_l, elbow_l), (-1.0, shoulder_r, elbow_r)] {
            let shoulder_joint = Point3::new(
                0.0,
                side * 0.245 * s,
                torso_bottom + torso_height - 0.06 * s,
            );
            let elbow_joint = shoulder_joint
                + dir(shoulder) * upper_arm
                + Vector3::new(0.0, side * 0.02 * s, 0.0);
            let wrist = elbow_joint + dir(shoulder + elbow) * forearm;
            // Deltoid: rounds the shoulder between torso and sleeve.
            push_faces(
                Shape::Sphere {
                    radius: (0.065 * s) as f32,
                },
                up(Isometry3::translation(
                    shoulder_joint.x,
                    shoulder_joint.y - side * 0.02 * s,
                    shoulder_joint.z - 0.005 * s,
                )),
                [m.upper_arm; 6],
            );
            push_faces(
                limb(0.048 * s, upper_arm),
                up(segment_pose(&shoulder_joint, &elbow_joint)),
                [m.upper_arm; 6],
            );
            push_faces(
                limb(0.04 * s, forearm),
                up(segment_pose(&elbow_joint, &wrist)),
                [m.forearm; 6],
            );
            let hand = wrist + dir(shoulder + elbow) * (0.05 * s);
            push_faces(
                Shape::Sphere {
                    radius: (0.047 * s) as f32,
                },
                up(Isometry3::translation(hand.x, hand.y, hand.z)),
                [m.hand; 6],
            );
        }
        out
    }
}

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

fn wrap_angle(a: f64) -> f64 {
    let mut a = a % TAU;
    if a > PI {
        a -= TAU;
    }
    if a < -PI {
        a += TAU;
    }
    a
}

/// Heading (radians, 0 = +x) that faces from `a` toward `b`.
pub fn heading(a: [f64; 2], b: [f64; 2]) -> f64 {
    (b[1] - a[1]).atan2(b[0] - a[0])
}

/// The heading that faces the -y direction (toward the camera side of the room).
pub const FACING_MINUS_Y: f64 = -FRAC_PI_2;

#[cfg(test)]
mod tests {
    use super::*;

    fn walker() -> Person {
        let mut library = MaterialLibrary::default();
        let behaviour = Behaviour::Walk {
            waypoints: vec![[0.0, 0.0], [3.0, 0.0]],
            speed: 1.0,
            pauses: vec![1.0, 0.5],
            start_offset: 0.0,
        };
        Person::new(101, behaviour, 3, &mut library).expect("person")
    }

    #[test]
    fn walker_moves_smoothly_and_stops() {
        let p = walker();
        let mut last = p.walk_state(0.0);
        let mut max_step = 0.0f64;
        let mut stopped = 0;
        for k in 1..3000 {
            let s = p.walk_state(k as f64 / 100.0);
            let step = ((s.position[0] - last.position[0]).powi(2)
                + (s.position[1] - last.position[1]).powi(2))
            .sqrt();
            max_step = max_step.max(step);
            if step < 1e-9 {
                stopped += 1;
            }
            last = s;
        }
        // Cruise speed 1 m/s at 100 Hz: at most 1 cm per step; the walker also stands still.
        assert!(max_step <= 0.0100001, "max step {max_step}");
        assert!(stopped > 100);
    }

    #[test]
    fn body_is_human_sized_and_on_the_floor() {
        let p = walker();
        for t in [0.0, 0.7, 2.1, 4.0] {
            let prims = p.primitives(t);
            let mut lo = f32::INFINITY;
            let mut hi = f32::NEG_INFINITY;
            for prim in &prims {
                for c in prim.bounding_corners() {
                    lo = lo.min(c.z);
                    hi = hi.max(c.z);
                }
            }
            assert!(lo > -0.08 && lo < 0.08, "feet at {lo}");
            assert!(
                (hi as f64 - p.height).abs() < 0.12,
                "top {hi} vs height {}",
                p.height
            );
        }
    }
}
