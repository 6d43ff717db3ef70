//! How a base responds to velocity commands, and where it will be if it is told to stop.
//!
//! A real base does not move at the velocity it is sent: the command arrives after a transport
//! delay `d`, the velocity then follows it with a first-order lag `τ` (no faster than the
//! base's acceleration limit), and the speed it reaches may differ from the command by a
//! fraction (its speed error, bounded by `speed_tolerance`). Legged bases also sway sideways with
//! their gait. [`BaseDynamics`] holds these parameters (from `[unit.base.dynamics]`, see the
//! README); [`CommandLog`] remembers the commands still in flight; [`coast`] integrates the model
//! forward: the controller's prediction of every base's motion ("if every base were told to
//! stop after this tick, where would it come to rest, and along which path?") is made of it.
//!
//! The speed error is identified online: [`CommandLog::learn`] compares the velocity the pose
//! filter measures with the model's nominal one and keeps, per axis, the ratio (a slowly
//! forgetting least-squares fit, pulled towards 1 where there is little motion to learn from).
//! Every velocity the log gives includes it, so the predictions, the filter and the followers'
//! feed-forward all know that this base runs 7 % fast.
//!
//! Everything here is planar and in the base's own frame (forward, lateral, yaw rate), like the
//! commands.

use crate::geometry::{BaseVelocity, Planar};
use std::collections::VecDeque;

/// A base's response to its velocity commands (`[unit.base.dynamics]`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BaseDynamics {
    /// Transport delay of a command, seconds.
    pub delay: f64,
    /// First-order lag of the velocity behind the (delayed) command, seconds.
    pub time_constant: f64,
    /// Largest fraction by which the achieved speed may exceed the command.
    pub speed_tolerance: f64,
    /// Amplitude of the sideways gait sway when walking at full speed, metres.
    pub sway: f64,
    /// Gait frequency, Hz (for the sway's speed).
    pub gait_hz: f64,
    /// Largest acceleration per axis (forward, lateral, yaw) the console commands.
    pub max_accel: BaseVelocity,
    /// The base's own deceleration limit, if its driver has one: it then brakes no faster
    /// than this, whatever its lag would do. `None`: it brakes with its lag alone.
    pub max_decel: Option<BaseVelocity>,
    /// Largest velocity per axis (the speed at which the sway reaches its amplitude).
    pub max_velocity: BaseVelocity,
}

impl BaseDynamics {
    /// An ideal base: no delay, an instant response, no speed error, no sway.
    pub fn ideal(max_velocity: BaseVelocity, max_accel: BaseVelocity) -> Self {
        let max_decel = None;
        BaseDynamics {
            delay: 0.0,
            time_constant: 0.0,
            speed_tolerance: 0.0,
            sway: 0.0,
            gait_hz: 0.0,
            max_accel,
            max_decel,
            max_velocity,
        }
    }

    /// How long the model needs to come (nearly) to rest from full speed after a stop command:
    /// the delay plus five time constants, or the time the acceleration limit needs, whichever
    /// is longer. The horizon of every prediction.
    pub fn settle_time(&self) -> f64 {
        let by_accel = match self.max_decel {
            Some(decel) => self
                .max_velocity
                .to_array()
                .iter()
                .zip(decel.to_array())
                .filter(|(v, _)| **v > 0.0)
                .map(|(v, a)| if a > 0.0 { v / a } else { 0.0 })
                .fold(0.0, f64::max),
            None => 0.0,
        };
        self.delay + (5.0 * self.time_constant).max(by_accel)
    }

    /// The sway amplitude (metres) while moving at body velocity `v`: it grows with speed.
    pub fn sway_at(&self, v: BaseVelocity) -> f64 {
        if self.sway <= 0.0 {
            return 0.0;
        }
        let max = self.max_velocity.forward.max(self.max_velocity.lateral);
        let speed = v.forward.hypot(v.lateral);
        if max > 0.0 {
            self.sway * (speed / max).min(1.0)
        } else {
            0.0
        }
    }

    /// The sway's peak sideways speed (m/s) while moving at body velocity `v`.
    pub fn sway_speed_at(&self, v: BaseVelocity) -> f64 {
        self.sway_at(v) * 2.0 * std::f64::consts::PI * self.gait_hz
    }

    /// One model step of length `h`: the velocity moves towards `command` (already delayed)
    /// with the lag; braking no faster than the base's own deceleration limit, if it has one.
    pub fn respond(&self, velocity: BaseVelocity, command: BaseVelocity, h: f64) -> BaseVelocity {
        let k = if self.time_constant > 0.0 {
            1.0 - (-h / self.time_constant).exp()
        } else {
            1.0
        };
        self.respond_with(velocity, command, h, k)
    }

    /// [`Self::respond`] with the lag's step factor `k = 1 − exp(−h/τ)` given.
    pub fn respond_with(
        &self,
        velocity: BaseVelocity,
        command: BaseVelocity,
        h: f64,
        k: f64,
    ) -> BaseVelocity {
        let (v, c) = (velocity.to_array(), command.to_array());
        let decel = self.max_decel.map(|d| d.to_array());
        let mut out = [0.0; 3];
        for i in 0..3 {
            let mut dv = (c[i] - v[i]) * k;
            let braking = v[i] * dv < 0.0;
            if let (true, Some(d)) = (braking, decel)
                && d[i] > 0.0
            {
                dv = dv.clamp(-d[i] * h, d[i] * h);
            }
            out[i] = v[i] + dv;
        }
        BaseVelocity::from_array(out)
    }
}

/// The commands sent to one base, newest last, kept for as long as they can still be in flight
/// (the delay) plus the one in force before them.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct CommandLog {
    /// `(sent at, command)`, oldest first.
    sent: VecDeque<(f64, BaseVelocity)>,
    /// The model's velocity of the base at `at`.
    velocity: BaseVelocity,
    at: Option<f64>,
    /// The model's velocity at each record, oldest first, for the last [`HISTORY`] seconds.
    history: VecDeque<(f64, BaseVelocity)>,
    /// Per axis: the least-squares sums of the speed-gain fit, `(Σ measured·nominal, Σ nominal²)`.
    fit: [(f64, f64); 3],
    /// Per axis: the identified ratio of the achieved to the commanded speed.
    gain: [f64; 3],
}

/// How fast the speed-gain fit forgets, seconds.
pub(crate) const GAIN_MEMORY_S: f64 = 1.5;
/// Weight of the prior (gain 1) in the fit: as much as this many seconds of motion at 0.1 m/s.
const GAIN_PRIOR: f64 = 0.01 * 0.2;
/// An axis learns its gain only while its model velocity changed by less than
/// `STEADY_ACCEL * STEADY_S` over the last `STEADY_S` seconds.
const STEADY_S: f64 = 0.05;
const STEADY_ACCEL: f64 = 0.3;
/// The smallest uncertainty the identified gain is given, fraction.
const GAIN_FLOOR: f64 = 0.02;

impl Default for CommandLog {
    fn default() -> Self {
        CommandLog {
            sent: VecDeque::new(),
            velocity: BaseVelocity::ZERO,
            at: None,
            history: VecDeque::new(),
            fit: [(0.0, 0.0); 3],
            gain: [1.0; 3],
        }
    }
}

/// How far back the model's velocity is remembered, seconds (longer than any localisation
/// latency the pose filter compensates).
pub(crate) const HISTORY: f64 = 1.0;

impl CommandLog {
    /// Records the command sent at `now` and advances the model velocity to `now`.
    pub(crate) fn record(&mut self, dynamics: &BaseDynamics, now: f64, command: BaseVelocity) {
        self.velocity = self.nominal_at(dynamics, now);
        self.at = Some(now);
        self.history.push_back((now, self.velocity));
        while self
            .history
            .front()
            .is_some_and(|(t, _)| *t < now - HISTORY)
            || self.history.len() > 8192
        {
            self.history.pop_front();
        }
        self.sent.push_back((now, command));
        // Keep the command in force `delay` ago and everything after it.
        let horizon = now - dynamics.delay;
        while self.sent.len() > 1 && self.sent[1].0 <= horizon {
            self.sent.pop_front();
        }
        // A bound on memory however the delay and rate are set.
        while self.sent.len() > 4096 {
            self.sent.pop_front();
        }
    }

    /// The command in force at the base at time `t`: the one sent at or before `t - delay`.
    /// Commands sent from `now` on are not in the log: `future` gives them (by send time).
    /// Without `now`, the last command sent stays in force (the base holds its last command).
    fn in_force(
        &self,
        dynamics: &BaseDynamics,
        t: f64,
        now: Option<f64>,
        future: &impl Fn(f64) -> BaseVelocity,
    ) -> BaseVelocity {
        let sent = t - dynamics.delay;
        if now.is_some_and(|now| sent >= now - 1e-12) {
            return future(sent);
        }
        self.sent
            .iter()
            .rev()
            .find(|(at, _)| *at <= sent + 1e-12)
            .map_or(BaseVelocity::ZERO, |(_, c)| *c)
    }

    /// The model's velocity of the base at `t` (no earlier than the last record), if nothing
    /// but the recorded commands acts on it; the identified speed gain applied.
    pub(crate) fn velocity_at(&self, dynamics: &BaseDynamics, t: f64) -> BaseVelocity {
        self.gained(self.nominal_at(dynamics, t))
    }

    /// `v` with the identified speed gain applied.
    pub(crate) fn gained(&self, v: BaseVelocity) -> BaseVelocity {
        BaseVelocity::from_array([0, 1, 2].map(|i| v.to_array()[i] * self.gain[i]))
    }

    /// The identified ratio of achieved to commanded speed, per axis (forward, lateral, yaw).
    pub(crate) fn gain(&self) -> [f64; 3] {
        self.gain
    }

    /// How far the achieved speed may still be from the model's, per axis: the a priori
    /// `tolerance` while little has been learnt, shrinking to 2 % as the fit gathers motion.
    pub(crate) fn gain_uncertainty(&self, tolerance: f64) -> [f64; 3] {
        self.fit.map(|(_, den)| {
            let prior = GAIN_PRIOR / (den + GAIN_PRIOR);
            (tolerance * prior).max(GAIN_FLOOR.min(tolerance))
        })
    }

    /// Takes in the body velocity the localisation measured at `t`: refines the speed gain of
    /// every axis the base was moving on. `dt` is the time this sample stands for; gains stay
    /// within `1 ± 3 speed_tolerance`.
    pub(crate) fn learn(
        &mut self,
        dynamics: &BaseDynamics,
        t: f64,
        measured: BaseVelocity,
        dt: f64,
    ) {
        let nominal = self.nominal_model(dynamics, t).to_array();
        // While the model accelerates, the measured velocity lags it: those moments would bias
        // the fit, so an axis learns only while its model velocity is steady.
        let before = self.nominal_model(dynamics, t - STEADY_S).to_array();
        let measured = measured.to_array();
        let forget = (-dt / GAIN_MEMORY_S).exp();
        let span = 3.0 * dynamics.speed_tolerance.max(0.02);
        for i in 0..3 {
            if (nominal[i] - before[i]).abs() > STEADY_ACCEL * STEADY_S {
                continue;
            }
            let (num, den) = self.fit[i];
            let num = forget * num + measured[i] * nominal[i] * dt;
            let den = forget * den + nominal[i] * nominal[i] * dt;
            self.fit[i] = (num, den);
            let g = (num + GAIN_PRIOR) / (den + GAIN_PRIOR);
            self.gain[i] = if g.is_finite() {
                g.clamp(1.0 - span, 1.0 + span)
            } else {
                1.0
            };
        }
    }

    /// The model's nominal velocity (no gain) at `t` (no earlier than the last record).
    fn nominal_at(&self, dynamics: &BaseDynamics, t: f64) -> BaseVelocity {
        let Some(from) = self.at else {
            return self.velocity;
        };
        let mut v = self.velocity;
        let mut s = from;
        let none = |_| BaseVelocity::ZERO;
        while s < t - 1e-12 {
            let h = (t - s).min(MODEL_STEP);
            v = dynamics.respond(v, self.in_force(dynamics, s + h, None, &none), h);
            s += h;
        }
        v
    }

    /// The model's velocity at any time `t`: interpolated from the history before the last
    /// record (the oldest known before that), integrated forward after it; gain applied.
    pub(crate) fn model_velocity(&self, dynamics: &BaseDynamics, t: f64) -> BaseVelocity {
        self.gained(self.nominal_model(dynamics, t))
    }

    fn nominal_model(&self, dynamics: &BaseDynamics, t: f64) -> BaseVelocity {
        match self.at {
            Some(at) if t < at => {
                let i = self.history.partition_point(|(s, _)| *s <= t);
                match (
                    i.checked_sub(1).map(|k| self.history[k]),
                    self.history.get(i).copied(),
                ) {
                    (Some((t0, v0)), Some((t1, v1))) if t1 > t0 => {
                        let f = (t - t0) / (t1 - t0);
                        BaseVelocity::from_array(
                            [0, 1, 2].map(|k| {
                                v0.to_array()[k] + f * (v1.to_array()[k] - v0.to_array()[k])
                            }),
                        )
                    }
                    (Some((_, v)), _) | (None, Some((_, v))) => v,
                    (None, None) => self.velocity,
                }
            }
            _ => self.nominal_at(dynamics, t),
        }
    }

    /// The last command sent.
    pub(crate) fn last(&self) -> BaseVelocity {
        self.sent.back().map_or(BaseVelocity::ZERO, |(_, c)| *c)
    }
}

/// Integration step of the model, seconds.
pub(crate) const MODEL_STEP: f64 = 0.005;
/// Integration step of the stopping predictions, seconds (their paths are sampled every 20 ms;
/// the lag is integrated exactly per step).
pub(crate) const PATH_STEP: f64 = 0.01;

/// One point of a predicted path: time from now, pose change since now (in the base's frame at
/// now), velocity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct PathPoint {
    /// Seconds from now.
    pub t: f64,
    /// Where the base is relative to its pose now.
    pub now_from_base: Planar,
    /// Its body velocity then.
    pub velocity: BaseVelocity,
}

/// Predicts a base's path from `now`: it moves at its model velocity now, the commands of `log`
/// still in flight arrive, then `command` is sent every tick for `hold` seconds, then zero.
/// Writes the points at `t = 0, sample, 2 sample, …` up to `horizon` into `out` (so paths of
/// several bases line up by index); once the base has come to rest the path ends early, and a
/// reader takes its last point for every later time. Returns the number of points.
#[allow(clippy::too_many_arguments)]
pub(crate) fn coast(
    dynamics: &BaseDynamics,
    log: &CommandLog,
    now: f64,
    command: BaseVelocity,
    hold: f64,
    sample: f64,
    horizon: f64,
    out: &mut Vec<PathPoint>,
) -> usize {
    out.clear();
    let future = |sent: f64| {
        if sent < now + hold {
            command
        } else {
            BaseVelocity::ZERO
        }
    };
    let points = (horizon / sample).ceil().max(1.0) as usize;
    let gain = log.gain;
    let mut v = log.nominal_at(dynamics, now);
    // Heading unwrapped; position integrated along the mid-step heading.
    let (mut x, mut y, mut yaw) = (0.0, 0.0, 0.0);
    let point = |t: f64, x: f64, y: f64, yaw: f64, v: BaseVelocity| PathPoint {
        t,
        now_from_base: Planar {
            x,
            y,
            yaw: crate::geometry::wrap_angle(yaw),
        },
        velocity: log.gained(v),
    };
    out.push(point(0.0, x, y, yaw, v));
    let lag = if dynamics.time_constant > 0.0 {
        1.0 - (-PATH_STEP / dynamics.time_constant).exp()
    } else {
        1.0
    };
    let mut t = 0.0;
    for k in 1..=points {
        let until = k as f64 * sample;
        while t < until - 1e-12 {
            let h = PATH_STEP.min(until - t);
            let c = log.in_force(dynamics, now + t + h, Some(now), &future);
            let k_lag = if h == PATH_STEP {
                lag
            } else if dynamics.time_constant > 0.0 {
                1.0 - (-h / dynamics.time_constant).exp()
            } else {
                1.0
            };
            let va = v.to_array();
            let next = dynamics.respond_with(v, c, h, k_lag).to_array();
            let mid = [0, 1, 2].map(|i| 0.5 * (va[i] + next[i]) * gain[i]);
            let heading = yaw + 0.5 * mid[2] * h;
            let (sn, cs) = heading.sin_cos();
            x += (cs * mid[0] - sn * mid[1]) * h;
            y += (sn * mid[0] + cs * mid[1]) * h;
            yaw += mid[2] * h;
            v = BaseVelocity::from_array(next);
            t += h;
        }
        out.push(point(until, x, y, yaw, v));
        let resting = t > hold + dynamics.delay
            && v.to_array().iter().all(|x| x.abs() < 1e-5)
            && log
                .in_force(dynamics, now + t + PATH_STEP, Some(now), &future)
                .is_zero();
        if resting {
            break;
        }
    }
    out.len()
}

/// Where a base will be `duration` from `now` (its commands in flight applied, then `command`),
/// relative to its pose now, with its body velocity and acceleration then (gain applied).
pub(crate) fn advance(
    dynamics: &BaseDynamics,
    log: &CommandLog,
    now: f64,
    command: BaseVelocity,
    duration: f64,
) -> (Planar, BaseVelocity, BaseVelocity) {
    let future = |_| command;
    let mut v = log.nominal_at(dynamics, now);
    let mut pose = Planar {
        x: 0.0,
        y: 0.0,
        yaw: 0.0,
    };
    let mut t = 0.0;
    while t < duration - 1e-12 {
        let h = MODEL_STEP.min(duration - t);
        let c = log.in_force(dynamics, now + t + h, Some(now), &future);
        let v_next = dynamics.respond(v, c, h);
        let a = v.to_array();
        let b = v_next.to_array();
        let mid = BaseVelocity::from_array([0, 1, 2].map(|i| 0.5 * (a[i] + b[i])));
        pose = pose.compose(log.gained(mid).displacement(h));
        v = v_next;
        t += h;
    }
    let c = log.in_force(dynamics, now + duration + 1e-9, Some(now), &future);
    let h = MODEL_STEP;
    let after = dynamics.respond(v, c, h);
    let accel =
        BaseVelocity::from_array([0, 1, 2].map(|i| (after.to_array()[i] - v.to_array()[i]) / h));
    // A base without lag moves at the command in force then.
    let v = if dynamics.time_constant <= 0.0 { c } else { v };
    (pose, log.gained(v), log.gained(accel))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn legged() -> BaseDynamics {
        BaseDynamics {
            delay: 0.06,
            time_constant: 0.25,
            speed_tolerance: 0.1,
            sway: 0.02,
            gait_hz: 2.5,
            max_accel: BaseVelocity::from_array([1.0, 1.0, 2.0]),
            max_decel: None,
            max_velocity: BaseVelocity::from_array([1.0, 0.5, 1.5]),
        }
    }

    fn fwd(v: f64) -> BaseVelocity {
        BaseVelocity::from_array([v, 0.0, 0.0])
    }

    #[test]
    fn a_command_arrives_after_the_delay_and_the_velocity_lags_it() {
        let d = legged();
        let mut log = CommandLog::default();
        for k in 0..=250 {
            log.record(&d, k as f64 * 0.004, fwd(0.3));
        }
        let at = |t: f64| log.velocity_at(&d, t).forward;
        // 1 s of a 0.3 m/s command: the lag has nearly converged.
        assert!((at(1.0) - 0.3 * (1.0 - (-(1.0 - 0.06) / 0.25f64).exp())).abs() < 0.01);
        let mut fresh = CommandLog::default();
        fresh.record(&d, 0.0, fwd(0.3));
        assert_eq!(fresh.velocity_at(&d, 0.05).forward, 0.0, "still in flight");
        assert!(fresh.velocity_at(&d, 0.1).forward > 0.0, "arrived");
    }

    #[test]
    fn the_stopping_path_covers_the_delay_and_the_lag() {
        let d = legged();
        let mut log = CommandLog::default();
        for k in 0..=500 {
            log.record(&d, k as f64 * 0.004, fwd(0.3));
        }
        let v = log.velocity_at(&d, 2.0);
        let mut path = Vec::new();
        coast(&d, &log, 2.0, BaseVelocity::ZERO, 0.0, 0.02, 2.0, &mut path);
        let end = path.last().expect("a path");
        // In flight for the delay at ~0.3 m/s, then the lag decays over ~tau: ~0.3 * (0.06 + 0.25).
        let expected = v.forward * (0.06 + 0.25);
        assert!(
            (end.now_from_base.x - expected).abs() < 0.015,
            "stops {} m ahead, about {expected}",
            end.now_from_base.x
        );
        assert!(end.velocity.forward.abs() < 1e-3, "at rest at the end");
        assert!(
            path.len() <= 101,
            "points every 20 ms up to the horizon at most"
        );
        assert!(
            path.windows(2)
                .all(|w| (w[1].t - w[0].t - 0.02).abs() < 1e-9)
        );
        let end = *end;
        // Holding the command for 0.5 s more goes 0.15 m further.
        coast(&d, &log, 2.0, fwd(0.3), 0.5, 0.02, 2.5, &mut path);
        let held = path.last().expect("a path").now_from_base.x;
        assert!((held - end.now_from_base.x - 0.15).abs() < 0.01, "{held}");
        // Half way through the delay the base is where `advance` says it is.
        let (pose, v_then, _) = advance(&d, &log, 2.0, BaseVelocity::ZERO, 0.04);
        coast(
            &d,
            &log,
            2.0,
            BaseVelocity::ZERO,
            0.0,
            0.02,
            0.04,
            &mut path,
        );
        assert!((path[2].now_from_base.x - pose.x).abs() < 1e-6);
        assert!((path[2].velocity.forward - v_then.forward).abs() < 1e-6);
    }

    #[test]
    fn braking_is_no_faster_than_the_deceleration_limit() {
        let mut d = legged();
        d.time_constant = 0.0;
        d.delay = 0.0;
        d.max_decel = Some(BaseVelocity::from_array([0.5, 0.5, 1.0]));
        let mut path = Vec::new();
        let log = CommandLog {
            velocity: fwd(0.5),
            at: Some(0.0),
            ..CommandLog::default()
        };
        coast(
            &d,
            &log,
            0.0,
            BaseVelocity::ZERO,
            0.0,
            0.01,
            d.settle_time(),
            &mut path,
        );
        let end = path.last().expect("a path");
        // v^2 / (2 a) = 0.25 m, after 1 s.
        assert!((end.now_from_base.x - 0.25).abs() < 0.005, "{end:?}");
        let stopped = path
            .iter()
            .find(|p| p.velocity.forward.abs() < 1e-9)
            .expect("stops");
        assert!((stopped.t - 1.0).abs() < 0.02);
    }

    #[test]
    fn the_speed_gain_is_learnt_and_applied() {
        let d = legged();
        let mut log = CommandLog::default();
        for k in 0..1500 {
            let t = k as f64 * 0.004;
            log.record(&d, t, fwd(0.3));
            // The base really goes 7 % faster than the model's nominal velocity.
            let truth = BaseVelocity::from_array([log.nominal_at(&d, t).forward * 1.07, 0.0, 0.0]);
            log.learn(&d, t, truth, 0.004);
        }
        let g = log.gain();
        assert!((g[0] - 1.07).abs() < 0.005, "forward gain {g:?}");
        assert!(
            (g[1] - 1.0).abs() < 1e-9 && (g[2] - 1.0).abs() < 1e-9,
            "no motion, no change"
        );
        let v = log.velocity_at(&d, 6.0).forward;
        assert!((v - 0.3 * 1.07).abs() < 0.003, "{v}");
    }

    #[test]
    fn sway_grows_with_speed() {
        let d = legged();
        assert_eq!(d.sway_at(BaseVelocity::ZERO), 0.0);
        assert!((d.sway_at(fwd(0.5)) - 0.01).abs() < 1e-12);
        assert!((d.sway_at(fwd(2.0)) - 0.02).abs() < 1e-12);
        assert!(
            (d.sway_speed_at(fwd(1.0)) - 0.02 * 2.0 * std::f64::consts::PI * 2.5).abs() < 1e-12
        );
    }
}
