//! Stance control: the finite-time sliding-mode law of eqs. (13)–(23) with the ZMP and ground
//! reaction of eqs. (24)–(25), the constrained QP controller (beyond the paper), and the
//! event-based discrete LQR of section 4.2.

pub mod active;
pub mod constrained;
pub mod error;
pub mod ftc;
pub mod lqr;

pub use error::ControlError;
