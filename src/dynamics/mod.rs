//! Floating-base rigid-body dynamics. One algorithm per file, each a function of the immutable
//! [`Mechanism`](crate::model::Mechanism) and a per-instance [`Data`] scratch, generic over the
//! scalar ([`Real`](crate::real::Real): `f64` for the reference, lanes for the batch backend);
//! nothing here allocates.
//!
//! Generalized velocity layout (Pinocchio's free-flyer convention): `v[0..3]` base linear velocity
//! of the base frame origin (the base CoM) in the base frame, `v[3..6]` base angular velocity in
//! the base frame, then one rate per joint (revolute joints, then the slider).

pub mod crba;
pub mod data;
pub mod forward;
pub mod jacobian;
pub mod kinematics;
pub mod linalg;
pub mod reduction;
pub mod rnea;
pub mod spatial;

pub use data::{Data, RobotState};
