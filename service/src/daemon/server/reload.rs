//! SIGHUP: the configuration read again, what can change live applied.

use sd_notify::NotifyState;

use super::{Daemon, monotonic_now, notify};
use crate::daemon::config::{self, MemorySpec};

impl Daemon {
    /// SIGHUP: re-read the configuration; apply what can change live, keep the rest.
    pub(super) fn reload(&mut self) {
        notify(&[NotifyState::Reloading, monotonic_now()]);
        match config::load(&self.cli) {
            Ok(new) => {
                if let Err(e) = self.log.set_filter(&new.log_filter) {
                    tracing::warn!(error = %e, "log filter not changed");
                }
                if new.domain != self.config.domain
                    || new.data_dir != self.config.data_dir
                    || new.poll != self.config.poll
                    || new.max_clients != self.config.max_clients
                    || new.read_threads != self.config.read_threads
                    || new.read_split_us != self.config.read_split_us
                {
                    tracing::warn!(
                        "domain, data_dir, poll, max_clients, read_threads and read_split_us change only on restart; kept the running values"
                    );
                }
                for spec in &new.memories {
                    self.reload_memory(spec);
                }
                let keep = (
                    self.config.domain.clone(),
                    self.config.data_dir.clone(),
                    self.config.poll,
                    self.config.max_clients,
                    self.config.read_threads,
                    self.config.read_split_us,
                );
                self.config = new;
                (
                    self.config.domain,
                    self.config.data_dir,
                    self.config.poll,
                    self.config.max_clients,
                    self.config.read_threads,
                    self.config.read_split_us,
                ) = keep;
                tracing::info!(log_filter = %self.config.log_filter, "configuration reloaded");
            }
            Err(e) => {
                tracing::error!(error = %format!("{e:#}"), "configuration not reloaded; the old one stays in force");
            }
        }
        notify(&[NotifyState::Ready]);
    }

    fn reload_memory(&mut self, spec: &MemorySpec) {
        let Ok(wanted) = spec.to_memory_config() else {
            return;
        };
        match self.memories.iter().find(|m| m.name == spec.name) {
            Some(m) if m.config != wanted => tracing::warn!(
                memory = %spec.name,
                "the configuration of an existing memory changes only with a new memory; kept the stored one"
            ),
            Some(_) => {}
            None => {
                if let Err(e) = self.open_memory(&spec.name, Some(&wanted)) {
                    tracing::error!(memory = %spec.name, error = %format!("{e:#}"), "a newly configured memory could not be opened");
                }
            }
        }
    }
}
