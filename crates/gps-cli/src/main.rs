//! gps-cli: learn dexterous manipulation for a soft robot hand from object-centric
//! demonstrations by guided policy search.

mod atomic;
mod config;
mod error;
mod policy;
mod runlog;

fn main() {}
