//! The signals that would end the process, caught so that each of them ends it the console's
//! way: every robot stopped and the recording finished first.
//!
//! Linux ends a process on most signals it does not handle: the ones an operator sends on
//! purpose (`INT`, `TERM`, `HUP`, `QUIT`) and many nobody means for the console (`USR1`,
//! `ALRM`, `PWR`, the real-time signals, a CPU-time limit's `XCPU` …). [`Signals::watch`]
//! installs a handler for every one of them that can be handled, before anything starts, so
//! none of them can leave a robot driving on its last command. `SIGXFSZ` (a file-size limit,
//! `ulimit -f` or systemd's `LimitFSIZE=`, reached by the recording) is different: handled, it
//! turns into a failed write (`EFBIG`), which stops the recording and leaves the console
//! running.
//!
//! What no process can handle: `SIGKILL`, `SIGSTOP`, and the faults of its own code (`SEGV`,
//! `BUS`, `ILL`, `FPE`), after which no code of it can run. For those, and for a lost machine,
//! the robot's own command timeout is the stop (docs/robots.md says how to check it).

use anyhow::Context;
use futures_util::future::select_all;

/// The signals whose default action ends the process and that a handler may catch, with the
/// names they are reported by (the real-time signals are added by [`terminating`]).
#[cfg(unix)]
const NAMED: &[(libc::c_int, &str)] = &[
    (libc::SIGINT, "SIGINT"),
    (libc::SIGTERM, "SIGTERM"),
    (libc::SIGHUP, "SIGHUP"),
    (libc::SIGQUIT, "SIGQUIT"),
    (libc::SIGUSR1, "SIGUSR1"),
    (libc::SIGUSR2, "SIGUSR2"),
    (libc::SIGALRM, "SIGALRM"),
    (libc::SIGVTALRM, "SIGVTALRM"),
    (libc::SIGPROF, "SIGPROF"),
    (libc::SIGXCPU, "SIGXCPU"),
    (libc::SIGIO, "SIGIO"),
    (libc::SIGSYS, "SIGSYS"),
    (libc::SIGTRAP, "SIGTRAP"),
    (libc::SIGABRT, "SIGABRT"),
    #[cfg(any(target_os = "linux", target_os = "android"))]
    (libc::SIGPWR, "SIGPWR"),
    #[cfg(any(target_os = "linux", target_os = "android"))]
    (libc::SIGSTKFLT, "SIGSTKFLT"),
];

/// The signals an operator uses to stop a program on purpose: stopping on one of them is a
/// clean exit; any other ends the console with an error after stopping the robots.
pub const ASKED: &[&str] = &["SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT"];

/// Every signal [`Signals::watch`] catches to stop the console: number and name.
#[cfg(unix)]
pub fn terminating() -> Vec<(libc::c_int, String)> {
    let mut all: Vec<(libc::c_int, String)> = NAMED
        .iter()
        .map(|&(n, name)| (n, name.to_string()))
        .collect();
    #[cfg(any(target_os = "linux", target_os = "android"))]
    {
        let (min, max) = (libc::SIGRTMIN(), libc::SIGRTMAX());
        all.extend((min..=max).map(|n| (n, format!("SIGRTMIN+{}", n - min))));
    }
    all
}

/// The handlers, installed: [`Signals::next`] waits for the first signal that asks the console
/// to stop. The handlers stay for the life of the process (a signal after the wait is ignored).
pub struct Signals {
    #[cfg(unix)]
    stops: Vec<(tokio::signal::unix::Signal, String)>,
    /// `SIGXFSZ`: handled so that a write past the file-size limit fails instead.
    #[cfg(unix)]
    file_size: tokio::signal::unix::Signal,
}

impl Signals {
    /// Installs a handler for every signal of [`terminating`] and for `SIGXFSZ`. Call it before
    /// anything that moves a robot starts: from here on, none of them ends the process unseen.
    /// Needs a tokio runtime with its signal driver.
    pub fn watch() -> anyhow::Result<Signals> {
        #[cfg(unix)]
        {
            use tokio::signal::unix::{SignalKind, signal};
            let stops = terminating()
                .into_iter()
                .map(|(n, name)| {
                    signal(SignalKind::from_raw(n))
                        .with_context(|| format!("cannot watch for {name}"))
                        .map(|s| (s, name))
                })
                .collect::<anyhow::Result<Vec<_>>>()?;
            let file_size =
                signal(SignalKind::from_raw(libc::SIGXFSZ)).context("cannot watch for SIGXFSZ")?;
            Ok(Signals { stops, file_size })
        }
        #[cfg(not(unix))]
        Ok(Signals {})
    }

    /// Waits for a signal that stops the console and returns its name. A `SIGXFSZ` meanwhile is
    /// logged and the wait goes on (the write that raised it has failed with `EFBIG`).
    pub async fn next(&mut self) -> anyhow::Result<String> {
        #[cfg(unix)]
        {
            let Signals { stops, file_size } = self;
            let mut file_size_reported = false;
            loop {
                let any = select_all(stops.iter_mut().map(|(s, name)| {
                    Box::pin(async move { s.recv().await.map(|_| name.clone()) })
                }));
                tokio::select! {
                    (got, _, _) = any => {
                        return got.context("the signal handlers are gone");
                    }
                    _ = file_size.recv() => {
                        if !file_size_reported {
                            tracing::warn!(
                                "SIGXFSZ: a write reached the file-size limit (ulimit -f); \
                                 it failed and the console goes on"
                            );
                            file_size_reported = true;
                        }
                    }
                }
            }
        }
        #[cfg(not(unix))]
        {
            tokio::signal::ctrl_c()
                .await
                .context("cannot wait for Ctrl-C")?;
            Ok("Ctrl-C".to_string())
        }
    }
}

#[cfg(all(test, unix))]
mod tests {
    use super::*;

    #[test]
    fn every_signal_whose_default_ends_the_process_is_caught_but_the_uncatchable() {
        let caught: Vec<libc::c_int> = terminating().into_iter().map(|(n, _)| n).collect();
        // Linux signals 1..=SIGRTMAX whose default action is to terminate or dump core.
        let ignored_or_stop = [
            libc::SIGCHLD,
            libc::SIGCONT,
            libc::SIGSTOP,
            libc::SIGTSTP,
            libc::SIGTTIN,
            libc::SIGTTOU,
            libc::SIGURG,
            libc::SIGWINCH,
        ];
        // Cannot be caught, are faults of the process's own code, or are made harmless otherwise
        // (SIGPIPE is ignored by the Rust runtime, SIGXFSZ handled to fail the write).
        let elsewhere = [
            libc::SIGKILL,
            libc::SIGSEGV,
            libc::SIGBUS,
            libc::SIGILL,
            libc::SIGFPE,
            libc::SIGPIPE,
            libc::SIGXFSZ,
        ];
        for n in 1..=libc::SIGRTMAX() {
            if (32..libc::SIGRTMIN()).contains(&n) {
                continue; // reserved by the C library's threads
            }
            let expected = !ignored_or_stop.contains(&n) && !elsewhere.contains(&n);
            assert_eq!(caught.contains(&n), expected, "signal {n}");
        }
    }

    #[test]
    fn the_asked_signals_are_caught() {
        let names: Vec<String> = terminating().into_iter().map(|(_, s)| s).collect();
        for asked in ASKED {
            assert!(names.iter().any(|n| n == asked), "{asked}");
        }
    }
}
