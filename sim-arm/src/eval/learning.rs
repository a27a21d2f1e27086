use sdm_service::engine::State;

use super::Backend;
use crate::trajectory::{Sample, Trajectory};

// ---------------------------------------------------------------------------------------------
// Learning.

/// A sample as the engine's state vector (paper eq. 4): joints in degrees, tool centre point
/// in metres, roll/pitch/yaw in degrees, `seq_id` and index.
pub fn sample_to_state(s: &Sample) -> State {
    let [x, y, z] = s.pose.xyz_m;
    let [roll, pitch, yaw] = s.pose.rpy_deg;
    State::new(s.seq_id, s.index, s.joints_deg, [x, y, z, roll, pitch, yaw])
}

/// All samples of a trajectory as engine states.
pub fn trajectory_states(t: &Trajectory) -> Vec<State> {
    t.samples.iter().map(sample_to_state).collect()
}

/// Streams a demonstration into a memory, then ends its sequence. Returns the number of
/// states streamed (the memory writes one transition fewer).
pub fn learn<B: Backend>(backend: &mut B, demo: &Trajectory) -> Result<usize, B::Error> {
    for s in &demo.samples {
        backend.observe(&sample_to_state(s))?;
    }
    backend.end_sequence(demo.seq_id)?;
    Ok(demo.samples.len())
}
