//! The step (SPEC section 7): semi-implicit (symplectic) Euler on the floating-base robot and
//! the target, with the controllers' large velocity gains integrated implicitly:
//! (M + dt C) a = f - C v, v+ = v + dt a, q+ = q (+) dt v+. Contact, end stops and every other
//! force are explicit, evaluated at the start of the step.

use super::contact::{sphere_sphere, Contact, Sphere};
use super::metrics::Status;
use super::Simulation;
use crate::control::{ControlInput, Sensors};
use crate::dynamics::spatial::Force;
use crate::dynamics::{crba::crba, forward::robot_momentum, kinematics, linalg, rnea};
use crate::model::{MAX_DOF, MAX_JOINTS};
use nalgebra::{UnitQuaternion, Vector3, Vector6};

/// What one step applied.
#[derive(Clone, Copy, Debug)]
pub struct StepRecord {
    /// Joint forces applied over the step (implicit terms at the end-of-step velocity) [N m, N].
    pub applied: [f64; MAX_JOINTS],
    /// Contact force magnitude [N].
    pub contact_force: f64,
    /// Penetration at the start of the step [m].
    pub penetration: f64,
}

impl Simulation {
    /// The contact at the current kinematics (after forward kinematics and velocities).
    pub fn contact(&self) -> Contact {
        let Some((body, target)) = &self.target else {
            return Contact {
                penetration: f64::NEG_INFINITY,
                ..Contact::default()
            };
        };
        let model = &self.model;
        let ee = kinematics::ee_point(model, &self.data);
        let twist = self.data.twist[model.n_joints()];
        sphere_sphere(
            &self.contact_law,
            &Sphere {
                centre: ee,
                velocity: twist.point_velocity(&ee),
                angular_velocity: twist.ang,
                radius: model.ee_radius,
            },
            &Sphere {
                centre: target.position,
                velocity: target.velocity,
                angular_velocity: target.angular_velocity,
                radius: body.radius,
            },
        )
    }

    /// Record the momentum of robot + target at the current kinematics.
    pub(crate) fn observe_momentum(&mut self) {
        let model = &self.model;
        let mut total = robot_momentum(model, &self.data);
        let mut largest_linear = 0.0f64;
        let mut largest_angular = 0.0f64;
        for b in 0..=model.n_joints() {
            let h = self.data.inertia[b].mul_motion(&self.data.twist[b]);
            largest_linear = largest_linear.max(h.lin.norm());
            largest_angular = largest_angular.max(h.ang.norm());
        }
        if let Some((body, t)) = &self.target {
            let p = t.velocity * body.mass;
            let l = t.position.cross(&p) + t.angular_velocity * body.inertia;
            total = total.add(&Force { lin: p, ang: l });
            largest_linear = largest_linear.max(p.norm());
            largest_angular = largest_angular.max(l.norm());
        }
        self.metrics.observe_momentum(
            (total.lin.into(), total.ang.into()),
            largest_linear,
            largest_angular,
        );
    }

    fn stop(&mut self, status: Status, why: String) {
        self.stopped = true;
        self.metrics.metrics.status = status;
        self.metrics.metrics.failure = why;
    }

    /// Advance one step of `dt`.
    pub fn step(&mut self) -> StepRecord {
        let model = self.model.clone();
        let model = &*model;
        let dt = self.dt;
        let t = self.time();
        let nj = model.n_joints();
        let nr = model.n_revolute;
        let slider = model.slider();
        let ee_body = nj;

        kinematics::forward_kinematics(model, &mut self.data, &self.state);
        kinematics::velocities(model, &mut self.data, &self.state);
        crba(model, &mut self.data);
        rnea::bias_forces(model, &mut self.data, &self.state.velocity);
        self.observe_momentum();

        // Contact: equal and opposite forces at one point.
        let contact = self.contact();
        let mut tau = [0.0; MAX_DOF];
        let ee = kinematics::ee_point(model, &self.data);
        let contact_on_ee = -contact.force_on_target;
        if contact.active {
            rnea::add_wrench(
                &self.data,
                ee_body,
                &Force::at_point(&contact_on_ee, &contact.point),
                &mut tau,
            );
        }
        let probe = self.external_ee_force;
        if probe != Vector3::zeros() {
            rnea::add_wrench(&self.data, ee_body, &Force::at_point(&probe, &ee), &mut tau);
        }
        let force_on_ee = contact_on_ee + probe;

        // Slider end stops, beyond the stroke limits only.
        let locked = self.controller.slider_locked();
        let lambda = self.state.joint_positions[slider];
        let lambda_rate = self.state.velocity[6 + slider];
        if !locked {
            let stops = &self.end_stops;
            let beyond = if lambda > stops.upper {
                lambda - stops.upper
            } else if lambda < stops.lower {
                lambda - stops.lower
            } else {
                0.0
            };
            if beyond != 0.0 {
                tau[6 + slider] += -stops.stiffness * beyond - stops.damping * lambda_rate;
            }
        }

        // Control (zero-order hold over `control_every` steps).
        let condition_due = self
            .last_condition_check
            .is_none_or(|last| self.step_index >= last + self.condition_every);
        let control_due = self.step_index.is_multiple_of(self.control_every);
        let passive = matches!(self.controller, crate::control::Controller::Passive);
        if (control_due && !passive) || condition_due {
            let point = self
                .controller
                .control_point(model, &self.data, &self.state);
            self.jacobians.compute(model, &self.data, &point);
        }
        if control_due {
            let moment = (contact.point - ee).cross(&contact_on_ee);
            let sensors = Sensors {
                time: t,
                ee_wrench: Vector6::new(
                    force_on_ee.x,
                    force_on_ee.y,
                    force_on_ee.z,
                    moment.x,
                    moment.y,
                    moment.z,
                ),
                slider_axial_force: force_on_ee.dot(&self.data.joint_axis[slider]),
            };
            let input = ControlInput {
                model,
                data: &self.data,
                state: &self.state,
                sensors,
                jacobians: &self.jacobians,
            };
            self.command = self.controller.command(&input, &self.trajectory);
        }
        if condition_due {
            self.last_condition_check = Some(self.step_index);
            let cond = self.jacobians.condition_number(nr);
            let m = &mut self.metrics.metrics;
            m.max_condition_number = m.max_condition_number.max(cond);
            if cond > self.max_condition_number || cond.is_nan() {
                self.stop(
                    Status::Singular,
                    format!(
                        "GJM condition number {cond:.3e} passed {:.3e} at t = {t:.4} s",
                        self.max_condition_number
                    ),
                );
                return StepRecord {
                    applied: [0.0; MAX_JOINTS],
                    contact_force: 0.0,
                    penetration: contact.penetration,
                };
            }
        }

        // Implicit solve: (M + dt C) a = tau_ext + u_explicit - b - C v.
        let n = if locked { 6 + nr } else { 6 + nj };
        let v = &mut self.state.velocity;
        let mut system = self.data.mass_matrix;
        let mut accel = [0.0; MAX_DOF];
        for i in 0..n {
            accel[i] = tau[i] - self.data.bias[i];
        }
        let command = &self.command;
        for j in 0..n - 6 {
            let c = command.damping[j];
            system[6 + j][6 + j] += dt * c;
            accel[6 + j] += command.explicit[j] - c * v[6 + j];
        }
        if !linalg::cholesky(&mut system, n) {
            self.stop(
                Status::Diverged,
                format!("mass matrix not positive definite at t = {t:.4} s"),
            );
            return StepRecord {
                applied: [0.0; MAX_JOINTS],
                contact_force: 0.0,
                penetration: contact.penetration,
            };
        }
        linalg::cholesky_solve(&system, n, &mut accel);
        for i in 0..n {
            v[i] += dt * accel[i];
        }
        if locked {
            v[6 + slider] = 0.0;
        }
        let mut applied = [0.0; MAX_JOINTS];
        for j in 0..n - 6 {
            applied[j] = command.explicit[j] - command.damping[j] * v[6 + j];
        }

        // Target: a free rigid sphere (isotropic inertia: no gyroscopic term).
        if let Some((body, target)) = &mut self.target {
            if contact.active {
                let moment = (contact.point - target.position).cross(&contact.force_on_target);
                target.velocity += contact.force_on_target * (dt / body.mass);
                target.angular_velocity += moment * (dt / body.inertia);
            }
            target.position += target.velocity * dt;
            target.orientation =
                UnitQuaternion::from_scaled_axis(target.angular_velocity * dt) * target.orientation;
            target.orientation.renormalize();
        }

        // Positions from the end-of-step velocity.
        let r = self.data.rotation[0];
        self.state.base_position += r * Vector3::new(v[0], v[1], v[2]) * dt;
        self.state.base_orientation *=
            UnitQuaternion::from_scaled_axis(Vector3::new(v[3], v[4], v[5]) * dt);
        self.state.base_orientation.renormalize();
        for j in 0..nj {
            self.state.joint_positions[j] += dt * v[6 + j];
        }
        self.step_index += 1;

        let base_rate = Vector3::new(v[3], v[4], v[5]).norm().to_degrees();
        let contact_force = contact.force_on_target.norm();
        let lambda_new = self.state.joint_positions[slider];
        self.metrics.observe_step(
            t,
            dt,
            &applied[..nr],
            applied[slider],
            contact_force,
            contact.active,
            contact.penetration,
            lambda_new,
            base_rate,
        );

        // Divergence and stroke checks.
        let v = &self.state.velocity;
        if !v[..6 + nj].iter().all(|x| x.is_finite())
            || !self.state.joint_positions[..nj]
                .iter()
                .all(|x| x.is_finite())
        {
            self.stop(
                Status::Diverged,
                format!("state not finite at t = {t:.4} s"),
            );
        } else if contact.penetration > model.ee_radius {
            self.stop(
                Status::Diverged,
                format!(
                    "penetration {:.4} m passed the EE radius at t = {t:.4} s",
                    contact.penetration
                ),
            );
        } else if let Some(k) = (0..nr).find(|&k| v[6 + k].abs() > self.max_joint_rate) {
            self.stop(
                Status::Diverged,
                format!(
                    "joint {} rate {:.3} rad/s passed {} rad/s at t = {t:.4} s",
                    k + 1,
                    v[6 + k],
                    self.max_joint_rate
                ),
            );
        } else if (lambda_new > self.end_stops.upper || lambda_new < self.end_stops.lower)
            && self.metrics.metrics.status == Status::Ok
        {
            self.metrics.metrics.status = Status::StrokeLimit;
        }

        StepRecord {
            applied,
            contact_force,
            penetration: contact.penetration,
        }
    }
}
