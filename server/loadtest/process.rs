//! The console's process seen through `/proc` (Linux): its resident memory, its CPU time, the
//! process that listens on a port, and the machine the figures come from.

use anyhow::bail;
use std::collections::BTreeSet;
use std::path::Path;

/// Clock ticks per second of `/proc/*/stat` times (`USER_HZ`, 100 on every mainstream Linux).
const CLK_TCK: f64 = 100.0;

/// A process whose memory and CPU time are read from `/proc/PID`.
#[derive(Clone, Copy, Debug)]
pub(super) struct Process {
    pub(super) pid: u32,
}

impl Process {
    /// Resident memory, MiB (`VmRSS` of `/proc/PID/status`); `None` once the process is gone.
    pub(super) fn rss_mb(self) -> Option<f64> {
        let status = std::fs::read_to_string(format!("/proc/{}/status", self.pid)).ok()?;
        vm_rss_kb(&status).map(|kb| kb as f64 / 1024.0)
    }

    /// User plus system CPU time so far, seconds; `None` once the process is gone.
    pub(super) fn cpu_s(self) -> Option<f64> {
        cpu_s_of(&format!("/proc/{}/stat", self.pid))
    }

    /// The process still exists (and is not a zombie).
    pub(super) fn alive(self) -> bool {
        std::fs::read_to_string(format!("/proc/{}/stat", self.pid))
            .ok()
            .and_then(|stat| stat_fields(&stat).and_then(|f| f.first().map(|s| *s != "Z")))
            .unwrap_or(false)
    }
}

/// This tool's own CPU time so far, seconds.
pub(super) fn own_cpu_s() -> Option<f64> {
    cpu_s_of("/proc/self/stat")
}

fn cpu_s_of(path: &str) -> Option<f64> {
    let stat = std::fs::read_to_string(path).ok()?;
    let fields = stat_fields(&stat)?;
    // Fields 14 and 15 of proc(5) (utime, stime); the list starts at field 3 (state).
    let utime: u64 = fields.get(11)?.parse().ok()?;
    let stime: u64 = fields.get(12)?.parse().ok()?;
    Some((utime + stime) as f64 / CLK_TCK)
}

/// The fields of `/proc/PID/stat` after the command name (which may hold spaces and parens).
fn stat_fields(stat: &str) -> Option<Vec<&str>> {
    let (_, rest) = stat.rsplit_once(')')?;
    Some(rest.split_whitespace().collect())
}

fn vm_rss_kb(status: &str) -> Option<u64> {
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|n| n.parse().ok())
}

/// The one process that has a TCP socket listening on `port` open: the listening sockets'
/// inodes from `/proc/net/tcp{,6}`, then the process whose `/proc/PID/fd/*` links to one.
/// Processes this user may not inspect are skipped; none or several found is an error that
/// asks for `--pid`.
pub(super) fn find_listener(port: u16) -> anyhow::Result<Process> {
    let mut inodes = BTreeSet::new();
    for table in ["/proc/net/tcp", "/proc/net/tcp6"] {
        if let Ok(text) = std::fs::read_to_string(table) {
            inodes.extend(listening_inodes(&text, port));
        }
    }
    if inodes.is_empty() {
        bail!(
            "no socket on this machine listens on port {port} (is the console remote?): give --pid"
        );
    }
    let links: BTreeSet<String> = inodes.iter().map(|i| format!("socket:[{i}]")).collect();
    let own = std::process::id();
    let mut pids = BTreeSet::new();
    let Ok(procs) = std::fs::read_dir("/proc") else {
        bail!("cannot read /proc: give --pid");
    };
    for entry in procs.flatten() {
        let Some(pid) = entry
            .file_name()
            .to_str()
            .and_then(|n| n.parse::<u32>().ok())
        else {
            continue;
        };
        if pid == own {
            continue;
        }
        if holds_any(&entry.path().join("fd"), &links) {
            pids.insert(pid);
        }
    }
    match pids.len() {
        1 => pids
            .into_iter()
            .next()
            .map(|pid| Process { pid })
            .ok_or_else(|| anyhow::anyhow!("no process found")),
        0 => bail!(
            "a socket listens on port {port} but no process this user may inspect holds it: give --pid"
        ),
        _ => bail!(
            "several processes hold the socket listening on port {port} ({pids:?}): give --pid"
        ),
    }
}

fn holds_any(fd_dir: &Path, links: &BTreeSet<String>) -> bool {
    let Ok(fds) = std::fs::read_dir(fd_dir) else {
        return false;
    };
    fds.flatten().any(|fd| {
        std::fs::read_link(fd.path())
            .map(|target| links.contains(target.to_string_lossy().as_ref()))
            .unwrap_or(false)
    })
}

/// Inodes of the sockets in LISTEN state (`0A`) on `port` in a `/proc/net/tcp` table.
fn listening_inodes(table: &str, port: u16) -> Vec<u64> {
    table
        .lines()
        .skip(1)
        .filter_map(|line| {
            let cols: Vec<&str> = line.split_whitespace().collect();
            let local_port = cols.get(1)?.rsplit_once(':')?.1;
            let listening = *cols.get(3)? == "0A";
            let inode: u64 = cols.get(9)?.parse().ok()?;
            (listening && u16::from_str_radix(local_port, 16).ok()? == port && inode != 0)
                .then_some(inode)
        })
        .collect()
}

/// Where the figures come from: cores and CPU model, and the date (UTC).
#[derive(Clone, Debug, serde::Serialize)]
pub(super) struct Machine {
    pub(super) nproc: usize,
    pub(super) cpu_model: String,
    pub(super) date_utc: String,
}

impl Machine {
    pub(super) fn here() -> Machine {
        let cpu_model = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|info| {
                info.lines()
                    .find_map(|l| l.strip_prefix("model name"))
                    .and_then(|v| v.split_once(':'))
                    .map(|(_, m)| m.trim().to_string())
            })
            .unwrap_or_else(|| "unknown".to_string());
        Machine {
            nproc: std::thread::available_parallelism().map_or(1, |n| n.get()),
            cpu_model,
            date_utc: utc_now(),
        }
    }
}

/// `YYYY-MM-DD HH:MM` UTC, now.
fn utc_now() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let days = (secs / 86_400) as i64;
    let (y, m, d) = civil_from_days(days);
    let rem = secs % 86_400;
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02}",
        rem / 3600,
        rem % 3600 / 60
    )
}

/// The proleptic Gregorian date of a day count since 1970-01-01 (H. Hinnant's algorithm).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = (if mp < 10 { mp + 3 } else { mp - 9 }) as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_proc_files() {
        let stat = "1234 (coop (te) leop) S 1 2 3 4 5 6 7 8 9 10 250 50 0 0 20 0 9 0 100";
        let fields = stat_fields(stat).expect("fields");
        assert_eq!(fields[0], "S");
        assert_eq!(fields[11], "250");
        assert_eq!(fields[12], "50");
        assert_eq!(
            vm_rss_kb("Name:\tx\nVmPeak:\t 10 kB\nVmRSS:\t   20480 kB\n"),
            Some(20480)
        );
        let table = "  sl  local_address rem_address   st tx_queue rx_queue tr tm->when retrnsmt   uid  timeout inode\n   0: 0100007F:1F90 00000000:0000 0A 00000000:00000000 00:00000000 00000000     0        0 4242 1 0\n   1: 0100007F:1F90 0100007F:D2F0 01 00000000:00000000 00:00000000 00000000     0        0 4343 1 0\n";
        assert_eq!(listening_inodes(table, 8080), vec![4242]);
        assert!(listening_inodes(table, 8081).is_empty());
    }

    #[test]
    fn dates() {
        assert_eq!(civil_from_days(0), (1970, 1, 1));
        assert_eq!(civil_from_days(19_723), (2024, 1, 1));
        assert_eq!(civil_from_days(11_016), (2000, 2, 29));
    }

    #[test]
    fn finds_its_own_listener() {
        let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
        let port = listener.local_addr().expect("addr").port();
        // This process is skipped on purpose (the tool never measures itself), so nothing else
        // holds the socket: the error must say so rather than pick a wrong process.
        let err = find_listener(port).expect_err("only this process holds it");
        assert!(err.to_string().contains("--pid"), "{err}");
    }
}
