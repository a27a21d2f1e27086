//! Many clients on one memory: the daemon's client limit (`--max-clients`, default 128),
//! the error one client more than it gets, and answers that do not depend on how many
//! clients ask.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::io::{BufRead as _, BufReader, Write as _};
use std::process::{Command, Stdio};
use std::sync::{Arc, Barrier};
use std::time::Duration;

use sdm_client::{Client, ConnectError, ErrorCode, RequestError};
use sdm_tests::{Daemon, DaemonOptions, Domain, answers, bin, client, demo, run, teach};

/// A daemon whose built-in memory `arm` has learnt `demo(1, 30)`, and the teaching client's
/// own answers (the lone client's).
fn taught(domain: &Domain, dir: &std::path::Path, args: &[&str]) -> (Daemon, Client, String) {
    let options = DaemonOptions {
        args: args.iter().map(|a| (*a).to_owned()).collect(),
        ..DaemonOptions::default()
    };
    let daemon = Daemon::start(domain.name(), dir, &options);
    let mut lone = client(daemon.domain(), "arm");
    teach(&mut lone, &demo(1, 30));
    let expected = answers(&mut lone).unwrap();
    (daemon, lone, expected)
}

#[test]
fn a_hundred_clients_in_threads_of_one_process_get_a_lone_clients_answers() {
    let domain = Domain::new("many_threads");
    let dir = tempfile::tempdir().unwrap();
    let (daemon, _lone, expected) = taught(&domain, dir.path(), &[]);
    let all_connected = Arc::new(Barrier::new(100));
    let threads: Vec<_> = (0..100)
        .map(|_| {
            let (domain, all_connected) = (daemon.domain().to_owned(), Arc::clone(&all_connected));
            std::thread::spawn(move || {
                let mut c = client(&domain, "arm");
                // Every client holds its ports while the others connect and ask.
                all_connected.wait();
                answers(&mut c).unwrap()
            })
        })
        .collect();
    for t in threads {
        assert_eq!(t.join().unwrap(), expected);
    }
}

#[test]
fn a_hundred_clients_in_twenty_processes_get_a_lone_clients_answers() {
    let domain = Domain::new("many_procs");
    let dir = tempfile::tempdir().unwrap();
    let (daemon, _lone, expected) = taught(&domain, dir.path(), &[]);
    let mut children: Vec<_> = (0..20)
        .map(|_| {
            Command::new(bin("sdm-test-clients"))
                .args([daemon.domain(), "arm", "5"])
                .stdin(Stdio::piped())
                .stdout(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    let mut outputs: Vec<_> = children
        .iter_mut()
        .map(|c| BufReader::new(c.stdout.take().unwrap()).lines())
        .collect();
    // All 100 are connected at once before any asks.
    for out in &mut outputs {
        assert_eq!(out.next().unwrap().unwrap(), "connected");
    }
    for c in &mut children {
        writeln!(c.stdin.as_mut().unwrap(), "go").unwrap();
    }
    for out in &mut outputs {
        for _ in 0..5 {
            assert_eq!(out.next().unwrap().unwrap(), expected);
        }
    }
    for mut c in children {
        drop(c.stdin.take());
        assert!(c.wait().unwrap().success());
    }
}

#[test]
fn one_client_more_than_the_limit_is_limit_reached_naming_the_setting() {
    let domain = Domain::new("limit");
    let dir = tempfile::tempdir().unwrap();
    // Three clients: the lone one and two more, each with a port on arm and on control.
    let (daemon, _lone, expected) = taught(&domain, dir.path(), &["--max-clients", "3"]);
    let mut second = client(daemon.domain(), "arm");
    let _third = client(daemon.domain(), "arm");
    let refused = Client::builder()
        .domain(daemon.domain())
        .memory("arm")
        .connect()
        .map(|_| ())
        .unwrap_err();
    match &refused {
        ConnectError::Request(e @ RequestError::Refused { code, message }) => {
            assert_eq!(*code, ErrorCode::LimitReached);
            assert_eq!(e.code(), Some(ErrorCode::LimitReached));
            assert!(message.contains("admits 3 clients"), "{message}");
            assert!(message.contains("--max-clients"), "{message}");
            assert!(
                !message.contains("ExceedsMax"),
                "no iceoryx2 name: {message}"
            );
        }
        other => panic!("expected limit-reached, got {other:?}"),
    }
    // sdmctl needs a control slot too: refused the same way, with its own exit status.
    let (status, stdout, stderr) = run(
        &bin("sdmctl"),
        &["--domain", daemon.domain(), "--json", "stats", "arm"],
    );
    assert_eq!(status.code(), Some(4), "{stdout}{stderr}");
    assert!(stderr.contains("--max-clients"), "{stderr}");
    assert!(stdout.contains("\"code\":\"limit-reached\""), "{stdout}");
    // The clients that are in keep working, and a slot that is given back is taken again.
    assert_eq!(answers(&mut second).unwrap(), expected);
    drop(second);
    let again = sdm_tests::eventually(Duration::from_secs(5), || {
        Client::builder()
            .domain(daemon.domain())
            .memory("arm")
            .connect()
            .is_ok()
    });
    assert!(again, "a freed slot is taken again");
}

#[test]
fn a_client_limit_outside_its_range_is_bad_usage() {
    for n in ["0", "4097", "many"] {
        let (status, _, stderr) = run(&bin("sdmd"), &["--max-clients", n, "--print-config"]);
        assert_eq!(status.code(), Some(2), "--max-clients {n}: {stderr}");
    }
    let (status, stdout, stderr) = run(&bin("sdmd"), &["--max-clients", "64", "--print-config"]);
    assert!(status.success(), "{stderr}");
    assert!(stdout.contains("max_clients = 64"), "{stdout}");
    assert!(stdout.contains("read_threads = "), "{stdout}");
}
