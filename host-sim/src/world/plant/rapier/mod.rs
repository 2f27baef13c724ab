//! A four-wheel skid-steer robot in the Rapier rigid-body engine
//! ([`super::DriveModel::Rapier`]): a plant whose dynamics nobody here
//! wrote down.
//!
//! A chassis body carries four wheel bodies on revolute joints. Each
//! wheel is a cylinder collider with Coulomb friction contact on a ground
//! half-space; Rapier's contact solver makes every force between the robot
//! and the ground, so the slip, the skid of turning, the load transfer and
//! the coupling of the channels come out of the engine. Each joint's motor
//! is the side's speed loop: a velocity motor of the loop's gain, its
//! torque capped at the side's limit shared by its two wheels.
//!
//! The terrain ([`Ground`]) enters as what a surface is to a rigid body:
//!
//! * `traction` is the friction coefficient of the wheel–ground contact;
//! * `rolling` is rolling resistance (a deceleration, `c_rr g`): a torque
//!   at each wheel against its spin, a quarter of the robot's mass times
//!   `rolling` times the wheel radius (smoothed through zero over 5 cm/s of
//!   rim speed);
//! * `viscous` is the bodies' linear damping;
//! * `roughness` is the ride's random acceleration: a force along the
//!   heading and a yaw torque on the chassis, one draw held per sample.
//!
//! The skid-steer drive's slip and skid curves (`slip_speed`, `scrub`,
//! `skid_*`) are not used: the contacts make them.
//!
//! Physics runs at `substeps` fixed steps per sample, single-threaded, so a
//! run is a deterministic function of its seed.

mod body;

use infeat::{Pose, State, Twist};
use rapier3d_f64::math::Pose as BodyPose;
use rapier3d_f64::prelude::*;

pub use body::RapierBody;

use super::skid_steer::GRAVITY;
use super::terrain::Ground;
use super::Vehicle;

/// Rim speed over which the rolling resistance builds up, m/s.
const ROLLING_SMOOTHING: f64 = 0.05;
/// Wheels: left front, left rear, right front, right rear.
const WHEELS: [(f64, f64); 4] = [(1.0, 1.0), (-1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)];

/// The Rapier world of one robot on one ground, and what the plant reads
/// from it.
pub struct RapierDrive {
    world: PhysicsWorld,
    chassis: RigidBodyHandle,
    wheels: [RigidBodyHandle; 4],
    joints: [ImpulseJointHandle; 4],
    ground: ColliderHandle,
    vehicle: Vehicle,
    /// Rolling-resistance torque at one wheel, N·m.
    rolling_torque: f64,
    /// Heading, unwrapped.
    theta: f64,
}

impl std::fmt::Debug for RapierDrive {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RapierDrive")
            .field("vehicle", &self.vehicle)
            .field("theta", &self.theta)
            .finish_non_exhaustive()
    }
}

impl Clone for RapierDrive {
    /// The same bodies, joints, contacts and islands; Rapier's pipelines
    /// hold only scratch space and are made anew.
    fn clone(&self) -> Self {
        let w = &self.world;
        Self {
            world: PhysicsWorld {
                gravity: w.gravity,
                integration_parameters: w.integration_parameters,
                physics_pipeline: PhysicsPipeline::new(),
                collision_pipeline: CollisionPipeline::new(),
                islands: w.islands.clone(),
                broad_phase: w.broad_phase.clone(),
                narrow_phase: w.narrow_phase.clone(),
                bodies: w.bodies.clone(),
                colliders: w.colliders.clone(),
                impulse_joints: w.impulse_joints.clone(),
                multibody_joints: w.multibody_joints.clone(),
                soft_bodies: w.soft_bodies.clone(),
                ccd_solver: w.ccd_solver.clone(),
            },
            ..*self
        }
    }
}

impl RapierDrive {
    /// The robot of `vehicle` (its [`RapierBody`]) at rest height on
    /// `ground`, in `state` (wheels rolling with it).
    pub fn new(vehicle: &Vehicle, ground: &Ground, state: State<f64>) -> Self {
        let b = vehicle.rapier;
        let mut world = PhysicsWorld {
            gravity: Vector::new(0.0, 0.0, -GRAVITY),
            ..PhysicsWorld::default()
        };
        world.integration_parameters.friction_model = FrictionModel::Coulomb;
        let ground_collider = world.colliders.insert(
            ColliderBuilder::halfspace(nalgebra::Unit::new_unchecked(Vector::Z))
                .friction_combine_rule(CoefficientCombineRule::Multiply)
                .collision_groups(InteractionGroups::new(
                    Group::GROUP_2,
                    Group::GROUP_1,
                    InteractionTestMode::And,
                )),
        );

        let (hl, hb) = (0.5 * b.wheelbase, 0.5 * vehicle.track_width);
        let wheels_mass = 4.0 * b.wheel_mass;
        let chassis_mass = b.mass - wheels_mass;
        // Yaw inertia of the whole robot `m r²`, less the wheels' share.
        let yaw = b.mass * vehicle.yaw_gyration.powi(2)
            - wheels_mass * b.wheels_arm2(vehicle.track_width);
        let chassis = world.bodies.insert(
            RigidBodyBuilder::dynamic()
                .additional_mass_properties(MassProperties::new(
                    Vector::ZERO,
                    chassis_mass,
                    Vector::new(0.7 * yaw, 0.4 * yaw, yaw),
                ))
                .can_sleep(false),
        );
        // The drivetrain's inertia reflected to the track, shared by a
        // side's two wheels.
        let spin = 0.5 * vehicle.track_inertia * b.mass * b.wheel_radius.powi(2);
        let tilt = b.wheel_mass * (3.0 * b.wheel_radius.powi(2) + b.wheel_width.powi(2)) / 12.0;
        let damping = 0.5 * vehicle.loop_gain * b.mass * b.wheel_radius.powi(2);
        let max_torque = 0.5 * vehicle.torque_limit * b.mass * b.wheel_radius;
        let mut wheels = [RigidBodyHandle::invalid(); 4];
        let mut joints = [ImpulseJointHandle::invalid(); 4];
        for (i, &(fx, fy)) in WHEELS.iter().enumerate() {
            let wheel = world.bodies.insert(
                RigidBodyBuilder::dynamic()
                    .additional_mass_properties(MassProperties::new(
                        Vector::ZERO,
                        b.wheel_mass,
                        Vector::new(tilt, spin, tilt),
                    ))
                    .can_sleep(false),
            );
            world.colliders.insert_with_parent(
                ColliderBuilder::cylinder(0.5 * b.wheel_width, b.wheel_radius)
                    .density(0.0)
                    .friction(1.0)
                    .friction_combine_rule(CoefficientCombineRule::Multiply)
                    .collision_groups(InteractionGroups::new(
                        Group::GROUP_1,
                        Group::GROUP_2,
                        InteractionTestMode::And,
                    )),
                wheel,
                &mut world.bodies,
            );
            let joint = RevoluteJointBuilder::new(Vector::Y)
                .local_anchor1(Vector::new(fx * hl, fy * hb, -b.cog_height))
                .local_anchor2(Vector::ZERO)
                .motor_model(MotorModel::ForceBased)
                .motor_velocity(0.0, damping)
                .motor_max_force(max_torque);
            joints[i] = world.impulse_joints.insert(chassis, wheel, joint, true);
            wheels[i] = wheel;
        }
        let mut drive = Self {
            world,
            chassis,
            wheels,
            joints,
            ground: ground_collider,
            vehicle: *vehicle,
            rolling_torque: 0.0,
            theta: 0.0,
        };
        drive.set_ground(ground);
        drive.place(state);
        drive
    }

    /// Puts the robot on `ground`: its friction, rolling resistance and
    /// damping from now on.
    pub fn set_ground(&mut self, ground: &Ground) {
        let b = self.vehicle.rapier;
        self.world.colliders[self.ground].set_friction(ground.traction);
        self.rolling_torque = ground.rolling * b.mass / 4.0 * b.wheel_radius;
        for h in std::iter::once(self.chassis).chain(self.wheels) {
            self.world.bodies[h].set_linear_damping(ground.viscous);
        }
    }

    /// Places the robot at `state` with its wheels on the ground and
    /// rolling at the speed of their side.
    pub fn place(&mut self, state: State<f64>) {
        let b = self.vehicle.rapier;
        let (hl, hb) = (0.5 * b.wheelbase, 0.5 * self.vehicle.track_width);
        let rot = Rotation::from_rotation_z(state.pose.theta);
        let centre = Vector::new(state.pose.x, state.pose.y, b.wheel_radius + b.cog_height);
        let (v, w) = (state.twist.v, state.twist.omega);
        let linvel = rot * Vector::new(v, 0.0, 0.0);
        let angvel = Vector::new(0.0, 0.0, w);
        let body = &mut self.world.bodies[self.chassis];
        body.set_position(BodyPose::from_parts(centre, rot), true);
        body.set_linvel(linvel, true);
        body.set_angvel(angvel, true);
        for (i, &(fx, fy)) in WHEELS.iter().enumerate() {
            let offset = rot * Vector::new(fx * hl, fy * hb, -b.cog_height);
            let rim = v - fy * hb * w;
            let body = &mut self.world.bodies[self.wheels[i]];
            body.set_position(BodyPose::from_parts(centre + offset, rot), true);
            body.set_linvel(linvel + angvel.cross(offset), true);
            body.set_angvel(
                angvel + rot * Vector::new(0.0, rim / b.wheel_radius, 0.0),
                true,
            );
        }
        self.theta = state.pose.theta;
    }

    /// Holds `command` (speed and turn-rate targets of the loops) and the
    /// ride's random accelerations `noise` for `dt` seconds, in
    /// [`Vehicle::substeps`] physics steps; returns the distance driven.
    pub fn advance(&mut self, command: &Twist<f64>, noise: &Twist<f64>, dt: f64) -> f64 {
        let b = self.vehicle.rapier;
        let targets = self.vehicle.track_targets(command);
        for (i, &(_, fy)) in WHEELS.iter().enumerate() {
            let target = targets[usize::from(fy < 0.0)] / b.wheel_radius;
            if let Some(j) = self.world.impulse_joints.get_mut(self.joints[i], true) {
                let damping = j.data.motor(JointAxis::AngX).map_or(0.0, |m| m.damping);
                j.data.set_motor_velocity(JointAxis::AngX, target, damping);
            }
        }
        let steps = self.vehicle.substeps.max(1);
        self.world.integration_parameters.dt = dt / steps as f64;
        let yaw_inertia = b.mass * self.vehicle.yaw_gyration.powi(2);
        let mut travelled = 0.0;
        for _ in 0..steps {
            let (rot, axle) = {
                let c = &self.world.bodies[self.chassis];
                (*c.rotation(), *c.rotation() * Vector::Y)
            };
            let heading = self.heading_vector(&rot);
            let mut reaction = Vector::ZERO;
            for &h in &self.wheels {
                let spin = self.relative_spin(h, axle);
                let torque =
                    -self.rolling_torque * (spin * b.wheel_radius / ROLLING_SMOOTHING).tanh();
                let wheel = &mut self.world.bodies[h];
                wheel.reset_torques(true);
                wheel.add_torque(axle * torque, true);
                reaction -= axle * torque;
            }
            let c = &mut self.world.bodies[self.chassis];
            c.reset_forces(true);
            c.reset_torques(true);
            c.add_force(heading * (b.mass * noise.v), true);
            c.add_torque(reaction + Vector::Z * (yaw_inertia * noise.omega), true);
            self.world.step();
            let theta = self.yaw();
            self.theta += wrap(theta - self.theta);
            travelled += self.speed().abs() * self.world.integration_parameters.dt;
        }
        travelled
    }

    /// The robot's planar state: its chassis' position and heading, speed
    /// along the heading and yaw rate.
    pub fn state(&self) -> State<f64> {
        let c = &self.world.bodies[self.chassis];
        let p = c.translation();
        State {
            pose: Pose {
                x: p.x,
                y: p.y,
                theta: self.theta,
            },
            twist: Twist {
                v: self.speed(),
                omega: c.angvel().z,
            },
        }
    }

    /// Rim speeds of the left and right wheels (each side's mean), m/s.
    pub fn tracks(&self) -> [f64; 2] {
        let c = &self.world.bodies[self.chassis];
        let axle = *c.rotation() * Vector::Y;
        let r = self.vehicle.rapier.wheel_radius;
        let s: Vec<f64> = self
            .wheels
            .iter()
            .map(|&h| self.relative_spin(h, axle) * r)
            .collect();
        [0.5 * (s[0] + s[1]), 0.5 * (s[2] + s[3])]
    }

    fn relative_spin(&self, wheel: RigidBodyHandle, axle: Vector) -> f64 {
        let c = &self.world.bodies[self.chassis];
        (self.world.bodies[wheel].angvel() - c.angvel()).dot(axle)
    }

    fn heading_vector(&self, rot: &Rotation) -> Vector {
        let h = *rot * Vector::X;
        Vector::new(h.x, h.y, 0.0).normalize_or_zero()
    }

    fn yaw(&self) -> f64 {
        let h = *self.world.bodies[self.chassis].rotation() * Vector::X;
        h.y.atan2(h.x)
    }

    fn speed(&self) -> f64 {
        let c = &self.world.bodies[self.chassis];
        c.linvel().dot(self.heading_vector(c.rotation()))
    }
}

/// An angle difference into `(−π, π]`.
fn wrap(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    a - two_pi * ((a + std::f64::consts::PI) / two_pi).floor()
}

#[cfg(test)]
mod tests;
