//! The load test's results: one record per phase with its ratios to the quiet phase, printed
//! as a Markdown table with notes, or as JSON.

use super::probe::{ServerInfo, Window};
use super::process::Machine;
use super::{Ctx, LoadtestArgs, Measured, Outcome, Phase};
use crate::protocol::state::LoopPriority;
use serde::Serialize;
use serde_json::{Map, Value};
use std::collections::BTreeMap;
use std::fmt::Write;

/// `state.loop` fields whose meaning the tool knows; any other numeric field (lateness
/// figures, say) is reported by its largest value during the phase.
const KNOWN_LOOP_FIELDS: [&str; 5] = [
    "rate_hz",
    "ticks",
    "overruns",
    "max_tick_ms",
    "last_tick_ms",
];

/// The whole run.
#[derive(Debug, Serialize)]
pub(super) struct Report {
    tool: &'static str,
    version: &'static str,
    url: String,
    pid: u32,
    machine: Machine,
    settings: Settings,
    server: ServerInfo,
    /// The scheduling this tool's machine sleeper got.
    sleeper: LoopPriority,
    phases: Vec<PhaseReport>,
    /// Why the run stopped early, if it did.
    pub(super) interrupted: Option<String>,
}

#[derive(Debug, Serialize)]
struct Settings {
    phase_secs: f64,
    observers: usize,
    flooders: usize,
    slowloris: usize,
    max_rss_mb: f64,
}

/// Round trips of one phase, milliseconds.
#[derive(Clone, Copy, Debug, Serialize)]
pub(super) struct Rtt {
    p50: f64,
    p99: f64,
    max: f64,
    n: usize,
}

/// A phase's figures over the quiet phase's.
#[derive(Debug, Default, Serialize)]
struct Ratios {
    rtt_p50: Option<f64>,
    rtt_p99: Option<f64>,
    state_rate: Option<f64>,
    rss: Option<f64>,
    cpu: Option<f64>,
}

/// One phase.
#[derive(Debug, Serialize)]
pub(super) struct PhaseReport {
    phase: &'static str,
    secs: f64,
    rtt_ms: Option<Rtt>,
    pings: u64,
    pongs: usize,
    /// States the probe received per second.
    state_rate_hz: Option<f64>,
    states: u64,
    /// States the probe never got (gaps in `seq`).
    states_missed: u64,
    commands_sent: u64,
    overruns: Option<u64>,
    /// Ticks an idle real-time sleeper in this tool missed at the loop's rate: the machine's.
    machine_missed: u64,
    ticks: Option<u64>,
    tick_rate_hz: Option<f64>,
    /// The largest value of every numeric `state.loop` field during the phase.
    loop_max: BTreeMap<String, f64>,
    loop_end: Option<Map<String, Value>>,
    watchdog_states: u64,
    motion_states: u64,
    /// The server's resident memory: its peak during the phase, and at both ends, MiB.
    rss_mb: Option<f64>,
    rss_start_mb: Option<f64>,
    rss_end_mb: Option<f64>,
    /// The server's CPU time over the phase, % of one core.
    cpu_pct: Option<f64>,
    /// This tool's own CPU time over the phase, % of one core.
    tool_cpu_pct: Option<f64>,
    ratios: Ratios,
    probe_errors: BTreeMap<String, u64>,
    probe_events: Vec<String>,
    notes: Vec<String>,
    details: Map<String, Value>,
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let rank = ((p * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[rank - 1]
}

fn counter(stats: Option<&Map<String, Value>>, name: &str) -> Option<u64> {
    stats.and_then(|s| s.get(name)).and_then(Value::as_u64)
}

impl PhaseReport {
    pub(super) fn new(
        phase: Phase,
        mut m: Measured,
        outcome: Outcome,
        server: &ServerInfo,
    ) -> PhaseReport {
        let Window {
            mut rtt_ms,
            pings,
            commands,
            states,
            missed,
            watchdog_states,
            motion_states,
            loop_max,
            loop_start,
            loop_end,
            errors,
            events,
            ..
        } = std::mem::take(&mut m.window);
        rtt_ms.sort_by(f64::total_cmp);
        let rtt = (!rtt_ms.is_empty()).then(|| Rtt {
            p50: percentile(&rtt_ms, 0.5),
            p99: percentile(&rtt_ms, 0.99),
            max: rtt_ms.last().copied().unwrap_or(0.0),
            n: rtt_ms.len(),
        });
        let delta = |name| {
            Some(
                counter(loop_end.as_ref(), name)?
                    .saturating_sub(counter(loop_start.as_ref(), name)?),
            )
        };
        let ticks = delta("ticks");
        let longest = |stats: Option<&Map<String, Value>>| {
            stats
                .and_then(|s| s.get("max_tick_ms"))
                .and_then(Value::as_f64)
        };
        let mut notes = outcome.notes;
        if let (Some(before), Some(after)) =
            (longest(loop_start.as_ref()), longest(loop_end.as_ref()))
            && after > before
        {
            notes.push(format!(
                "the longest tick so far rose from {before:.2} to {after:.2} ms"
            ));
        }
        let secs = m.secs.max(1e-9);
        let mut report = PhaseReport {
            phase: phase.name(),
            secs: m.secs,
            rtt_ms: rtt,
            pings,
            pongs: rtt_ms.len(),
            state_rate_hz: (states > 0).then(|| states as f64 / secs),
            states,
            states_missed: missed,
            commands_sent: commands,
            overruns: delta("overruns"),
            machine_missed: m.machine_missed,
            ticks,
            tick_rate_hz: ticks.map(|t| t as f64 / secs),
            loop_max,
            loop_end,
            watchdog_states,
            motion_states,
            rss_mb: m.rss_peak_mb,
            rss_start_mb: m.rss_start_mb,
            rss_end_mb: m.rss_end_mb,
            cpu_pct: m.cpu_pct,
            tool_cpu_pct: m.tool_cpu_pct,
            ratios: Ratios::default(),
            probe_errors: errors,
            probe_events: events,
            notes,
            details: outcome.details,
        };
        report.general_notes(&m, server);
        report
    }

    /// Notes every phase gets when they apply.
    fn general_notes(&mut self, m: &Measured, server: &ServerInfo) {
        let mut notes = Vec::new();
        if self.rtt_ms.is_none() {
            notes.push("no pong came back to the probe".to_string());
        }
        let lost = self.pings.saturating_sub(self.pongs as u64);
        if lost > 2 {
            notes.push(format!(
                "{lost} of the probe's {} pings got no pong",
                self.pings
            ));
        }
        if self.states_missed > 0 {
            notes.push(format!(
                "the probe missed {} states (gaps in seq)",
                self.states_missed
            ));
        }
        if let (Some(rate), Some(expected)) = (self.state_rate_hz, server.broadcast_hz)
            && rate < 0.9 * expected
        {
            notes.push(format!(
                "the probe received {rate:.1} states/s of the {expected} the server broadcasts"
            ));
        }
        if let (Some(rate), Some(expected)) = (self.tick_rate_hz, server.loop_rate_hz)
            && rate < 0.95 * expected
        {
            notes.push(format!("the loop ran {rate:.0} ticks/s of {expected}"));
        }
        if self.watchdog_states > 0 && self.states > 0 {
            notes.push(format!(
                "the watchdog was tripped in {:.1} % of the probe's states",
                100.0 * self.watchdog_states as f64 / self.states as f64
            ));
        }
        if self.motion_states > 0 {
            notes.push(format!(
                "motion was active in {} states (not from this tool: someone else operates?)",
                self.motion_states
            ));
        }
        for (name, max) in &self.loop_max {
            if !KNOWN_LOOP_FIELDS.contains(&name.as_str()) {
                notes.push(format!("loop.{name} up to {}", num(*max)));
            }
        }
        if let (Some(start), Some(peak)) = (m.rss_start_mb, m.rss_peak_mb)
            && peak - start > 10.0
        {
            notes.push(format!(
                "the server's RSS grew from {start:.0} to {peak:.0} MB in {:.1} s ({:.0} MB/s), {} MB at the phase's end (before its clients closed)",
                m.rss_peak_at,
                (peak - start) / m.rss_peak_at.max(0.1),
                m.rss_end_mb.map_or("?".to_string(), |e| format!("{e:.0}"))
            ));
        }
        if !self.probe_errors.is_empty() {
            notes.push(format!(
                "the probe got errors: {}",
                counts(&self.probe_errors)
            ));
        }
        notes.extend(self.probe_events.iter().cloned());
        if let Some(own) = self.tool_cpu_pct {
            notes.push(format!("this tool used {own:.0} % of a core"));
        }
        self.notes.extend(notes);
    }
}

/// `a ×2, b ×1`.
pub(super) fn counts<K: std::fmt::Display, V: std::fmt::Display>(map: &BTreeMap<K, V>) -> String {
    map.iter()
        .map(|(k, v)| format!("{k} ×{v}"))
        .collect::<Vec<_>>()
        .join(", ")
}

fn ratio(value: Option<f64>, quiet: Option<f64>) -> Option<f64> {
    match (value, quiet) {
        (Some(v), Some(q)) if q > 0.0 => Some(v / q),
        _ => None,
    }
}

/// A figure with three significant digits or so.
fn num(x: f64) -> String {
    if x.abs() >= 100.0 {
        format!("{x:.0}")
    } else if x.abs() >= 10.0 {
        format!("{x:.1}")
    } else {
        format!("{x:.2}")
    }
}

fn with_ratio(value: Option<f64>, r: Option<f64>) -> String {
    match (value, r) {
        (Some(v), Some(r)) => format!("{} (×{r:.2})", num(v)),
        (Some(v), None) => num(v),
        (None, _) => "–".to_string(),
    }
}

impl Report {
    pub(super) fn new(args: &LoadtestArgs, ctx: &Ctx, server: ServerInfo) -> Report {
        Report {
            tool: "coop-teleop loadtest",
            version: env!("CARGO_PKG_VERSION"),
            url: args.url.clone(),
            pid: ctx.process.pid,
            machine: Machine::here(),
            settings: Settings {
                phase_secs: args.phase_secs,
                observers: args.observers,
                flooders: args.flooders,
                slowloris: args.slowloris,
                max_rss_mb: args.max_rss_mb,
            },
            server,
            sleeper: ctx.sleeper.priority,
            phases: Vec::new(),
            interrupted: None,
        }
    }

    /// Takes the phases and works out their ratios to the quiet phase.
    pub(super) fn finish(&mut self, mut phases: Vec<PhaseReport>) {
        let quiet = phases
            .iter()
            .find(|p| p.phase == Phase::Quiet.name())
            .map(|q| {
                (
                    q.rtt_ms.map(|r| r.p50),
                    q.rtt_ms.map(|r| r.p99),
                    q.state_rate_hz,
                    q.rss_mb,
                    q.cpu_pct,
                )
            });
        if let Some((p50, p99, rate, rss, cpu)) = quiet {
            for p in &mut phases {
                p.ratios = Ratios {
                    rtt_p50: ratio(p.rtt_ms.map(|r| r.p50), p50),
                    rtt_p99: ratio(p.rtt_ms.map(|r| r.p99), p99),
                    state_rate: ratio(p.state_rate_hz, rate),
                    rss: ratio(p.rss_mb, rss),
                    cpu: ratio(p.cpu_pct, cpu),
                };
            }
        }
        self.phases = phases;
    }

    /// The human report: a header, the Markdown table, the notes.
    pub(super) fn table(&self) -> String {
        let mut out = String::new();
        let s = &self.settings;
        let _ = writeln!(
            out,
            "coop-teleop loadtest of {} (pid {}), {} UTC",
            self.url, self.pid, self.machine.date_utc
        );
        let _ = writeln!(
            out,
            "machine: {} cores, {}; phases of {} s; {} observers, {} flooders, {} slowloris connections",
            self.machine.nproc,
            self.machine.cpu_model,
            s.phase_secs,
            s.observers,
            s.flooders,
            s.slowloris
        );
        let opt = |x: Option<f64>| x.map_or("?".to_string(), |x| format!("{x}"));
        let _ = writeln!(
            out,
            "server: loop {} Hz, states {} Hz, commands {} Hz\n",
            opt(self.server.loop_rate_hz),
            opt(self.server.broadcast_hz),
            self.server.command_rate_hz
        );
        let header = [
            "phase",
            "RTT p50 ms",
            "RTT p99 ms",
            "RTT max ms",
            "states/s",
            "overruns",
            "machine missed",
            "RSS MB",
            "CPU %",
        ];
        let rows: Vec<[String; 9]> = self
            .phases
            .iter()
            .map(|p| {
                let r = &p.ratios;
                [
                    p.phase.to_string(),
                    with_ratio(p.rtt_ms.map(|x| x.p50), r.rtt_p50),
                    with_ratio(p.rtt_ms.map(|x| x.p99), r.rtt_p99),
                    with_ratio(p.rtt_ms.map(|x| x.max), None),
                    with_ratio(p.state_rate_hz, r.state_rate),
                    p.overruns.map_or("–".to_string(), |o| o.to_string()),
                    p.machine_missed.to_string(),
                    with_ratio(p.rss_mb, r.rss),
                    with_ratio(p.cpu_pct, r.cpu),
                ]
            })
            .collect();
        let mut widths = header.map(str::len);
        for row in &rows {
            for (w, cell) in widths.iter_mut().zip(row) {
                *w = (*w).max(cell.chars().count());
            }
        }
        let line = |cells: &[String]| {
            let padded: Vec<String> = cells
                .iter()
                .zip(widths)
                .map(|(c, w)| format!("{c}{}", " ".repeat(w - c.chars().count())))
                .collect();
            format!("| {} |\n", padded.join(" | "))
        };
        out.push_str(&line(&header.map(String::from)));
        let rule: Vec<String> = widths.iter().map(|w| "-".repeat(*w)).collect();
        out.push_str(&format!("|-{}-|\n", rule.join("-|-")));
        for row in &rows {
            out.push_str(&line(row));
        }
        let _ = write!(
            out,
            "\nRTT: the operator probe's ping round trip; states/s: states it received; overruns: ticks the loop missed during the phase; machine missed: ticks an idle sleeper in this tool ({}) missed at the loop's rate meanwhile, what the machine itself missed; RSS: the server's peak resident memory; CPU: the server's, % of one core; (×N): over the quiet phase.\n\nNotes:\n",
            self.sleeper.detail
        );
        for p in &self.phases {
            let _ = writeln!(out, "- {}: {}.", p.phase, p.notes.join("; "));
        }
        if let Some(why) = &self.interrupted {
            let _ = writeln!(out, "\nThe run stopped early: {why}.");
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_and_ratios() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(percentile(&v, 0.5), 50.0);
        assert_eq!(percentile(&v, 0.99), 99.0);
        assert_eq!(percentile(&[3.0], 0.99), 3.0);
        assert_eq!(ratio(Some(3.0), Some(2.0)), Some(1.5));
        assert_eq!(ratio(Some(3.0), Some(0.0)), None);
        assert_eq!(with_ratio(Some(0.4215), Some(1.0)), "0.42 (×1.00)");
        assert_eq!(with_ratio(None, None), "–");
    }
}
