//! dangerfield: the cumulative kinetostatic danger field of Lacevic & Rocco
//! (IROS 2010) in closed form.
//!
//! The numerical kernel (`kernel`, `batch`) is plain Rust over plain data;
//! `python` is the one binding layer, compiled only with the `python` feature.

pub mod api;
pub mod batch;
pub mod chain;
pub mod control;
pub mod dd;
pub mod dynamics;
pub mod geometry;
pub mod kernel;
pub mod kinematics;
pub mod obstacle;
pub mod real;
pub mod simulation;
pub mod states;

#[cfg(feature = "python")]
mod python;

pub use kernel::{elementary_field, link_integrals, Link, Params};
pub use nalgebra::{Point3, Vector3};
