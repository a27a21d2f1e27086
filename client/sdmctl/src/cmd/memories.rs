//! `sdmctl list` and `sdmctl drop`: the memories the daemon serves.

use serde_json::json;

use crate::{Cli, Failure, control, outln};

/// `sdmctl list`.
pub(crate) fn list(cli: &Cli) -> Result<(), Failure> {
    let names = control(cli)?.list()?;
    if cli.json {
        outln!("{}", json!(names));
    } else {
        for n in names {
            outln!("{n}");
        }
    }
    Ok(())
}

/// `sdmctl drop`: refused without `--yes`.
pub(crate) fn drop_memory(cli: &Cli, memory: &str, yes: bool) -> Result<(), Failure> {
    if !yes {
        return Err(Failure {
            code: 2,
            error: anyhow::anyhow!("dropping {memory} deletes its data for good: add --yes"),
            answered: false,
        });
    }
    control(cli)?.drop_memory(memory)?;
    if cli.json {
        outln!("{}", json!({ "dropped": memory }));
    } else {
        outln!("memory {memory} dropped");
    }
    Ok(())
}
