//! The physics of docs/model.md §1–2 (and the contact stress of §2a), written once and generic over `f32`/`f64`.

pub mod bearing;
pub mod contact;
pub mod law;
pub mod ranges;
pub mod real;
pub mod rhs;
pub mod rotor;

pub use bearing::Bearing;
pub use law::ContactLaw;
pub use real::{Precision, Real};
pub use rhs::{Coeffs, Phase, State};
pub use rotor::{Rotor, System};
