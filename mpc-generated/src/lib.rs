//! mpc-generated: the SQP-RTI solver generated from the model file.
pub mod qp;
