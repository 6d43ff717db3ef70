//! The observers' lane: a runtime of its own for writing to observers, so that no number of
//! observers can delay the operator.
//!
//! Every state broadcast is one write per observer: with 200 observers that is a few
//! milliseconds of work at once, and on the console's main runtime the operator's replies, its
//! own states and the robot connections' publishes would queue behind it. Observers' writers
//! run here instead: one worker thread at a lower OS priority (nice +10), so the kernel gives
//! the main runtime's threads the CPU first. A connection's writer moves between the lanes when
//! its role changes (see `session::write_on_its_lane`). Reads stay on the main runtime: an
//! observer sends next to nothing, and a flooding one is closed.
//!
//! Lifecycle: [`ObserverLane::start`] with the console; dropping it shuts its runtime down in
//! the background (allowed from async code), ending whatever observers' writers are left.

use std::sync::atomic::{AtomicBool, Ordering};

/// The nice value the lane's thread asks for (higher is less favoured; 0 is the default).
const NICE: i32 = 10;

/// The observers' runtime.
#[derive(Debug)]
pub(crate) struct ObserverLane {
    runtime: Option<tokio::runtime::Runtime>,
    handle: tokio::runtime::Handle,
}

impl ObserverLane {
    /// Starts the lane's thread.
    pub(crate) fn start() -> std::io::Result<ObserverLane> {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("observers")
            .on_thread_start(lower_priority)
            .enable_all()
            .build()?;
        let handle = runtime.handle().clone();
        Ok(ObserverLane {
            runtime: Some(runtime),
            handle,
        })
    }

    /// Where observers' writers are spawned.
    pub(crate) fn handle(&self) -> &tokio::runtime::Handle {
        &self.handle
    }
}

impl Drop for ObserverLane {
    fn drop(&mut self) {
        if let Some(rt) = self.runtime.take() {
            rt.shutdown_background();
        }
    }
}

/// Lowers the calling thread's scheduling priority to [`NICE`]; logs (once) what it got.
fn lower_priority() {
    static LOGGED: AtomicBool = AtomicBool::new(false);
    #[cfg(target_os = "linux")]
    let got = {
        // SAFETY: gettid takes no arguments; setpriority takes plain integers. On Linux the
        // nice value is per thread, and a thread id names just this thread.
        let r = unsafe {
            let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
            libc::setpriority(libc::PRIO_PROCESS, tid, NICE)
        };
        if r == 0 {
            Ok(())
        } else {
            Err(std::io::Error::last_os_error())
        }
    };
    #[cfg(not(target_os = "linux"))]
    let got: std::io::Result<()> = Err(std::io::Error::other("only lowered on Linux"));
    if !LOGGED.swap(true, Ordering::Relaxed) {
        match got {
            Ok(()) => tracing::debug!("observers' writers run at nice {NICE}"),
            Err(e) => tracing::info!(
                "observers' writers run at the default priority (nice {NICE} refused: {e})"
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_tasks_and_shuts_down_from_async_code() {
        let lane = ObserverLane::start().expect("lane");
        let main = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .expect("runtime");
        main.block_on(async move {
            let thread = lane
                .handle()
                .spawn(async { std::thread::current().name().map(str::to_owned) })
                .await
                .expect("task");
            assert_eq!(thread.as_deref(), Some("observers"));
            // Dropped inside async code: a plain Runtime would panic here.
            drop(lane);
        });
    }
}
