//! Numerics with no knowledge of robots: small linear algebra, the integrators and their
//! event location, the constrained controller's QP, the DARE, Floquet modes, and the one
//! central-difference Jacobian.

pub mod dare;
pub mod dare_pencil;
pub mod floquet;
pub mod integrate;
pub mod jacobian;
pub mod linalg;
pub mod qp;
