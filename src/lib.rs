//! `sweep-gpu`: steady-state dynamics of a rigid rotor on nonlinear ball bearings, swept over
//! parameter grids on the GPU (WGSL) with an f64 CPU reference.

pub mod balance;
pub mod bench;
pub mod bounded;
pub mod check;
pub mod columnar;
pub mod engine;
pub mod ensemble;
pub mod error;
pub mod exit;
pub mod fit;
pub mod format;
pub mod gpu;
pub mod hb;
pub mod integrate;
pub mod jumps;
pub mod limits;
pub mod lyapunov;
pub mod model;
pub mod observe;
pub mod output;
pub mod outsize;
pub mod plot;
pub mod provenance;
pub mod report;
pub mod results;
pub mod rundir;
pub mod shard;
pub mod slurm;
pub mod spec;
pub mod statics;
pub mod stop;
pub mod sweep;
pub mod table2;
pub mod trace;
pub mod verdict;
