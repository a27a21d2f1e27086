//! `sdmctl predict`: its flags, the request and the printed prediction.

use sdm_client::{MeanDistance, Prediction};
use serde_json::json;

use crate::{Cli, Failure, client, outln};

/// The flags of `sdmctl predict` (its help text is the `Command` variant's doc comment).
#[derive(Debug, clap::Args)]
pub(crate) struct PredictArgs {
    /// The memory.
    #[arg(default_value = sdm_client::DEFAULT_MEMORY)]
    memory: String,
    /// Joint angles in degrees, comma separated.
    #[arg(
        long,
        value_delimiter = ',',
        num_args = 1,
        allow_hyphen_values = true,
        required = true
    )]
    joints: Vec<f64>,
    /// Skip the average-distance diagnostic.
    #[arg(long, conflicts_with = "mean_distance")]
    no_mean_distance: bool,
    /// Compute the exact average distance whatever it costs: an arithmetic memory of
    /// more than 16384 locations skips it otherwise (a scan of every location).
    #[arg(long)]
    mean_distance: bool,
    /// Answer "no neighbours" instead of falling back to the nearest location.
    #[arg(long)]
    no_fallback: bool,
}

/// `sdmctl predict`.
pub(crate) fn predict(cli: &Cli, args: &PredictArgs) -> Result<(), Failure> {
    let PredictArgs {
        memory,
        joints,
        no_mean_distance,
        mean_distance,
        no_fallback,
    } = args;
    let mut c = client(cli, memory)?;
    let options = sdm_client::PredictOptions {
        mean_distance: if *no_mean_distance {
            MeanDistance::Skip
        } else if *mean_distance {
            MeanDistance::Always
        } else {
            MeanDistance::Auto
        },
        fallback: !no_fallback,
    };
    let p = c.predict_with(joints, options)?;
    print_prediction(cli.json, &p);
    Ok(())
}

fn opt(x: Option<f64>) -> String {
    x.map_or_else(|| "-".to_owned(), |v| format!("{v:.3}"))
}

fn print_prediction(as_json: bool, p: &Prediction) {
    if as_json {
        let state = p.state.map(
            |s| json!({ "seq_id": s.seq_id, "index": s.index, "joints": s.angles(), "pose": s.pose }),
        );
        outln!(
            "{}",
            json!({
                "state": state,
                "fell_back": p.fell_back,
                "neighbours": p.neighbours,
                "nearest": p.nearest,
                "second_nearest": p.second_nearest,
                "mean_distance": p.mean_distance,
                "engine_us": p.engine_time.as_secs_f64() * 1e6,
                "round_trip_us": p.round_trip.as_secs_f64() * 1e6,
                "jump": p.jump.map(|j| json!({ "step": j.step, "limit": j.limit, "action": j.action.name() })),
            })
        );
        return;
    }
    match &p.state {
        Some(s) => {
            let j: Vec<String> = s.angles().iter().map(|v| format!("{v:.2}")).collect();
            outln!(
                "next: joints [{}] deg  (sequence {}, sample {}){}",
                j.join(", "),
                s.seq_id,
                s.index,
                if p.fell_back {
                    "  [nearest location: no neighbours within the radius]"
                } else {
                    ""
                }
            );
            outln!(
                "      tcp ({:.4}, {:.4}, {:.4}) m  rpy ({:.2}, {:.2}, {:.2}) deg",
                s.pose[0],
                s.pose[1],
                s.pose[2],
                s.pose[3],
                s.pose[4],
                s.pose[5]
            );
        }
        None if p.jump.is_some() => outln!("no state: the prediction jumped and was refused"),
        None => outln!("no neighbours within the radius"),
    }
    if let Some(j) = p.jump {
        outln!(
            "JUMP: the memory's answer is {:.2} from the query, beyond its limit {:.2} ({})",
            j.step,
            j.limit,
            j.action.name()
        );
    }
    outln!(
        "neighbours {}  nearest {}  second {}  mean {}  engine {:.1} us  round trip {:.1} us",
        p.neighbours,
        opt(p.nearest),
        opt(p.second_nearest),
        opt(p.mean_distance),
        p.engine_time.as_secs_f64() * 1e6,
        p.round_trip.as_secs_f64() * 1e6
    );
}
