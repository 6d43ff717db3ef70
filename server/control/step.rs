//! The predictive limits of a cooperative step (DESIGN §6): how much of what the operator asks
//! for may be done on this tick, and the base commands that do it.
//!
//! The operator's request (the leader's velocity, the object's twist) is scaled by one fraction
//! `alpha` so the grasp stays rigid. `alpha` is the largest fraction for which all of this holds:
//! - **stop-safe reach**: if the step were held for `reach_lookahead_s` and then every base
//!   braked, along the whole predicted path of every base (its commands in flight, its lag,
//!   delay and acceleration limit: [`super::dynamics`]) every grasping arm's target stays in
//!   its reach, less the base's speed tolerance and gait sway; the last `reach_soft_m` of margin
//!   are a ramp, so motion slows down smoothly. In group 6 the followers' formation poses at the
//!   end of that path must be reachable as well (they will go there);
//! - **arm speed**: at the step's steady-state velocities (stretched by each base's speed
//!   tolerance, plus its gait sway speed) no grasping target moves faster than its arm can
//!   follow, less `arm_speed_headroom`;
//! - **followers**: every follower can produce the velocity and acceleration the formation
//!   asks of it with `follower_headroom` left for its feedback, and the leader stays within its
//!   own acceleration limit;
//! - **arm lag**: an arm measured lagging its target by more than `arm_lag_slow_m` slows the
//!   step, linearly down to zero at `arm_lag_stop_m`.
//!
//! A target already in trouble may not get worse. If even `alpha = 0` would not keep the reach
//! (a follower's own correction pushing its arm out), the followers' feedback is scaled as well.
//! Every limit that acted is reported with its part, kind and margin.

use super::dynamics::{CommandLog, PathPoint, advance, coast};
use super::formation::{Follower, FollowerInput, Integral, carried_velocity, follower_command};
use super::limits::{Limit, LimitKind, bisect, cap_velocity, largest_feasible, limit_speed_up};
use super::object::HeldObject;
use crate::config::ControlConfig;
use crate::geometry::{AxesFrame, BaseVelocity, Iso, Planar, Twist, apply_twist, move_base};
use crate::modes::Group;
use crate::sets::BaseSet;
use crate::system::{Part, System};
use nalgebra::Rotation2;

/// Sample interval of predicted paths, seconds.
const SAMPLE: f64 = 0.02;
/// Interval over which steady-state target speeds are measured, seconds.
const SPEED_PROBE: f64 = 0.05;

/// Everything the planner needs about one tick of a cooperative mode.
pub(crate) struct Planner<'a> {
    /// The system.
    pub system: &'a System,
    /// Control settings.
    pub config: &'a ControlConfig,
    /// The mode's group.
    pub group: Group,
    /// The leader, in modes that move bases.
    pub leader: Option<usize>,
    /// The held object.
    pub object: &'a HeldObject,
    /// The object's pose now (carried with the leader in groups 3 and 5).
    pub world_from_object: Iso,
    /// Every base's estimated pose now.
    pub world_from_base: &'a [Option<Iso>],
    /// Every base's command log (its commands in flight and model velocity).
    pub logs: &'a [CommandLog],
    /// Every base's command of the previous tick.
    pub previous: &'a [BaseVelocity],
    /// The followers of groups 5 and 6.
    pub followers: &'a [Follower],
    /// Controller time now, and the tick length.
    pub now: f64,
    /// Tick length, seconds.
    pub dt: f64,
    /// The operator's request for the leader (capped to its velocity limits).
    pub request: BaseVelocity,
    /// The operator's request for the object (group 4).
    pub twist: Twist,
    /// Axes of the object twist.
    pub axes: (AxesFrame, AxesFrame),
    /// Every arm's measured EE (for its lag).
    pub mount_from_ee: &'a [Option<Iso>],
    /// Every arm's target of the previous tick.
    pub last_targets: &'a [Option<Iso>],
    /// Motion is allowed (deadman held, nothing stopped).
    pub active: bool,
    /// The fraction of the request applied on the previous tick (where the search starts).
    pub previous_alpha: f64,
}

/// A closed-form cap on the step's fraction and the limit it stands for.
type Cap = (f64, Limit);

/// Per-tick working memory of the planner.
struct Scratch {
    /// Per base: its predicted path (reused between candidates).
    paths: Vec<Vec<PathPoint>>,
    /// Per base: the sway amplitude at its model velocity now.
    sway_now: Vec<f64>,
}

/// The planned step.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Plan {
    /// Fraction of the request applied.
    pub alpha: f64,
    /// Fraction of the followers' feedback applied.
    pub beta: f64,
    /// Every base's command.
    pub commands: Vec<BaseVelocity>,
    /// The object twist applied (group 4).
    pub twist: Twist,
    /// The followers' integrals after this tick (in the order of `followers`).
    pub integrals: Vec<Integral>,
    /// Limits that acted.
    pub limits: Vec<Limit>,
    /// Per arm: the smallest margin its target keeps along the stop prediction, metres.
    pub stop_margins: Vec<Option<f64>>,
}

/// The commands of one candidate step.
struct Candidate {
    alpha: f64,
    commands: Vec<BaseVelocity>,
    integrals: Vec<Integral>,
}

/// How a candidate fares.
#[derive(Clone, Debug, Default)]
struct Check {
    /// Per grasping arm (grasp order): smallest margin less uncertainty along the stop path.
    reach: Vec<f64>,
    /// Per grasping arm: steady-state target speed, m/s, and angular speed, rad/s.
    speed: Vec<(f64, f64)>,
}

impl Planner<'_> {
    fn dynamics(&self, b: usize) -> &super::dynamics::BaseDynamics {
        &self.system.bases[b].dynamics
    }

    fn model_velocity(&self, b: usize) -> BaseVelocity {
        self.logs[b].velocity_at(self.dynamics(b), self.now)
    }

    /// How far a command to base `b` may speed up, per axis, without the base accelerating
    /// faster than its limit: `(from, room)` for [`limit_speed_up`]. A base that lags its
    /// command may be sent up to its limit times its time constant more than the velocity it
    /// will have when the command arrives (its response then accelerates at the limit); one that
    /// responds at once, one tick of acceleration more than its last command.
    fn speed_up_room(&self, b: usize) -> (BaseVelocity, BaseVelocity) {
        let d = self.dynamics(b);
        let a = self.system.bases[b].max_accel.to_array();
        if d.time_constant > self.dt {
            let arrival = self.logs[b].velocity_at(d, self.now + d.delay);
            (
                arrival,
                BaseVelocity::from_array(a.map(|x| x * d.time_constant)),
            )
        } else {
            (
                self.previous[b],
                BaseVelocity::from_array(a.map(|x| x * self.dt)),
            )
        }
    }

    /// Base indices the prediction follows: the moving ones and every one carrying a grasping
    /// arm (it may still be coasting).
    fn predicted_bases(&self) -> BaseSet {
        let mut set = BaseSet::EMPTY;
        if let Some(l) = self.leader {
            set.insert(l);
        }
        for f in self.followers {
            set.insert(f.base);
        }
        for (a, _) in &self.object.object_from_ee {
            if let Some(b) = self.system.arms[*a].base() {
                set.insert(b);
            }
        }
        set
    }

    /// The commands of the step at fraction `alpha` of the request and `beta` of the followers'
    /// feedback.
    fn candidate(&self, alpha: f64, beta: f64) -> Candidate {
        let m = self.system.m();
        let mut commands = vec![BaseVelocity::ZERO; m];
        let mut integrals = Vec::with_capacity(self.followers.len());
        if !self.active {
            integrals.extend(self.followers.iter().map(|f| f.integral));
            return Candidate {
                alpha,
                commands,
                integrals,
            };
        }
        let leader_cmd = self.request.scaled(alpha);
        if let Some(l) = self.leader {
            commands[l] = leader_cmd;
        }
        let leader = self
            .leader
            .and_then(|l| Some((l, Planar::from_pose(&self.world_from_base[l]?))));
        for f in self.followers {
            let (Some((l, wl)), Some(wf)) = (leader, self.world_from_base[f.base]) else {
                integrals.push(f.integral);
                continue;
            };
            let wf = Planar::from_pose(&wf);
            let fd = self.dynamics(f.base);
            let ld = self.dynamics(l);
            // The situation when this command starts to act on the follower.
            let lead = fd.delay;
            let (l_then, lv, la) = advance(ld, &self.logs[l], self.now, leader_cmd, lead);
            let (f_then, _, _) =
                advance(fd, &self.logs[f.base], self.now, BaseVelocity::ZERO, lead);
            let world_from_leader_then = wl.compose(l_then);
            let desired = f.desired(world_from_leader_then);
            let desired_now = f.desired(wl);
            let input = FollowerInput {
                desired_now,
                carried_command: carried_velocity(wl, leader_cmd, desired_now.xy()),
                desired,
                desired_velocity: carried_velocity(world_from_leader_then, lv, desired.xy()),
                desired_accel: carried_velocity(world_from_leader_then, la, desired.xy()),
                predicted: wf.compose(f_then),
                time_constant: fd.time_constant,
                holonomic: self.system.bases[f.base].kind.holonomic(),
                dt: self.dt,
            };
            let mut integral = f.integral;
            let (total, ff) = follower_command(&self.config.follower, &input, &mut integral);
            // What the follower must achieve, divided by its identified speed gain: what it must
            // be told.
            let gain = match self.config.follower.law {
                crate::config::FollowerLaw::ClosedLoop => self.logs[f.base].gain(),
                // The paper's open loop knows nothing of the follower's actual speed.
                crate::config::FollowerLaw::OpenLoop => [1.0; 3],
            };
            let blended = BaseVelocity::from_array([0, 1, 2].map(|i| {
                (ff.to_array()[i] + beta * (total.to_array()[i] - ff.to_array()[i]))
                    / gain[i].max(0.1)
            }));
            let base = &self.system.bases[f.base];
            let (capped, _) = cap_velocity(blended, base.max_velocity);
            let (from, room) = self.speed_up_room(f.base);
            let (limited, _) = limit_speed_up(capped, from, room);
            commands[f.base] = limited;
            integrals.push(integral);
        }
        Candidate {
            alpha,
            commands,
            integrals,
        }
    }

    /// How the step of `candidate` fares: the reach margins along the stop prediction and the
    /// steady-state target speeds.
    fn check(&self, candidate: &Candidate, scratch: &mut Scratch) -> Check {
        let paths = &mut scratch.paths;
        let sys = self.system;
        let hold = self.config.reach_lookahead_s.max(self.dt);
        let predicted = self.predicted_bases();
        let horizon = hold
            + predicted
                .iter()
                .map(|b| self.dynamics(b).settle_time())
                .fold(0.0, f64::max);
        paths.resize_with(sys.m(), Vec::new);
        for (b, path) in paths.iter_mut().enumerate() {
            path.clear();
            if predicted.contains(b) {
                coast(
                    self.dynamics(b),
                    &self.logs[b],
                    self.now,
                    candidate.commands[b],
                    hold,
                    SAMPLE,
                    horizon,
                    path,
                );
            }
        }
        // Beyond the last base coming to rest nothing changes any more.
        let samples = paths.iter().map(Vec::len).max().unwrap_or(0).max(2);
        let twist = self.twist.scaled(candidate.alpha);
        let carried = matches!(
            self.group,
            Group::BaseCarriesObject | Group::BasesCarryObject
        );
        // Every predicted base's world pose and prediction uncertainty at every sample, once.
        let world: Vec<Option<(Vec<Iso>, Vec<f64>)>> = (0..sys.m())
            .map(|b| {
                let now = self.world_from_base[b]?;
                let path = &paths[b];
                let rest = Planar {
                    x: 0.0,
                    y: 0.0,
                    yaw: 0.0,
                };
                let heading = crate::geometry::heading(&now.rotation);
                let (s, c) = heading.sin_cos();
                let mut poses = Vec::with_capacity(samples);
                let mut unc = Vec::with_capacity(samples);
                for k in 0..samples {
                    let d = path
                        .get(k)
                        .or(path.last())
                        .map_or(rest, |p| p.now_from_base);
                    let t = now.translation.vector
                        + nalgebra::Vector3::new(c * d.x - s * d.y, s * d.x + c * d.y, 0.0);
                    let q = nalgebra::UnitQuaternion::from_axis_angle(
                        &nalgebra::Vector3::z_axis(),
                        d.yaw,
                    ) * now.rotation;
                    poses.push(Iso::from_parts(nalgebra::Translation3::from(t), q));
                    unc.push(self.uncertainty(b, d, candidate.commands[b], scratch.sway_now[b]));
                }
                Some((poses, unc))
            })
            .collect();
        // The object at every sample.
        let objects: Vec<Iso> = (0..samples)
            .map(|k| {
                let t = k as f64 * SAMPLE;
                match (self.group, self.leader) {
                    (Group::Cooperative, _) => apply_twist(
                        &self.world_from_object,
                        &twist,
                        t.min(hold),
                        self.axes.0,
                        self.axes.1,
                    ),
                    (_, Some(l)) if carried => match (&world[l], self.world_from_base[l]) {
                        (Some((poses, _)), Some(now)) => {
                            poses[k] * now.inverse() * self.world_from_object
                        }
                        _ => self.world_from_object,
                    },
                    _ => self.world_from_object,
                }
            })
            .collect();
        let leader_unc = |k: usize| match (self.leader, carried) {
            (Some(l), true) => world[l].as_ref().map_or(0.0, |(_, u)| u[k]),
            _ => 0.0,
        };
        let mut check = Check::default();
        for (a, g) in &self.object.object_from_ee {
            let arm = &sys.arms[*a];
            let own = arm.base();
            let mut worst = f64::INFINITY;
            for (k, object) in objects.iter().enumerate() {
                let (world_from_mount, mut uncertainty) = match own {
                    Some(b) => match &world[b] {
                        Some((poses, unc)) => (arm.world_from_mount(|_| Some(poses[k])), unc[k]),
                        None => (None, 0.0),
                    },
                    None => (arm.world_from_mount(|_| None), 0.0),
                };
                let Some(world_from_mount) = world_from_mount else {
                    continue;
                };
                if own != self.leader {
                    uncertainty += leader_unc(k);
                }
                let p = world_from_mount.inverse_transform_point(&nalgebra::Point3::from(
                    (object * g).translation.vector,
                ));
                worst = worst.min(arm.reach.margin(&p.coords) - uncertainty);
            }
            // Group 6: the followers will go on to their formation poses.
            if self.group == Group::BasesObjectFixed
                && let (Some(b), Some(l)) = (own, self.leader)
                && let Some(f) = self.followers.iter().find(|f| f.base == b)
                && let Some((poses, _)) = &world[l]
                && let Some(wl) = poses.last()
                && let Some(wf) = self.world_from_base[b]
            {
                let desired = f.desired(Planar::from_pose(wl));
                let settled = move_base(&wf, Planar::from_pose(&wf).inverse().compose(desired));
                if let Some(wm) = arm.world_from_mount(|_| Some(settled)) {
                    let target = wm.inverse() * self.world_from_object * g;
                    worst = worst.min(arm.reach.margin(&target.translation.vector));
                }
            }
            check.reach.push(worst);
            check
                .speed
                .push(self.steady_speed(*a, g, candidate, &twist));
        }
        check
    }

    /// How much of an arm's reach margin the prediction of base `b` may be wrong by: its speed
    /// tolerance times how far it moves, plus its gait sway.
    fn uncertainty(&self, b: usize, delta: Planar, command: BaseVelocity, sway_now: f64) -> f64 {
        let d = self.dynamics(b);
        let lever = 1.0; // metres from the base origin to a grasp, generously
        d.speed_tolerance * (delta.x.abs() + delta.y.abs() + lever * delta.yaw.abs())
            + d.sway_at(command).max(sway_now)
    }

    /// Steady-state speed (m/s) and angular speed (rad/s) of arm `a`'s target if every base
    /// moved at its command of `candidate` (times its identified speed gain, at least 1) and the
    /// object at `twist`, with the gait sway of the bases it rides on or follows added in the
    /// sway's own (sideways) direction, whichever way makes it faster.
    fn steady_speed(&self, a: usize, g: &Iso, candidate: &Candidate, twist: &Twist) -> (f64, f64) {
        let arm = &self.system.arms[a];
        let carried = matches!(
            self.group,
            Group::BaseCarriesObject | Group::BasesCarryObject
        );
        let achieved = |b: usize| {
            let gain = self.logs[b].gain();
            BaseVelocity::from_array(
                [0, 1, 2].map(|i| candidate.commands[b].to_array()[i] * gain[i].max(1.0)),
            )
        };
        let moved = |b: usize, h: f64| -> Option<Iso> {
            let now = self.world_from_base[b]?;
            Some(move_base(&now, achieved(b).displacement(h)))
        };
        let target_at = |h: f64| -> Option<Iso> {
            let world_from_mount = match arm.base() {
                Some(b) => arm.world_from_mount(|_| moved(b, h))?,
                None => arm.world_from_mount(|_| None)?,
            };
            let world_from_object = match (self.group, self.leader) {
                (Group::Cooperative, _) => {
                    apply_twist(&self.world_from_object, twist, h, self.axes.0, self.axes.1)
                }
                (_, Some(l)) if carried => {
                    let now = self.world_from_base[l]?;
                    moved(l, h)? * now.inverse() * self.world_from_object
                }
                _ => self.world_from_object,
            };
            Some(world_from_mount.inverse() * world_from_object * g)
        };
        let (Some(p0), Some(p1)) = (target_at(0.0), target_at(SPEED_PROBE)) else {
            return (0.0, 0.0);
        };
        let v = (p1.translation.vector - p0.translation.vector) / SPEED_PROBE;
        let w = p0.rotation.angle_to(&p1.rotation) / SPEED_PROBE;
        // Sway: each base it depends on shakes the target along that base's sideways axis,
        // seen from the arm's mount.
        let mut sway = nalgebra::Vector3::zeros();
        let mount_from_world = arm
            .world_from_mount(|b| self.world_from_base[b])
            .map(|m| m.inverse().rotation);
        let mut add = |b: usize| {
            let speed = self.dynamics(b).sway_speed_at(achieved(b));
            if let (Some(wb), Some(mw)) = (self.world_from_base[b], mount_from_world) {
                sway += mw * (wb.rotation * nalgebra::Vector3::y()) * speed;
            }
        };
        if let Some(b) = arm.base() {
            add(b);
        }
        if let (Some(l), true) = (self.leader, carried)
            && arm.base() != Some(l)
        {
            add(l);
        }
        ((v + sway).norm().max((v - sway).norm()), w)
    }

    /// Whether `check` is acceptable for a step at fraction `alpha`. Where a target would come
    /// too close to its boundary (or too fast), the do-nothing step decides: what is already
    /// coming anyway may not be made worse. `rest` is computed when first needed.
    fn acceptable(
        &self,
        alpha: f64,
        check: &Check,
        rest: &mut Option<Check>,
        scratch: &mut Scratch,
    ) -> bool {
        let l = &self.config.limits;
        let need = l.reach_floor_m + l.reach_soft_m * alpha;
        let k = 1.0 - l.arm_speed_headroom;
        for (i, ((m, (v, w)), (a, _))) in check
            .reach
            .iter()
            .zip(&check.speed)
            .zip(self.object.object_from_ee.iter())
            .enumerate()
        {
            let arm = &self.system.arms[*a];
            let (vmax, wmax) = (arm.max_speed * k, arm.max_angular_speed * k);
            if *m >= need && *v <= vmax + 1e-9 && *w <= wmax + 1e-9 {
                continue;
            }
            let rest = match rest {
                Some(r) => &*r,
                None => rest.insert(self.check(&self.candidate(0.0, 0.0), scratch)),
            };
            let (m0, (v0, w0)) = (rest.reach[i], rest.speed[i]);
            let ok =
                *m >= need.min(m0 - 1e-9) && *v <= vmax.max(v0) + 1e-9 && *w <= wmax.max(w0) + 1e-9;
            if !ok {
                return false;
            }
        }
        true
    }

    /// Closed-form caps on `alpha`, each with the limit it stands for (its margin filled in once
    /// `alpha` is known): the leader's acceleration, the followers' velocity and acceleration,
    /// the arms' measured lag. Also the sideways speed each skid-steer follower is asked for
    /// per unit of `alpha`, which it cannot give.
    fn caps(&self) -> (Vec<Cap>, Vec<(usize, f64)>) {
        let mut caps = Vec::new();
        let mut sideways = Vec::new();
        let l = &self.config.limits;
        let mut push = |cap: f64, part: Part, kind: LimitKind| {
            if cap < 1.0 {
                caps.push((
                    cap.max(0.0),
                    Limit {
                        part,
                        kind,
                        margin: 0.0,
                    },
                ));
            }
        };
        // The leader speeds up no faster than its acceleration limit.
        if let Some(lead) = self.leader {
            let (from, room) = self.speed_up_room(lead);
            push(
                accel_cap(self.request, from, room),
                Part::Base(lead),
                LimitKind::BaseAccel,
            );
        }
        // Followers: the formation's feed-forward within their limits, with headroom.
        if let Some((lead_base, wl)) = self
            .leader
            .and_then(|lead| Some((lead, Planar::from_pose(&self.world_from_base[lead]?))))
        {
            for f in self.followers {
                let Some(wf) = self.world_from_base[f.base] else {
                    continue;
                };
                let wf = Planar::from_pose(&wf);
                let base = &self.system.bases[f.base];
                let tol = 1.0 + base.dynamics.speed_tolerance;
                let k = 1.0 - l.follower_headroom;
                let body = |u: BaseVelocity| {
                    let c = carried_velocity(wl, u, f.desired(wl).xy());
                    let v = Rotation2::new(-wf.yaw) * c.linear;
                    [v.x, v.y, c.yaw_rate]
                };
                // The formation asks of the follower what the leader does, carried: its speed,
                // and the acceleration the leader's response makes (from the leader's velocity
                // when the command arrives, over its lag).
                let want = body(self.request);
                let (lead_from, _) = self.speed_up_room(lead_base);
                let before = body(lead_from);
                let lead_tau = self.dynamics(lead_base).time_constant.max(self.dt);
                let max_v = base.max_velocity.to_array();
                let max_a = base.max_accel.to_array();
                let mut speed_cap: f64 = 1.0;
                let mut accel: f64 = 1.0;
                for i in 0..3 {
                    if i == 1 && !base.kind.holonomic() {
                        // It cannot follow sideways at all: its arm absorbs it (the reach
                        // limit decides how far), reported as such.
                        if want[1].abs() > 1e-6 {
                            sideways.push((f.base, want[1].abs()));
                        }
                        continue;
                    }
                    let r = want[i].abs() * tol;
                    if r > max_v[i] * k {
                        speed_cap = speed_cap.min(max_v[i] * k / r);
                    }
                    // A leader command step of `x` accelerates the leader at `x / lead_tau`;
                    // carried, the follower must manage that much.
                    accel = accel.min(accel_cap_axis(want[i], before[i], max_a[i] * k * lead_tau));
                }
                push(speed_cap, Part::Base(f.base), LimitKind::FollowerSpeed);
                push(accel, Part::Base(f.base), LimitKind::FollowerAccel);
            }
        }
        // Arms measured lagging their targets.
        let span = (l.arm_lag_stop_m - l.arm_lag_slow_m).max(1e-6);
        for (a, _) in &self.object.object_from_ee {
            let (Some(target), Some(ee)) = (self.last_targets[*a], self.mount_from_ee[*a]) else {
                continue;
            };
            let lag = (target.translation.vector - ee.translation.vector).norm();
            if lag > l.arm_lag_slow_m {
                let cap = (1.0 - (lag - l.arm_lag_slow_m) / span).clamp(0.0, 1.0);
                caps.push((
                    cap,
                    Limit {
                        part: Part::Arm(*a),
                        kind: LimitKind::ArmLag,
                        margin: l.arm_lag_stop_m - lag,
                    },
                ));
            }
        }
        (caps, sideways)
    }

    /// Plans the step.
    pub(crate) fn plan(&self) -> Plan {
        let mut limits = Vec::new();
        let mut scratch = Scratch {
            paths: Vec::new(),
            sway_now: (0..self.system.m())
                .map(|b| self.dynamics(b).sway_at(self.model_velocity(b)))
                .collect(),
        };
        let mut rest: Option<Check> = None;
        let asked = self.active && (!self.request.is_zero() || !self.twist.is_zero());
        let (caps, sideways) = if asked {
            self.caps()
        } else {
            (Vec::new(), Vec::new())
        };
        let hi = if asked {
            caps.iter().map(|(c, _)| *c).fold(1.0, f64::min)
        } else {
            0.0
        };
        let mut last: Option<(f64, f64, Check)> = None;
        let mut fits = |alpha: f64, beta: f64, scratch: &mut Scratch| {
            let c = self.candidate(alpha, beta);
            let check = self.check(&c, scratch);
            let ok = self.acceptable(alpha, &check, &mut rest, scratch);
            if ok {
                last = Some((alpha, beta, check));
            }
            ok
        };
        let mut beta = 1.0;
        let alpha = if fits(hi, 1.0, &mut scratch) {
            hi
        } else {
            // Start from where the last tick ended: the answer moves little from tick to tick.
            let warm = self.previous_alpha.clamp(0.0, hi);
            if warm > 0.0 && warm < hi && fits(warm, 1.0, &mut scratch) {
                bisect(warm, hi, |a| fits(a, 1.0, &mut scratch))
            } else if fits(0.0, 1.0, &mut scratch) {
                bisect(0.0, if warm > 0.0 { warm } else { hi }, |a| {
                    fits(a, 1.0, &mut scratch)
                })
            } else {
                beta = largest_feasible(1.0, |b| fits(0.0, b, &mut scratch));
                0.0
            }
        };
        // The caps that decided: those no larger than what was let through. Fraction-valued
        // limits say how much of the request went through (margin = fraction − 1).
        for (cap, mut limit) in caps {
            if cap <= alpha + 1e-6 {
                if limit.kind != LimitKind::ArmLag {
                    limit.margin = cap - 1.0;
                }
                limits.push(limit);
            }
        }
        for (b, per_alpha) in sideways {
            if alpha * per_alpha > 0.005 {
                limits.push(Limit {
                    part: Part::Base(b),
                    kind: LimitKind::FollowerSideways,
                    margin: -alpha * per_alpha,
                });
            }
        }
        let chosen = self.candidate(alpha, beta);
        let check = match last {
            Some((a, b, c)) if a == alpha && b == beta => c,
            _ => self.check(&chosen, &mut scratch),
        };
        let soft = self.config.limits.reach_soft_m;
        let mut stop_margins = vec![None; self.system.n()];
        for (((a, _), m), (v, w)) in self
            .object
            .object_from_ee
            .iter()
            .zip(&check.reach)
            .zip(&check.speed)
        {
            stop_margins[*a] = Some(*m);
            let arm = &self.system.arms[*a];
            let k = 1.0 - self.config.limits.arm_speed_headroom;
            if asked && *m < soft + self.config.limits.reach_floor_m {
                limits.push(Limit {
                    part: Part::Arm(*a),
                    kind: LimitKind::Reach,
                    margin: *m,
                });
            }
            if asked && alpha < hi && *v >= arm.max_speed * k - 1e-3 {
                limits.push(Limit {
                    part: Part::Arm(*a),
                    kind: LimitKind::Speed,
                    margin: arm.max_speed * k - v,
                });
            }
            if asked && alpha < hi && *w >= arm.max_angular_speed * k - 1e-3 {
                limits.push(Limit {
                    part: Part::Arm(*a),
                    kind: LimitKind::AngularSpeed,
                    margin: arm.max_angular_speed * k - w,
                });
            }
        }
        Plan {
            alpha,
            beta,
            twist: self.twist.scaled(alpha),
            commands: chosen.commands,
            integrals: chosen.integrals,
            limits,
            stop_margins,
        }
    }
}

/// The largest fraction of `request` that speeds up beyond `from` by no more than `room` on
/// any axis (slowing down is never limited); see [`Planner::speed_up_room`].
pub(crate) fn accel_cap(request: BaseVelocity, from: BaseVelocity, room: BaseVelocity) -> f64 {
    let (r, p, a) = (request.to_array(), from.to_array(), room.to_array());
    (0..3)
        .map(|i| accel_cap_axis(r[i], p[i], a[i]))
        .fold(1.0, f64::min)
}

/// [`accel_cap`] for one axis.
fn accel_cap_axis(request: f64, from: f64, room: f64) -> f64 {
    if request == 0.0 {
        return 1.0;
    }
    // From `from`, or from rest when the request reverses the direction.
    let start = if request * from > 0.0 {
        from.abs()
    } else {
        0.0
    };
    let reachable = start + room.max(0.0);
    if request.abs() <= reachable {
        1.0
    } else {
        (reachable / request.abs()).clamp(0.0, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn acceleration_cap_limits_speeding_up_only() {
        let room = BaseVelocity::from_array([0.1, 0.1, 0.2]);
        let go = BaseVelocity::from_array([0.5, 0.0, 0.0]);
        assert!((accel_cap(go, BaseVelocity::ZERO, room) - 0.2).abs() < 1e-12);
        assert_eq!(accel_cap(go, go, room), 1.0);
        assert_eq!(
            accel_cap(BaseVelocity::ZERO, go, room),
            1.0,
            "stopping is free"
        );
        let back = BaseVelocity::from_array([-0.5, 0.0, 0.0]);
        assert!(
            (accel_cap(back, go, room) - 0.2).abs() < 1e-12,
            "reversal from rest"
        );
    }
}
