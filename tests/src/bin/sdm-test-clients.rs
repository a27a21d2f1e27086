//! Many clients in one process, for the integration tests of the client limit:
//! `sdm-test-clients DOMAIN MEMORY N`. Connects N clients of MEMORY (each with its own ports,
//! as N controllers would), prints `connected` once all are, then waits for a line on stdin;
//! every client then predicts along [`sdm_tests::demo`] and prints one line of the answers'
//! bits ([`sdm_tests::answers`]). Exits when stdin closes, so that every client stays
//! connected until the test lets go. A failed connect prints `error: …` and exits 1.

use std::io::{BufRead as _, Write as _};
use std::process::ExitCode;
use std::time::Duration;

use sdm_client::Client;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let [_, domain, memory, n] = args.as_slice() else {
        eprintln!("usage: sdm-test-clients DOMAIN MEMORY N");
        return ExitCode::from(2);
    };
    let Ok(n) = n.parse::<usize>() else {
        eprintln!("sdm-test-clients: N must be a number");
        return ExitCode::from(2);
    };
    let mut clients = Vec::with_capacity(n);
    for _ in 0..n {
        match Client::builder()
            .domain(domain)
            .memory(memory)
            .timeout(Duration::from_secs(20))
            .connect()
        {
            Ok(c) => clients.push(c),
            Err(e) => {
                println!("error: {e:#}");
                return ExitCode::from(1);
            }
        }
    }
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "connected");
    let _ = out.flush();
    let mut stdin = std::io::stdin().lock();
    let mut line = String::new();
    if stdin.read_line(&mut line).unwrap_or(0) == 0 {
        return ExitCode::SUCCESS;
    }
    for c in &mut clients {
        match sdm_tests::answers(c) {
            Ok(a) => {
                let _ = writeln!(out, "{a}");
            }
            Err(e) => {
                let _ = writeln!(out, "error: {e:#}");
                return ExitCode::from(1);
            }
        }
    }
    let _ = out.flush();
    // Hold every port until the test closes stdin.
    let mut rest = Vec::new();
    let _ = std::io::Read::read_to_end(&mut stdin, &mut rest);
    ExitCode::SUCCESS
}
