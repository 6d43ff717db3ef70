//! The embedded simulator (DESIGN §8): what every unit without a `rosbridge` section runs on.
//!
//! One [`SimWorld`] holds every simulated base and arm, the simulated motion-capture system and
//! the object's ground truth. It advances in fixed 1 ms internal steps, so for a given seed and
//! the same sequence of commands and times it produces the same poses: a run is reproducible.
//! The world is shared (behind a mutex that only the control-loop thread takes) by small driver
//! handles that implement the back-end traits: [`SimBase`] (`MobileBase`), [`SimArm`]
//! (`Manipulator`), [`SimMocap`] (`PoseSource`) and [`SimStepper`] (`Steppable`).
//!
//! Models:
//! - bases follow their velocity command through a transport delay and a first-order lag, with
//!   a systematic speed error; skid-steer bases cannot move sideways; legged bases also sway
//!   sideways and bob at their gait frequency while walking (the causes of the paper's
//!   open-loop follower drift, Figure 13);
//! - arms move their EE toward the target with feed-forward of the target's rate plus a
//!   first-order convergence, limited to the arm's EE speeds and kept inside its reach;
//! - motion capture samples every tracked body at its rate, adds Gaussian noise, drops samples
//!   with a probability, and delivers them after its latency;
//! - the object: when the runtime reports a grasp, the simulator records the true EE distances
//!   and reports the grasp strain (largest change of any of them) and the object's true pose.

mod arm;
mod base;
mod gripper;
mod mocap;

pub(crate) use arm::SimArmState;
pub(crate) use base::SimBaseState;

use crate::backend::{Backends, Gripper, Link, Manipulator, MobileBase, PoseSource, Steppable};
use crate::config::SimPlan;
use crate::control::Stamped;
use crate::control::gripper::GripperState;
use crate::control::object::{object_frame, pairwise};
use crate::geometry::{BaseVelocity, Iso};
use crate::sets::ArmSet;
use crate::system::System;
use gripper::SimGripperState;
use mocap::MocapModel;
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::{Arc, Mutex, MutexGuard};

/// Internal integration step, seconds.
pub(crate) const SIM_STEP: f64 = 0.001;

pub(crate) use crate::backend::ObjectTruth;

/// Every simulated base and arm, the mocap system and the object truth.
#[derive(Debug)]
pub struct SimWorld {
    system: Arc<System>,
    time: f64,
    steps: u64,
    bases: Vec<SimBaseState>,
    arms: Vec<SimArmState>,
    grippers: Vec<Option<SimGripperState>>,
    mocap: MocapModel,
    grasp: Option<(ArmSet, Vec<f64>)>,
    object: Option<ObjectTruth>,
    rng: ChaCha8Rng,
}

impl SimWorld {
    /// A world at the initial poses of the plan (the config's `sim` sections).
    pub fn new(system: Arc<System>, plan: &SimPlan) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(plan.seed);
        let bases = system
            .bases
            .iter()
            .zip(&plan.bases)
            .map(|(b, setup)| SimBaseState::new(b, setup, &mut rng))
            .collect();
        let arms = plan.arms.iter().map(SimArmState::new).collect();
        let grippers = plan
            .arms
            .iter()
            .map(|a| a.gripper.as_ref().map(SimGripperState::new))
            .collect();
        let mocap = MocapModel::new(&plan.mocap, system.m());
        SimWorld {
            system,
            time: 0.0,
            steps: 0,
            bases,
            arms,
            grippers,
            mocap,
            grasp: None,
            object: None,
            rng,
        }
    }

    /// Simulated time, seconds.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Advances in fixed steps up to `now` (no-op if `now` is not ahead).
    pub fn advance(&mut self, now: f64) {
        // Bound the catch-up so a paused process does not stall the loop for long.
        let target_steps = (now / SIM_STEP).floor().max(0.0) as u64;
        let target_steps = target_steps.min(self.steps + 2000);
        while self.steps < target_steps {
            self.steps += 1;
            self.time = self.steps as f64 * SIM_STEP;
            for b in &mut self.bases {
                b.step(self.time, SIM_STEP, &mut self.rng);
            }
            for (i, a) in self.arms.iter_mut().enumerate() {
                a.step(self.time, SIM_STEP, &self.system.arms[i]);
            }
            for g in self.grippers.iter_mut().flatten() {
                g.step(SIM_STEP);
            }
            let truth: Vec<Iso> = self
                .bases
                .iter()
                .zip(&self.system.bases)
                .map(|(b, sb)| b.world_from_base * sb.base_from_body)
                .collect();
            self.mocap.sample(self.time, &truth, &mut self.rng);
        }
        self.update_object();
    }

    /// True world pose of arm `i`'s EE.
    pub fn world_from_ee(&self, i: usize) -> Option<Iso> {
        let world_from_mount = self.system.arms[i]
            .world_from_mount(|b| self.bases.get(b).map(|s| s.world_from_base))?;
        Some(world_from_mount * self.arms.get(i)?.mount_from_ee)
    }

    /// True pose of base `j`.
    pub fn world_from_base(&self, j: usize) -> Iso {
        self.bases[j].world_from_base
    }

    /// True body velocity of base `j`.
    pub fn base_velocity(&self, j: usize) -> BaseVelocity {
        self.bases[j].velocity
    }

    /// Tells the simulator which arms hold the object (`None`: nothing is held). A new grasp
    /// records the true EE distances the strain is measured from.
    pub fn set_grasp(&mut self, grasp: Option<ArmSet>) {
        match (grasp, &self.grasp) {
            (None, _) => {
                self.grasp = None;
                self.object = None;
            }
            (Some(g), Some((old, _))) if *old == g => {}
            (Some(g), _) => {
                let p = self.ee_positions(g);
                self.grasp = Some((g, pairwise(&p)));
                self.object = None;
                self.update_object();
            }
        }
    }

    /// The object's ground truth, while a grasp is reported.
    pub fn object(&self) -> Option<&ObjectTruth> {
        self.object.as_ref()
    }

    /// True EE pose of arm `i` in its mount frame.
    pub fn mount_from_ee(&self, i: usize) -> Option<Iso> {
        self.arms.get(i).map(|a| a.mount_from_ee)
    }

    /// Holds arm `i` back: from now on it moves at most `fraction` of its speed limits (a
    /// fault to check the strain guard with; 1 restores it).
    pub fn hold_back_arm(&mut self, i: usize, fraction: f64) {
        if let Some(a) = self.arms.get_mut(i) {
            a.speed_fraction = fraction.clamp(0.0, 1.0);
        }
    }

    fn ee_positions(&self, grasp: ArmSet) -> Vec<Vector3<f64>> {
        // Every arm of the system is simulated, so every pose is known.
        grasp
            .iter()
            .filter_map(|a| Some(self.world_from_ee(a)?.translation.vector))
            .collect()
    }

    fn update_object(&mut self) {
        let Some((grasp, rest)) = &self.grasp else {
            return;
        };
        let grasp = *grasp;
        let p = self.ee_positions(grasp);
        let strain = pairwise(&p)
            .iter()
            .zip(rest)
            .map(|(d, d0)| (d - d0).abs())
            .fold(0.0, f64::max);
        let indexed: Vec<(usize, Vector3<f64>)> = grasp.iter().zip(p).collect();
        let Ok((world_from_object, _)) = object_frame(&indexed) else {
            return;
        };
        let max_strain = self
            .object
            .as_ref()
            .map_or(strain, |o| o.max_strain.max(strain));
        // The object is held only while every gripper of the grasp is closed on it.
        let held = grasp.iter().all(|a| {
            self.grippers
                .get(a)
                .copied()
                .flatten()
                .is_none_or(|g| g.closed())
        });
        self.object = Some(ObjectTruth {
            grasp,
            world_from_object,
            strain,
            max_strain,
            held,
        });
    }
}

/// A shared handle on the world.
#[derive(Clone, Debug)]
pub struct SharedWorld(Arc<Mutex<SimWorld>>);

impl SharedWorld {
    /// Shares a world.
    pub fn new(world: SimWorld) -> Self {
        SharedWorld(Arc::new(Mutex::new(world)))
    }

    /// Locks the world (only the control-loop thread and tests take this lock, briefly).
    pub fn lock(&self) -> MutexGuard<'_, SimWorld> {
        // A panic while holding the lock cannot leave the world half-updated in a way that
        // matters more than stopping: recover the guard.
        self.0
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// The driver of base `j`.
    pub fn base(&self, j: usize) -> SimBase {
        SimBase {
            world: self.clone(),
            index: j,
        }
    }

    /// The driver of arm `i`.
    pub fn arm(&self, i: usize) -> SimArm {
        SimArm {
            world: self.clone(),
            index: i,
        }
    }

    /// The simulated motion-capture source.
    pub fn mocap(&self) -> SimMocap {
        SimMocap {
            world: self.clone(),
        }
    }

    /// The stepper the control loop advances.
    /// The gripper of arm `i`, if it has one.
    pub fn gripper(&self, i: usize) -> Option<SimGripper> {
        self.lock().grippers.get(i).copied().flatten()?;
        Some(SimGripper {
            world: self.clone(),
            index: i,
        })
    }

    pub fn stepper(&self) -> SimStepper {
        SimStepper {
            world: self.clone(),
        }
    }

    /// Every part of the world as the back ends the control loop drives: each base, each arm,
    /// the simulated motion capture and the stepper (a system whose units are all simulated).
    pub fn backends(&self) -> Backends {
        let (n, m) = {
            let w = self.lock();
            (w.system.n(), w.system.m())
        };
        Backends {
            bases: (0..m)
                .map(|j| Box::new(self.base(j)) as Box<dyn MobileBase>)
                .collect(),
            arms: (0..n)
                .map(|i| Box::new(self.arm(i)) as Box<dyn Manipulator>)
                .collect(),
            grippers: (0..n)
                .map(|i| self.gripper(i).map(|g| Box::new(g) as Box<dyn Gripper>))
                .collect(),
            poses: Box::new(self.mocap()),
            steppers: vec![Box::new(self.stepper())],
        }
    }
}

/// A simulated base (implements [`MobileBase`]).
#[derive(Debug)]
pub struct SimBase {
    world: SharedWorld,
    index: usize,
}

impl MobileBase for SimBase {
    fn set_velocity(&mut self, now: f64, velocity: BaseVelocity) {
        self.world.lock().bases[self.index].command(now, velocity);
    }

    fn link(&self, _now: f64) -> Link {
        Link::up("sim", "simulated")
    }

    fn odometry(&self) -> Option<crate::backend::Odometry> {
        let w = self.world.lock();
        Some(crate::backend::Odometry {
            velocity: w.bases[self.index].velocity,
            stamp: w.time,
        })
    }
}

impl Drop for SimBase {
    fn drop(&mut self) {
        let mut w = self.world.lock();
        let t = w.time;
        w.bases[self.index].command(t, BaseVelocity::ZERO);
    }
}

/// A simulated arm (implements [`Manipulator`]).
#[derive(Debug)]
pub struct SimArm {
    world: SharedWorld,
    index: usize,
}

impl Manipulator for SimArm {
    fn set_target(&mut self, now: f64, mount_from_ee: &Iso) {
        self.world.lock().arms[self.index].command(now, *mount_from_ee);
    }

    fn ee_pose(&self) -> Option<Stamped> {
        let w = self.world.lock();
        Some(Stamped {
            pose: w.arms[self.index].mount_from_ee,
            stamp: w.time,
        })
    }

    fn link(&self, _now: f64) -> Link {
        Link::up("sim", "simulated")
    }
}

/// Simulated motion capture (implements [`PoseSource`]).
/// A simulated arm's gripper.
#[derive(Debug)]
pub struct SimGripper {
    world: SharedWorld,
    index: usize,
}

impl Gripper for SimGripper {
    fn command(&mut self, _now: f64, close: bool) {
        if let Some(g) = self.world.lock().grippers[self.index].as_mut() {
            g.command(close);
        }
    }

    fn state(&self, _now: f64) -> GripperState {
        self.world.lock().grippers[self.index].map_or(GripperState::Unknown, |g| g.state())
    }

    fn reports(&self) -> bool {
        true
    }

    fn link(&self, _now: f64) -> Link {
        Link::up("sim", "simulated")
    }
}

#[derive(Debug)]
pub struct SimMocap {
    world: SharedWorld,
}

impl PoseSource for SimMocap {
    fn poses(&mut self, now: f64, out: &mut [Option<Stamped>]) {
        self.world.lock().mocap.delivered(now, out);
    }

    fn link(&self, _now: f64) -> Link {
        Link::up("sim", "simulated motion capture")
    }
}

/// Advances the simulated world (implements [`Steppable`]).
#[derive(Debug)]
pub struct SimStepper {
    world: SharedWorld,
}

impl Steppable for SimStepper {
    fn advance(&mut self, now: f64) {
        self.world.lock().advance(now);
    }

    fn after_tick(&mut self, grasp: Option<ArmSet>) {
        self.world.lock().set_grasp(grasp);
    }

    fn object_truth(&self) -> Option<ObjectTruth> {
        self.world.lock().object().cloned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    const TEXT: &str = r#"
[simulator]
seed = 7
[localisation.simulator]
rate_hz = 100
noise_position_m = 0.001
latency_s = 0.02
dropout_probability = 0.2

[[unit]]
id = "dog"
[unit.base]
kind = "legged"
[unit.base.sim]
initial = { p = [0, -1, 0], rpy_deg = [0, 0, 90] }
[unit.arm]
base_from_mount = { p = [0.2, 0, 0.3] }
reach = { shoulder = [0, 0, 0.1], max_radius = 0.8 }
max_speed = 0.5

[[unit]]
id = "cart"
[unit.base]
kind = "skid_steer"
max_velocity = [1, 0, 1]
max_accel = [1, 0, 1]
[unit.arm]
base_from_mount = { p = [0.2, 0, 0.3] }
reach = { shoulder = [0, 0, 0.1], max_radius = 0.8 }
"#;

    fn world() -> (Arc<System>, SimWorld) {
        let plan = crate::config::from_text(TEXT, Path::new("t.toml")).expect("valid");
        let system = Arc::new(plan.system);
        let sim = plan.backends.simulator.expect("simulated");
        let w = SimWorld::new(Arc::clone(&system), &sim);
        (system, w)
    }

    fn run(w: &mut SimWorld) -> Vec<f64> {
        let mut trace = Vec::new();
        let mut out = vec![None; 2];
        for k in 0..500 {
            let t = k as f64 * 0.004;
            w.bases[0].command(
                t,
                BaseVelocity {
                    forward: 0.4,
                    lateral: 0.1,
                    yaw_rate: 0.2,
                },
            );
            w.bases[1].command(
                t,
                BaseVelocity {
                    forward: 0.4,
                    lateral: 0.3,
                    yaw_rate: 0.0,
                },
            );
            w.advance(t);
            w.mocap.delivered(t, &mut out);
            trace.extend(out.iter().flatten().map(|s| s.pose.translation.x + s.stamp));
        }
        trace.push(w.world_from_base(0).translation.y);
        trace
    }

    #[test]
    fn same_seed_same_run() {
        let (_, mut a) = world();
        let (_, mut b) = world();
        assert_eq!(run(&mut a), run(&mut b));
    }

    #[test]
    fn skid_steer_ignores_lateral_and_legged_lags_and_sways() {
        let (_, mut w) = world();
        run(&mut w);
        let cart = w.world_from_base(1);
        // The cart started at the origin facing +x and was told to move sideways too: it did not.
        assert!(cart.translation.y.abs() < 1e-9, "{}", cart.translation.y);
        assert!(cart.translation.x > 0.5);
        // The legged base: delayed and lagging, so after 2 s it covered less than 0.4 m/s * 2 s.
        let dog = w.world_from_base(0);
        let travelled = (dog.translation.vector - Vector3::new(0.0, -1.0, 0.0)).norm();
        assert!(travelled < 0.8 && travelled > 0.3, "{travelled}");
    }

    #[test]
    fn mocap_has_latency_noise_and_dropouts() {
        let (_, mut w) = world();
        let mut out = vec![None; 2];
        let mut seen = 0;
        let mut ages = Vec::new();
        for k in 0..1000 {
            let t = k as f64 * 0.001;
            w.advance(t);
            w.mocap.delivered(t, &mut out);
            if let Some(s) = out[0] {
                ages.push(t - s.stamp);
                seen += 1;
            }
        }
        assert!(seen > 0);
        let min_age = ages.iter().cloned().fold(f64::INFINITY, f64::min);
        assert!(min_age >= 0.02 - 1e-9, "latency respected: {min_age}");
        // With 20 % dropouts at 100 Hz the gap between samples is sometimes 20 ms or more.
        let max_age = ages.iter().cloned().fold(0.0, f64::max);
        assert!(max_age >= 0.04 - 1e-9, "dropouts: {max_age}");
    }

    #[test]
    fn arm_tracks_its_target_within_speed_and_reach() {
        let (system, mut w) = world();
        let start = w.arms[0].mount_from_ee;
        let far = Iso::translation(5.0, 0.0, 0.1);
        let mut prev = start.translation.vector;
        for k in 1..=2000 {
            let t = k as f64 * 0.001;
            w.arms[0].command(t, far);
            w.advance(t);
            let p = w.arms[0].mount_from_ee.translation.vector;
            assert!((p - prev).norm() <= 0.5 * 0.001 + 1e-9, "speed limit");
            assert!(system.arms[0].reach.margin(&p) >= -1e-9, "stays in reach");
            prev = p;
        }
        assert!(
            (prev.x - 0.8).abs() < 0.01,
            "ends at the edge of its reach: {prev:?}"
        );
    }

    #[test]
    fn strain_measures_change_of_ee_distance() {
        let (_, mut w) = world();
        w.advance(0.01);
        w.set_grasp(Some(ArmSet::from_bits(0b11)));
        assert!(w.object().expect("held").strain < 1e-12);
        let mut target = w.arms[0].mount_from_ee;
        target.translation.vector.x -= 0.05;
        for k in 0..1000 {
            let t = 0.01 + k as f64 * 0.001;
            w.arms[0].command(t, target);
            w.advance(t);
        }
        let s = w.object().expect("held").strain;
        assert!(s > 0.01, "moving one arm alone strains the grasp: {s}");
    }
}
