//! # sdm-bench — the benchmark harnesses of sdm
//!
//! The `sdm-bench` binary is a thin `main` over [`cli`]; each subcommand is a module:
//!
//! - [`engine`]: predict and write latency of the in-process engine per mode and size.
//! - [`ipc`]: predict round trips (blocking and spin) and streamed-write throughput through a
//!   private `sdmd` ([`daemon`]), daemon and client pinned to their own CPUs, beside the
//!   bare iceoryx2 round trip of [`bare`] (the IPC floor).
//! - [`remote`]: the predict round trip over Zenoh on loopback beside shared memory, in one
//!   run against one daemon.
//! - [`durability`]: acknowledged durable writes per second (through the daemon and directly
//!   on `DurableMemory<FsStorage>`), recovery time and sizes on disk.
//! - [`kanerva`]: Kanerva's textbook workload on `KanervaMemory`, compared with the
//!   `kanervasdm` package by `bench/peer/run.py`.
//!
//! - [`fuzz`]: random and field-by-field mutated payloads into every service of a private
//!   `sdmd`, each answer checked against the wire contract.
//! - [`load`]: many client processes predicting at full rate plus a streaming writer;
//!   latency spread per client, status latency, memory, fds and shared memory before and
//!   after; and connect/disconnect cycles.
//!
//! [`raw`] holds the raw iceoryx2 ports both use.
//!
//! [`workload`] makes the deterministic arm data that every benchmark (and the criterion
//! benches in `benches/engine.rs`) fills memories with; [`stats`] and [`report`] hold the
//! histograms and the output formats. See `bench/README.md` for what each number means.

pub mod bare;
pub mod cli;
pub mod daemon;
pub mod durability;
pub mod engine;
pub mod fuzz;
pub mod ipc;
pub mod kanerva;
pub mod load;
pub mod looprate;
pub mod raw;
pub mod remote;
pub mod report;
pub mod stats;
pub mod timeouts;
pub mod workload;
