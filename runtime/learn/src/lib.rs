//! evwm's learned half, data-agnostic (arrays in, arrays out): numerics on faer ([`nn`]), a
//! parameter container and safetensors model files ([`store`]), frozen encoders
//! ([`encoder`]), the feature dynamics ([`dynamics`]) and the event heads ([`heads`]).

// Numeric kernels index several arrays with one loop variable; iterator zips would hide that.
#![allow(clippy::needless_range_loop)]

pub mod data;
pub mod dynamics;
pub mod encoder;
pub mod eval;
pub mod heads;
pub mod model;
pub mod nn;
pub mod plan;
pub mod rl;
pub mod rng;
pub mod spec_model;
pub mod store;
pub mod train;
