//! # sdm-service — a sparse distributed memory for robot manipulation
//!
//! The memory engine of Jockel, Lindner and Zhang's "Sparse Distributed Memory for
//! Experience-Based Robot Manipulation", and (with the default `daemon` feature) the `sdmd`
//! daemon that serves it to robot controllers over iceoryx2 shared memory.
//!
//! The [`engine`] knows nothing of IPC or files: embed it in a controller with
//! `default-features = false`. Teach it by streaming a demonstration's states and ending it,
//! then ask it where the arm goes next. At its defaults the memory sizes its radius and
//! conditioning step to its first demonstration (held until it ends, see
//! [`engine::scale`]):
//!
//! ```
//! use sdm_service::engine::{Memory, MemoryConfig, Mode, State};
//!
//! let mut memory = Memory::new(MemoryConfig::defaults(Mode::SumCode))?;
//! for i in 0..50u32 {
//!     let t = f64::from(i);
//!     let joints = [t, 45.0 - 0.5 * t, 90.0, 0.0, 45.0, t / 2.0];
//!     memory.observe(&State::new(7, i, joints, [0.0, -0.6, 0.2, 180.0, 0.0, 90.0]))?;
//! }
//! memory.end_sequence(7);
//! assert!(memory.scale().is_some());
//! let next = memory.predict(&[10.0, 40.0, 90.0, 0.0, 45.0, 5.0])?;
//! let state = next.state.expect("the memory has learnt this path");
//! assert_eq!((state.seq_id, state.index), (7, 12));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod engine;

#[cfg(feature = "daemon")]
pub mod daemon;

pub mod durability;
pub mod launch;
