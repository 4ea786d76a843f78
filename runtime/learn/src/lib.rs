//! evwm's learned half, data-agnostic (arrays in, arrays out): numerics on faer ([`nn`]), a
//! parameter container and safetensors model files ([`store`]), frozen encoders
//! ([`encoder`]), the feature dynamics ([`dynamics`]) and the event heads ([`heads`]).

pub mod dynamics;
pub mod encoder;
pub mod heads;
pub mod nn;
pub mod rng;
pub mod store;
