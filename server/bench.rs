//! `coop-teleop bench`: deterministic scenarios on the embedded simulator that measure what the
//! console promises (issue 8) — followers that hold formation, a grasp that is never squeezed,
//! no target outside its reach — on every shipped simulated config and every cooperative group.
//!
//! A scenario is a config, a mode, a manoeuvre (straight, turn, sideways, stop-and-go, a course;
//! object translations and rotations in group 4), a stick deflection, localisation noise on or
//! off, and a follower law. It runs the console's own tick ([`crate::backend::Backends::tick`])
//! against the simulator with time as an input, so it is exactly reproducible and runs much
//! faster than real time. The operator script: settle 1.2 s, press the deadman with the sticks
//! centred (the object and the formation are established), drive the manoeuvre, hold the
//! deadman with the sticks centred for 2 s (the followers settle, the bases stop), release.
//!
//! What is measured, from the simulator's ground truth: each follower's formation error
//! (position and heading, against the formation it had when the motion began; the position
//! error also averaged over one gait cycle, which takes out the legged bases' gait sway, an
//! oscillation no velocity command removes, and leaves the drift the paper measured), the grasp strain
//! (change of the true EE distances), the smallest reach margin of any grasping target, the
//! smallest fraction of the step the limits let through, how fast the leader went against
//! what was asked (straight drives), and how long the bases took to stop.

use crate::config::{ControlConfig, FollowerLaw, LocalisationPlan, Plan, SimPlan};
use crate::control::Controller;
use crate::control::safety::{OperatorCommand, OperatorInput};
use crate::control::{Event, Stamped};
use crate::geometry::{Planar, wrap_angle};
use crate::modes::Group;
use crate::sim::{SharedWorld, SimWorld};
use crate::system::System;
use serde::Serialize;
use std::fmt::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// What the operator does in a scenario.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Manoeuvre {
    /// Forward for 4 s.
    Straight,
    /// Turn on the spot for 4 s.
    Turn,
    /// Sideways for 3 s (holonomic and legged leaders).
    Sideways,
    /// Forward and stop, three times.
    StopAndGo,
    /// 2 m ahead (at full speed), a 90° turn, then sideways (the drive).
    Course,
    /// Group 4: the object forward and up, then back and left.
    Translate,
    /// Group 4: roll for 3 s.
    Roll,
    /// Group 4: yaw for 3 s.
    Yaw,
    /// Group 4: pitch for 3 s.
    Pitch,
}

impl Manoeuvre {
    /// Its name in tables.
    pub fn name(self) -> &'static str {
        match self {
            Manoeuvre::Straight => "straight",
            Manoeuvre::Turn => "turn",
            Manoeuvre::Sideways => "sideways",
            Manoeuvre::StopAndGo => "stop-and-go",
            Manoeuvre::Course => "course",
            Manoeuvre::Translate => "translate",
            Manoeuvre::Roll => "roll",
            Manoeuvre::Yaw => "yaw",
            Manoeuvre::Pitch => "pitch",
        }
    }

    /// The stick script: `(seconds, axes)` segments.
    fn segments(self, stick: f64, control: &ControlConfig) -> Vec<(f64, [f64; 6])> {
        let s = stick;
        let axes = |x: f64, y: f64, z: f64, r: f64, p: f64, w: f64| [x, y, z, r, p, w];
        match self {
            Manoeuvre::Straight => vec![(4.0, axes(s, 0.0, 0.0, 0.0, 0.0, 0.0))],
            Manoeuvre::Turn => vec![(4.0, axes(0.0, 0.0, 0.0, 0.0, 0.0, s))],
            Manoeuvre::Sideways => vec![(3.0, axes(0.0, s, 0.0, 0.0, 0.0, 0.0))],
            Manoeuvre::StopAndGo => (0..3)
                .flat_map(|_| [(0.8, axes(s, 0.0, 0.0, 0.0, 0.0, 0.0)), (0.6, [0.0; 6])])
                .collect(),
            Manoeuvre::Course => {
                let v = (control.speeds.base_linear * s).max(1e-3);
                let w = (control.speeds.base_angular * s).max(1e-3);
                vec![
                    ((2.0 / v).min(10.0), axes(s, 0.0, 0.0, 0.0, 0.0, 0.0)),
                    (
                        (std::f64::consts::FRAC_PI_2 / w).min(10.0),
                        axes(0.0, 0.0, 0.0, 0.0, 0.0, s),
                    ),
                    (2.0, axes(0.0, s, 0.0, 0.0, 0.0, 0.0)),
                ]
            }
            Manoeuvre::Translate => vec![
                (2.0, axes(s, 0.0, 0.5 * s, 0.0, 0.0, 0.0)),
                (2.0, axes(-s, 0.5 * s, -0.5 * s, 0.0, 0.0, 0.0)),
            ],
            Manoeuvre::Roll => vec![(3.0, axes(0.0, 0.0, 0.0, s, 0.0, 0.0))],
            Manoeuvre::Yaw => vec![(3.0, axes(0.0, 0.0, 0.0, 0.0, 0.0, s))],
            Manoeuvre::Pitch => vec![(3.0, axes(0.0, 0.0, 0.0, 0.0, s, 0.0))],
        }
    }
}

/// One scenario.
#[derive(Clone, Debug, Serialize)]
pub struct Scenario {
    /// The config's name (file stem).
    pub config: String,
    /// The mode group.
    pub group: u8,
    /// The mode's targets (part ids).
    pub targets: Vec<String>,
    /// The manoeuvre.
    pub manoeuvre: Manoeuvre,
    /// Stick deflection, 0 to 1.
    pub stick: f64,
    /// Localisation noise on (the config's, or the simulator's defaults for a noiseless one).
    pub noise: bool,
    /// The follower law.
    pub law: FollowerLaw,
}

/// What a scenario measured (ground truth).
#[derive(Clone, Debug, Default, Serialize)]
pub struct Metrics {
    /// Follower position error RMS over all followers, averaged over one gait cycle (legged
    /// bases sway ±2 cm at 2-3 Hz with their gait, which no velocity command removes), metres
    /// (None: no follower).
    pub follower_rms: Option<f64>,
    /// Largest gait-averaged follower position error, metres.
    pub follower_max: Option<f64>,
    /// Follower position error RMS as it is, sway included, metres.
    pub follower_raw_rms: Option<f64>,
    /// Largest follower position error as it is, metres.
    pub follower_raw_max: Option<f64>,
    /// Follower heading error RMS, radians.
    pub heading_rms: Option<f64>,
    /// Largest follower heading error, radians.
    pub heading_max: Option<f64>,
    /// Largest grasp strain (true EE distances), metres.
    pub strain_max: f64,
    /// RMS grasp strain, metres.
    pub strain_rms: f64,
    /// Seconds into the scenario at which the strain was largest.
    pub strain_max_at: f64,
    /// Largest strain the console measured from EE feedback, metres.
    pub measured_strain_max: f64,
    /// Smallest reach margin of a grasping arm's target, metres (negative: outside).
    pub min_reach_margin: f64,
    /// Ticks on which some target was outside its reach.
    pub reach_violations: usize,
    /// Smallest fraction of the step applied while the operator asked for motion.
    pub min_step_scale: f64,
    /// Leader's best 0.5 s average speed against the speed asked (straight drives).
    pub speed_ratio: Option<f64>,
    /// Seconds from the sticks centring until every base is at rest (below 1 cm/s and
    /// 0.02 rad/s).
    pub time_to_stop: f64,
    /// Ticks with cooperative motion frozen.
    pub frozen_ticks: usize,
    /// Ticks run.
    pub ticks: usize,
}

/// A scenario and its result.
#[derive(Clone, Debug, Serialize)]
pub struct Outcome {
    /// The scenario.
    pub scenario: Scenario,
    /// Its result.
    pub metrics: Metrics,
}

fn rms(v: &[f64]) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
    }
}

/// A loaded config for the bench: its system and name.
#[derive(Clone, Debug)]
pub struct BenchConfig {
    /// Name (file stem).
    pub name: String,
    /// Its plan.
    pub plan: Plan,
    /// Its simulator (every part of a bench config is simulated).
    pub sim: SimPlan,
    /// Its system.
    pub system: Arc<System>,
}

impl BenchConfig {
    /// Loads `file`; refuses configs that are not entirely simulated.
    pub fn load(file: &Path) -> anyhow::Result<BenchConfig> {
        let plan = crate::config::load(file)?;
        let b = &plan.backends;
        let sim = b
            .simulator
            .clone()
            .filter(|_| b.robots.is_empty() && b.localisation == LocalisationPlan::Simulator);
        let Some(sim) = sim else {
            anyhow::bail!(
                "{}: the bench runs simulated systems only (no rosbridge units, [localisation] source = \"simulator\")",
                file.display()
            );
        };
        Ok(BenchConfig {
            name: crate::config::default_name(file),
            system: Arc::new(plan.system.clone()),
            plan,
            sim,
        })
    }
}

/// Every scenario for `config`: each cooperative group it has (groups 2 and 3 on its first
/// base, group 4 with every arm, groups 5 and 6 with every base), each manoeuvre the leader can
/// make, full and half stick, noise on and off; groups 5 and 6 with both follower laws.
pub fn scenarios(bc: &BenchConfig) -> Vec<Scenario> {
    let sys = &bc.system;
    let (n, m) = (sys.n() as u32, sys.m() as u32);
    let mut out = Vec::new();
    for group in [
        Group::BaseObjectFixed,
        Group::BaseCarriesObject,
        Group::Cooperative,
        Group::BasesCarryObject,
        Group::BasesObjectFixed,
    ] {
        if group.count(n, m) == 0 {
            continue;
        }
        let targets: Vec<String> = match group {
            Group::BaseObjectFixed | Group::BaseCarriesObject => vec![sys.bases[0].id.clone()],
            Group::Cooperative => sys.arms.iter().map(|a| a.id.clone()).collect(),
            _ => sys.bases.iter().map(|b| b.id.clone()).collect(),
        };
        let manoeuvres: Vec<Manoeuvre> = if group == Group::Cooperative {
            vec![
                Manoeuvre::Translate,
                Manoeuvre::Roll,
                Manoeuvre::Yaw,
                Manoeuvre::Pitch,
            ]
        } else {
            let mut v = vec![Manoeuvre::Straight, Manoeuvre::Turn];
            if sys.bases[0].kind.holonomic() {
                v.push(Manoeuvre::Sideways);
            }
            v.push(Manoeuvre::StopAndGo);
            v.push(Manoeuvre::Course);
            v
        };
        let laws: &[FollowerLaw] =
            if matches!(group, Group::BasesCarryObject | Group::BasesObjectFixed) {
                &[FollowerLaw::ClosedLoop, FollowerLaw::OpenLoop]
            } else {
                &[FollowerLaw::ClosedLoop]
            };
        for manoeuvre in manoeuvres {
            for stick in [1.0, 0.5] {
                if manoeuvre == Manoeuvre::Course && stick < 1.0 {
                    continue;
                }
                for noise in [true, false] {
                    for law in laws {
                        out.push(Scenario {
                            config: bc.name.clone(),
                            group: group.number(),
                            targets: targets.clone(),
                            manoeuvre,
                            stick,
                            noise,
                            law: *law,
                        });
                    }
                }
            }
        }
    }
    out
}

/// A simulated console without a clock: the simulator, its back ends and the controller,
/// stepped tick by tick with time as an input. What the bench and the tests drive.
pub struct Session {
    /// The simulated world (ground truth; faults such as [`SimWorld::hold_back_arm`]).
    pub world: SharedWorld,
    /// The back ends (the simulator's).
    pub backends: crate::backend::Backends,
    /// The control core.
    pub controller: Controller,
    /// The plan it runs (noise and law as asked).
    pub plan: Plan,
    /// Tick length, seconds.
    pub dt: f64,
    ticks: u64,
    poses: Vec<Option<Stamped>>,
}

impl Session {
    /// A session on `bc` with the follower law `law`, localisation noise on (the config's, or
    /// the simulator's defaults for a noiseless config) or off.
    pub fn new(bc: &BenchConfig, law: FollowerLaw, noise: bool) -> Session {
        let mut plan = bc.plan.clone();
        plan.control.follower.law = law;
        let mut sim = bc.sim.clone();
        let mocap = &mut sim.mocap;
        if !noise {
            mocap.noise_position_m = 0.0;
            mocap.noise_angle_rad = 0.0;
        } else if mocap.noise_position_m == 0.0 && mocap.noise_angle_rad == 0.0 {
            let defaults = crate::config::SimMocapConfig::default();
            mocap.noise_position_m = defaults.noise_position_m;
            mocap.noise_angle_rad = defaults.noise_angle_rad;
        }
        let system = Arc::clone(&bc.system);
        let world = SharedWorld::new(SimWorld::new(Arc::clone(&system), &sim));
        let backends = world.backends();
        let controller = Controller::new(Arc::clone(&system), plan.control.clone())
            .with_filter(plan.filter.clone());
        let dt = 1.0 / plan.control.rate_hz;
        Session {
            world,
            backends,
            controller,
            plan,
            dt,
            ticks: 0,
            poses: Vec::new(),
        }
    }

    /// The time of the next tick.
    pub fn time(&self) -> f64 {
        self.ticks as f64 * self.dt
    }

    /// What the controller would get on the next tick (the world advanced to it), without
    /// running it: for timing the controller alone.
    pub fn next_input(&mut self, axes: [f64; 6], deadman: bool) -> crate::control::TickInput {
        let t = self.time();
        let operator = OperatorInput {
            session: Some(1),
            command: Some(OperatorCommand {
                seq: self.ticks + 1,
                axes,
                deadman,
                received: t,
            }),
        };
        let system = Arc::clone(self.controller.system());
        self.backends
            .read(&system, t, operator, Vec::new(), &mut self.poses)
            .0
    }

    /// One tick with the operator holding `axes` and the deadman as given, and `events`.
    pub fn tick(
        &mut self,
        axes: [f64; 6],
        deadman: bool,
        events: Vec<Event>,
    ) -> crate::backend::TickRecord {
        let t = self.time();
        self.ticks += 1;
        let operator = OperatorInput {
            session: Some(1),
            command: Some(OperatorCommand {
                seq: self.ticks,
                axes,
                deadman,
                received: t,
            }),
        };
        self.backends
            .tick(&mut self.controller, t, operator, events, &mut self.poses)
    }
}

/// Runs one scenario.
pub fn run(bc: &BenchConfig, s: &Scenario) -> Metrics {
    run_traced(bc, s, None)
}

/// Runs one scenario; with `trace`, writes one CSV row per tick (time, step scale, each base's
/// true pose and command, the strain, the limits acting) to it.
pub fn run_traced(
    bc: &BenchConfig,
    s: &Scenario,
    mut trace: Option<&mut dyn std::io::Write>,
) -> Metrics {
    let mut session = Session::new(bc, s.law, s.noise);
    let control = session.plan.control.clone();
    let system = Arc::clone(&bc.system);
    let dt = session.dt;
    // Settle (the pose filters converge), press the deadman with the sticks centred (the
    // object and the formation are established), then drive.
    let mut script: Vec<(f64, [f64; 6], bool)> =
        vec![(1.2, [0.0; 6], false), (0.3, [0.0; 6], true)];
    let motion_start = 1.5;
    let segments = s.manoeuvre.segments(s.stick, &control);
    let motion_end = motion_start + segments.iter().map(|(d, _)| d).sum::<f64>();
    script.extend(segments.into_iter().map(|(d, a)| (d, a, true)));
    script.push((2.0, [0.0; 6], true));
    script.push((0.5, [0.0; 6], false));
    let total: f64 = script.iter().map(|(d, _, _)| d).sum();

    let group = Group::from_number(u64::from(s.group)).unwrap_or(Group::Cooperative);
    let select = Event::Select {
        group: u64::from(s.group),
        targets: s.targets.clone(),
    };
    let closes: Vec<Event> = system
        .arms
        .iter()
        .filter(|a| a.gripper)
        .map(|a| Event::Gripper {
            arm: a.id.clone(),
            close: true,
        })
        .collect();
    let mut selected = false;
    let leader = system.part(&s.targets[0]).and_then(|p| match p {
        crate::system::Part::Base(b) => Some(b),
        crate::system::Part::Arm(_) => None,
    });
    let followers: Vec<usize> =
        if matches!(group, Group::BasesCarryObject | Group::BasesObjectFixed) {
            (0..system.m()).filter(|b| Some(*b) != leader).collect()
        } else {
            Vec::new()
        };
    let asked_speed = control.speeds.base_linear * s.stick;

    let mut metrics = Metrics {
        min_reach_margin: f64::INFINITY,
        min_step_scale: 1.0,
        ..Metrics::default()
    };
    let mut formation0: Option<Vec<Planar>> = None;
    let (mut errors, mut headings, mut strains) = (Vec::new(), Vec::new(), Vec::new());
    // The gait-averaged error: a moving average of each follower's error vector over the
    // longest gait period of the system's swaying bases.
    let gait = system
        .bases
        .iter()
        .filter(|b| b.dynamics.sway > 0.0 && b.dynamics.gait_hz > 0.0)
        .map(|b| 1.0 / b.dynamics.gait_hz)
        .fold(0.0, f64::max);
    let window = ((gait / dt).round() as usize).max(1);
    let mut recent: Vec<std::collections::VecDeque<nalgebra::Vector2<f64>>> =
        vec![std::collections::VecDeque::new(); followers.len()];
    let mut averaged = Vec::new();
    let mut last_moving = motion_end;
    let mut speeds: Vec<f64> = Vec::new();
    let mut best_speed: f64 = 0.0;
    let ticks = (total / dt).round() as usize;
    for k in 0..ticks {
        let t = session.time();
        let mut at = 0.0;
        let (axes, deadman) = script
            .iter()
            .find(|(d, _, _)| {
                at += d;
                t < at
            })
            .map_or(([0.0; 6], false), |(_, a, dm)| (*a, *dm));
        // The grippers close first (a cooperative mode needs them closed on the object); the
        // mode is asked for until it is entered.
        let mut events: Vec<Event> = if k == 0 { closes.clone() } else { Vec::new() };
        if !selected {
            events.push(select.clone());
        }
        let rec = session.tick(axes, deadman, events);
        let out = &rec.output;
        if !selected {
            selected = out.event_results.last().is_some_and(|r| r.is_ok());
        }
        let world = &session.world;
        if let Some(w) = trace.as_mut() {
            if k == 0 {
                let mut head = String::from("t,deadman,scale,strain_mm");
                for b in &system.bases {
                    let _ = write!(
                        head,
                        ",{0}.x,{0}.y,{0}.yaw,{0}.cmd_fwd,{0}.cmd_lat,{0}.cmd_yaw",
                        b.id
                    );
                }
                for a in &system.arms {
                    let _ = write!(head, ",{}.lag_mm", a.id);
                }
                head.push_str(",limits");
                let _ = writeln!(w, "{head}");
            }
            let world = world.lock();
            let mut row = format!(
                "{t:.3},{},{:.3},{:.3}",
                u8::from(deadman),
                out.step_scale,
                rec.truth.as_ref().map_or(0.0, |x| x.strain * 1e3)
            );
            for b in 0..system.m() {
                let p = Planar::from_pose(&world.world_from_base(b));
                let c = out.base_commands[b];
                let _ = write!(
                    row,
                    ",{:.4},{:.4},{:.4},{:.3},{:.3},{:.3}",
                    p.x, p.y, p.yaw, c.forward, c.lateral, c.yaw_rate
                );
            }
            for a in 0..system.n() {
                let lag = match (out.arm_targets[a], world.mount_from_ee(a)) {
                    (Some(t), Some(e)) => {
                        (t.translation.vector - e.translation.vector).norm() * 1e3
                    }
                    _ => 0.0,
                };
                let _ = write!(row, ",{lag:.2}");
            }
            let limits: Vec<String> = out
                .limits
                .iter()
                .map(|l| format!("{}:{:?}:{:.3}", system.part_id(l.part), l.kind, l.margin))
                .collect();
            let _ = writeln!(w, "{row},{}", limits.join(" "));
        }
        let truth_planar = |w: &SimWorld, b: usize| Planar::from_pose(&w.world_from_base(b));
        let w = world.lock();
        if t >= motion_start - dt
            && formation0.is_none()
            && let Some(l) = leader
        {
            let wl = truth_planar(&w, l);
            formation0 = Some(
                followers
                    .iter()
                    .map(|f| wl.inverse().compose(truth_planar(&w, *f)))
                    .collect(),
            );
        }
        let measuring = t >= motion_start && t < motion_end + 2.0;
        if !measuring {
            continue;
        }
        metrics.ticks += 1;
        if !out.freeze.is_empty() {
            metrics.frozen_ticks += 1;
        }
        if let (Some(l), Some(f0)) = (leader, &formation0) {
            let wl = truth_planar(&w, l);
            for ((f, rel0), recent) in followers.iter().zip(f0).zip(recent.iter_mut()) {
                let rel = wl.inverse().compose(truth_planar(&w, *f));
                let e = rel.xy() - rel0.xy();
                errors.push(e.norm());
                headings.push(wrap_angle(rel.yaw - rel0.yaw).abs());
                recent.push_back(e);
                if recent.len() > window {
                    recent.pop_front();
                }
                let mean = recent.iter().sum::<nalgebra::Vector2<f64>>() / recent.len() as f64;
                averaged.push(mean.norm());
            }
        }
        if let Some(truth) = &rec.truth {
            if truth.strain > strains.iter().copied().fold(0.0, f64::max) {
                metrics.strain_max_at = t;
            }
            strains.push(truth.strain);
        }
        if let Some(o) = out.object.as_ref().filter(|o| o.held) {
            metrics.measured_strain_max = metrics.measured_strain_max.max(o.strain);
            for a in o.grasp.iter() {
                if let Some(target) = out.arm_targets[a] {
                    let margin = system.arms[a].reach.margin(&target.translation.vector);
                    metrics.min_reach_margin = metrics.min_reach_margin.min(margin);
                    if margin < -1e-6 {
                        metrics.reach_violations += 1;
                    }
                }
            }
        }
        if t < motion_end && axes.iter().any(|a| *a != 0.0) {
            metrics.min_step_scale = metrics.min_step_scale.min(out.step_scale);
        }
        if t >= motion_end {
            let moving = (0..system.m()).any(|b| {
                let v = w.base_velocity(b);
                v.forward.hypot(v.lateral) > 0.01 || v.yaw_rate.abs() > 0.02
            });
            if moving {
                last_moving = t;
            }
        }
        if s.manoeuvre == Manoeuvre::Straight
            && let Some(l) = leader
            && t < motion_end
        {
            speeds.push(w.base_velocity(l).forward);
            let window = (0.5 / dt).round() as usize;
            if speeds.len() >= window {
                let avg = speeds[speeds.len() - window..].iter().sum::<f64>() / window as f64;
                best_speed = best_speed.max(avg);
            }
        }
    }
    if !followers.is_empty() && leader.is_some() {
        metrics.follower_rms = Some(rms(&averaged));
        metrics.follower_max = Some(averaged.iter().copied().fold(0.0, f64::max));
        metrics.follower_raw_rms = Some(rms(&errors));
        metrics.follower_raw_max = Some(errors.iter().copied().fold(0.0, f64::max));
        metrics.heading_rms = Some(rms(&headings));
        metrics.heading_max = Some(headings.iter().copied().fold(0.0, f64::max));
    }
    metrics.strain_max = strains.iter().copied().fold(0.0, f64::max);
    metrics.strain_rms = rms(&strains);
    if !metrics.min_reach_margin.is_finite() {
        metrics.min_reach_margin = 0.0;
    }
    metrics.time_to_stop = (last_moving - motion_end).max(0.0);
    if s.manoeuvre == Manoeuvre::Straight && leader.is_some() && asked_speed > 0.0 {
        metrics.speed_ratio = Some(best_speed / asked_speed);
    }
    metrics
}

/// Runs every scenario of every config, on `threads` threads; results in scenario order.
pub fn run_all(configs: &[BenchConfig], threads: usize) -> Vec<Outcome> {
    let jobs: Vec<(usize, Scenario)> = configs
        .iter()
        .enumerate()
        .flat_map(|(i, c)| scenarios(c).into_iter().map(move |s| (i, s)))
        .collect();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results: std::sync::Mutex<Vec<Option<Outcome>>> =
        std::sync::Mutex::new(vec![None; jobs.len()]);
    std::thread::scope(|scope| {
        for _ in 0..threads.max(1) {
            scope.spawn(|| {
                loop {
                    let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some((c, s)) = jobs.get(k) else {
                        return;
                    };
                    let metrics = run(&configs[*c], s);
                    let outcome = Outcome {
                        scenario: s.clone(),
                        metrics,
                    };
                    if let Ok(mut r) = results.lock() {
                        r[k] = Some(outcome);
                    }
                }
            });
        }
    });
    results
        .into_inner()
        .unwrap_or_default()
        .into_iter()
        .flatten()
        .collect()
}

/// The shipped simulated configs (every `config/*.toml` the bench can run), sorted.
pub fn shipped_configs(dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    Ok(files
        .into_iter()
        .filter(|f| BenchConfig::load(f).is_ok())
        .collect())
}

fn mm(v: f64) -> String {
    format!("{:.1}", v * 1e3)
}

fn cm(v: Option<f64>) -> String {
    v.map_or_else(|| "-".into(), |v| format!("{:.1}", v * 1e2))
}

/// The results as a text table: one row per scenario with the closed-loop law, the open-loop
/// follower errors beside it where there are followers.
pub fn table(outcomes: &[Outcome]) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<15} {:>2} {:<11} {:>5} {:>5} | {:>11} {:>11} {:>6} {:>9} | {:>10} {:>8} {:>7} {:>5} {:>5} {:>5}",
        "config",
        "g",
        "manoeuvre",
        "stick",
        "noise",
        "follow cm",
        "open cm",
        "ratio",
        "head deg",
        "strain mm",
        "reach cm",
        "scale",
        "speed",
        "stop",
        "viol"
    );
    let _ = writeln!(
        out,
        "{:<15} {:>2} {:<11} {:>5} {:>5} | {:>11} {:>11} {:>6} {:>9} | {:>10} {:>8} {:>7} {:>5} {:>5} {:>5}",
        "",
        "",
        "",
        "",
        "",
        "rms/max",
        "rms/max",
        "max",
        "rms/max",
        "max/rms",
        "min",
        "min",
        "ratio",
        "s",
        ""
    );
    for o in outcomes
        .iter()
        .filter(|o| o.scenario.law == FollowerLaw::ClosedLoop)
    {
        let s = &o.scenario;
        let m = &o.metrics;
        let open = outcomes.iter().find(|x| {
            x.scenario.law == FollowerLaw::OpenLoop
                && x.scenario.config == s.config
                && x.scenario.group == s.group
                && x.scenario.manoeuvre == s.manoeuvre
                && x.scenario.stick == s.stick
                && x.scenario.noise == s.noise
        });
        let ratio = match (open.and_then(|x| x.metrics.follower_max), m.follower_max) {
            (Some(o), Some(c)) if o > 0.0 => format!("{:.2}", c / o),
            _ => "-".into(),
        };
        let _ = writeln!(
            out,
            "{:<15} {:>2} {:<11} {:>5} {:>5} | {:>5}/{:<5} {:>5}/{:<5} {:>6} {:>4}/{:<4} | {:>5}/{:<4} {:>8} {:>7.2} {:>5} {:>5.2} {:>5}",
            s.config,
            s.group,
            s.manoeuvre.name(),
            s.stick,
            if s.noise { "on" } else { "off" },
            cm(m.follower_rms),
            cm(m.follower_max),
            cm(open.and_then(|x| x.metrics.follower_rms)),
            cm(open.and_then(|x| x.metrics.follower_max)),
            ratio,
            m.heading_rms
                .map_or("-".into(), |v| format!("{:.1}", v.to_degrees())),
            m.heading_max
                .map_or("-".into(), |v| format!("{:.1}", v.to_degrees())),
            mm(m.strain_max),
            mm(m.strain_rms),
            format!("{:.1}", m.min_reach_margin * 1e2),
            m.min_step_scale,
            m.speed_ratio.map_or("-".into(), |v| format!("{v:.2}")),
            m.time_to_stop,
            m.reach_violations
        );
    }
    out
}

/// The worst of every measure per config and group (over manoeuvres, sticks and noise; the
/// closed-loop law, the paper's open loop beside it).
pub fn summary(outcomes: &[Outcome]) -> String {
    let mut keys: Vec<(String, u8)> = outcomes
        .iter()
        .map(|o| (o.scenario.config.clone(), o.scenario.group))
        .collect();
    keys.dedup();
    let mut out = String::new();
    let _ = writeln!(
        out,
        "| config | group | follower RMS / max, cm | (gait-averaged) | open loop RMS / max, cm | strain max, mm | min reach margin, cm | min step | straight speed | stop, s |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|---|");
    let worst = |v: &mut dyn Iterator<Item = f64>| v.fold(f64::NAN, f64::max);
    let least = |v: &mut dyn Iterator<Item = f64>| v.fold(f64::NAN, f64::min);
    for (config, group) in keys {
        let pick = |law: FollowerLaw| -> Vec<&Metrics> {
            outcomes
                .iter()
                .filter(|o| {
                    o.scenario.config == config
                        && o.scenario.group == group
                        && o.scenario.law == law
                })
                .map(|o| &o.metrics)
                .collect()
        };
        let (closed_set, open_set) = (pick(FollowerLaw::ClosedLoop), pick(FollowerLaw::OpenLoop));
        let closed = || closed_set.iter().copied();
        let open = || open_set.iter().copied();
        let cmo = |v: f64| {
            if v.is_nan() {
                "–".to_string()
            } else {
                format!("{:.1}", v * 1e2)
            }
        };
        let follow = format!(
            "{} / {}",
            cmo(worst(&mut closed().filter_map(|m| m.follower_raw_rms))),
            cmo(worst(&mut closed().filter_map(|m| m.follower_raw_max)))
        );
        let averaged = format!(
            "{} / {}",
            cmo(worst(&mut closed().filter_map(|m| m.follower_rms))),
            cmo(worst(&mut closed().filter_map(|m| m.follower_max)))
        );
        let opened = format!(
            "{} / {}",
            cmo(worst(&mut open().filter_map(|m| m.follower_rms))),
            cmo(worst(&mut open().filter_map(|m| m.follower_max)))
        );
        let speed = least(&mut closed().filter_map(|m| m.speed_ratio));
        let _ = writeln!(
            out,
            "| {config} | {group} | {follow} | {averaged} | {opened} | {:.2} | {:.1} | {:.2} | {} | {:.2} |",
            worst(&mut closed().map(|m| m.strain_max)) * 1e3,
            least(&mut closed().map(|m| m.min_reach_margin)) * 1e2,
            least(&mut closed().map(|m| m.min_step_scale)),
            if speed.is_nan() {
                "–".to_string()
            } else {
                format!("{speed:.2}")
            },
            worst(&mut closed().map(|m| m.time_to_stop)),
        );
    }
    out
}

/// How the results stand against the goals.
#[derive(Clone, Debug, Serialize)]
pub struct Goals {
    /// Largest closed-loop follower RMS error (as it is, sway included) in groups 5 and 6 on
    /// the legged config, metres.
    pub legged_follower_rms: f64,
    /// Largest closed-loop follower error there (sway included), metres.
    pub legged_follower_max: f64,
    /// Largest closed-loop / open-loop ratio of gait-averaged follower RMS error there.
    pub legged_ratio: f64,
    /// Largest grasp strain anywhere, metres.
    pub strain_max: f64,
    /// Ticks with a target outside its reach, anywhere.
    pub reach_violations: usize,
    /// Smallest speed ratio of a straight drive.
    pub straight_speed_min: f64,
    /// Every goal met.
    pub met: bool,
}

/// Checks the goals: on `legged` (the config name of the paper's legged system) follower
/// error ≤ 2 cm RMS, ≤ 5 cm max in groups 5 and 6 and ≤ 1/10 of the open loop's; strain ≤ 2 mm
/// everywhere; no reach violation; at least half the speed asked on straight drives.
pub fn goals(outcomes: &[Outcome], legged: &str) -> Goals {
    let closed = || {
        outcomes
            .iter()
            .filter(|o| o.scenario.law == FollowerLaw::ClosedLoop)
    };
    let legged_closed =
        || closed().filter(|o| o.scenario.config == legged && matches!(o.scenario.group, 5 | 6));
    let legged_follower_rms = legged_closed()
        .filter_map(|o| o.metrics.follower_raw_rms)
        .fold(0.0, f64::max);
    let legged_follower_max = legged_closed()
        .filter_map(|o| o.metrics.follower_raw_max)
        .fold(0.0, f64::max);
    let legged_ratio = legged_closed()
        .filter_map(|o| {
            let open = outcomes.iter().find(|x| {
                x.scenario.law == FollowerLaw::OpenLoop
                    && x.scenario.config == o.scenario.config
                    && x.scenario.group == o.scenario.group
                    && x.scenario.manoeuvre == o.scenario.manoeuvre
                    && x.scenario.stick == o.scenario.stick
                    && x.scenario.noise == o.scenario.noise
            })?;
            let (c, op) = (o.metrics.follower_rms?, open.metrics.follower_rms?);
            (op > 0.0).then_some(c / op)
        })
        .fold(0.0, f64::max);
    let strain_max = closed().map(|o| o.metrics.strain_max).fold(0.0, f64::max);
    let reach_violations = closed().map(|o| o.metrics.reach_violations).sum();
    let straight_speed_min = closed()
        .filter_map(|o| o.metrics.speed_ratio)
        .fold(f64::INFINITY, f64::min);
    let straight_speed_min = if straight_speed_min.is_finite() {
        straight_speed_min
    } else {
        0.0
    };
    let met = legged_follower_rms <= 0.02
        && legged_follower_max <= 0.05
        && legged_ratio <= 0.1
        && strain_max <= 0.002
        && reach_violations == 0
        && straight_speed_min >= 0.5;
    Goals {
        legged_follower_rms,
        legged_follower_max,
        legged_ratio,
        strain_max,
        reach_violations,
        straight_speed_min,
        met,
    }
}

/// `coop-teleop bench`.
pub fn cli(
    configs: &[PathBuf],
    json: bool,
    group: Option<u8>,
    threads: Option<usize>,
    trace: Option<(String, f64, bool)>,
) -> anyhow::Result<()> {
    let files = if configs.is_empty() {
        shipped_configs(Path::new("config"))?
    } else {
        configs.to_vec()
    };
    let loaded = files
        .iter()
        .map(|f| BenchConfig::load(f))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let threads = threads.unwrap_or_else(|| {
        std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
    });
    let started = std::time::Instant::now();
    if let Some((filter, stick, noise)) = trace {
        let bc = loaded
            .first()
            .ok_or_else(|| anyhow::anyhow!("--trace needs a --config"))?;
        let s = scenarios(bc)
            .into_iter()
            .find(|s| {
                group.is_none_or(|g| s.group == g)
                    && s.manoeuvre.name() == filter
                    && s.law == FollowerLaw::ClosedLoop
                    && s.stick == stick
                    && s.noise == noise
            })
            .ok_or_else(|| anyhow::anyhow!("no scenario `{filter}` for that config and group"))?;
        let mut stdout = std::io::stdout();
        run_traced(bc, &s, Some(&mut stdout));
        return Ok(());
    }
    let mut outcomes = run_all(&loaded, threads);
    if let Some(g) = group {
        outcomes.retain(|o| o.scenario.group == g);
    }
    let goals = goals(&outcomes, "legged-sim");
    if json {
        let report = serde_json::json!({"outcomes": outcomes, "goals": goals});
        println!("{report}");
    } else {
        print!("{}", table(&outcomes));
        println!("\nworst per config and group:\n\n{}", summary(&outcomes));
        println!(
            "\n{} scenarios in {:.1} s",
            outcomes.len(),
            started.elapsed().as_secs_f64()
        );
        println!(
            "goals: legged follower RMS {:.1} cm (<= 2), max {:.1} cm (<= 5), closed/open RMS {:.3} (<= 0.1); \
             strain max {:.2} mm (<= 2); reach violations {} (0); straight-drive speed >= {:.2} of asked (>= 0.5): {}",
            goals.legged_follower_rms * 1e2,
            goals.legged_follower_max * 1e2,
            goals.legged_ratio,
            goals.strain_max * 1e3,
            goals.reach_violations,
            goals.straight_speed_min,
            if goals.met { "MET" } else { "NOT MET" }
        );
    }
    Ok(())
}
