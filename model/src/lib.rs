//! The mathematics of Fujita and Kawai's passivity-based robust visual feedback controller,
//! shared by every process: rigid motions and the SO(3) error function ([`se3`]), the pinhole
//! camera and its image Jacobian ([`camera`]), and the Puma 560's kinematics, dynamics and
//! Slotine–Li regressor ([`robot`]).
//!
//! Everything is fixed-size nalgebra on the stack: no function here allocates.

pub mod camera;
pub mod error;
pub mod pnp;
pub mod robot;
pub mod se3;

pub use error::ModelError;
