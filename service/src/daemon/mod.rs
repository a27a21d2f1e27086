//! The `sdmd` daemon: serves the memories of one data directory over iceoryx2 shared memory.
//!
//! The daemon knows nothing of arms: it validates requests against the contract of
//! [`sdm_proto`], hands states to the [`engine`](crate::engine) through the
//! [`durability`](crate::durability) layer (write-ahead log + snapshots), and answers every
//! request exactly once. See `sdmd --help` for the command line and exit codes, and
//! `packaging/` for the systemd unit.

pub mod config;
mod convert;
mod datadir;
#[cfg(feature = "zenoh")]
mod follow;
mod hosted;
mod inbox;
#[cfg(feature = "zenoh")]
mod leader;
mod logging;
mod pacer;
mod ports;
mod readers;
#[cfg(feature = "zenoh")]
mod remote;
mod replication;
mod server;
mod streams;
mod worker;

pub use logging::{LogError, LogHandle, init as init_logging};
pub use ports::PortError;
pub use readers::ReadPoolError;
#[cfg(feature = "zenoh")]
pub use remote::ZenohError;
pub use server::{DaemonError, ipc_config, run};
