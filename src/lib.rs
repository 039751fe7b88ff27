//! The sg-slam system library: [`system::System`] wires tracking, detection, dense, occupancy
//! and semantic mapping into one run that writes every output (see `src/system/`).

pub mod system;
