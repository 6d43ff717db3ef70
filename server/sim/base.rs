//! Simulated mobile bases: holonomic, skid-steer and legged.

use crate::config::SimBaseSetup;
use crate::geometry::{BaseVelocity, Iso, move_base};
use crate::system::Base;
use crate::system::BaseKind;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;
use std::f64::consts::PI;

/// One simulated base's state and model parameters.
#[derive(Clone, Debug)]
pub(crate) struct SimBaseState {
    /// True pose.
    pub world_from_base: Iso,
    /// True body velocity (the lagged, error-scaled command; without the gait sway).
    pub velocity: BaseVelocity,
    holonomic: bool,
    time_constant: f64,
    delay: f64,
    speed_error: f64,
    legged: bool,
    gait_hz: f64,
    gait_sway: f64,
    gait_phase: f64,
    max_speed: f64,
    /// Commands with the time they were sent, oldest first; the front one is in force.
    commands: VecDeque<(f64, BaseVelocity)>,
}

impl SimBaseState {
    /// A base at its configured initial pose with the defaults of its kind.
    pub(crate) fn new(base: &Base, setup: &SimBaseSetup, rng: &mut ChaCha8Rng) -> Self {
        let legged = base.kind == BaseKind::Legged;
        let world_from_base = setup.world_from_base;
        let model = setup.model;
        SimBaseState {
            world_from_base,
            velocity: BaseVelocity::ZERO,
            holonomic: base.kind.holonomic(),
            time_constant: model.time_constant_s,
            delay: model.delay_s,
            speed_error: model.speed_error,
            legged,
            gait_hz: model.gait_hz,
            gait_sway: model.gait_sway_m,
            gait_phase: rng.random_range(0.0..2.0 * PI),
            max_speed: base
                .max_velocity
                .forward
                .max(base.max_velocity.lateral)
                .max(1e-6),
            commands: VecDeque::from([(f64::NEG_INFINITY, BaseVelocity::ZERO)]),
        }
    }

    /// Receives a velocity command at time `now`.
    pub(crate) fn command(&mut self, now: f64, v: BaseVelocity) {
        // Keep at most a few seconds of history (the delay is at most 2 s).
        while self.commands.len() > 4096 {
            self.commands.pop_front();
        }
        self.commands.push_back((now, v));
    }

    /// The command in force at `now` (sent at least `delay` ago).
    fn effective(&mut self, now: f64) -> BaseVelocity {
        while self.commands.len() > 1 && self.commands[1].0 <= now - self.delay {
            self.commands.pop_front();
        }
        self.commands.front().map_or(BaseVelocity::ZERO, |c| c.1)
    }

    /// Integrates one step.
    pub(crate) fn step(&mut self, now: f64, dt: f64, rng: &mut ChaCha8Rng) {
        let mut target = self.effective(now);
        if !self.holonomic {
            target.lateral = 0.0;
        }
        let k = 1.0 + self.speed_error;
        let target = BaseVelocity {
            forward: target.forward * k,
            lateral: target.lateral * k,
            yaw_rate: target.yaw_rate * k,
        };
        let a = 1.0 - (-dt / self.time_constant.max(1e-6)).exp();
        self.velocity = BaseVelocity {
            forward: self.velocity.forward + a * (target.forward - self.velocity.forward),
            lateral: self.velocity.lateral + a * (target.lateral - self.velocity.lateral),
            yaw_rate: self.velocity.yaw_rate + a * (target.yaw_rate - self.velocity.yaw_rate),
        };
        let mut v = self.velocity;
        if self.legged {
            // Gait: a lateral sway whose amplitude grows with speed (a bounded oscillation of
            // position, as a velocity d/dt(A sin wt) = A w cos wt), plus a little footfall noise.
            let speed = (v.forward.powi(2) + v.lateral.powi(2)).sqrt();
            let frac = (speed / self.max_speed).min(1.0);
            let w = 2.0 * PI * self.gait_hz;
            self.gait_phase = (self.gait_phase + w * dt) % (2.0 * PI);
            v.lateral += self.gait_sway * frac * w * self.gait_phase.cos();
            if frac > 0.0 {
                v.yaw_rate += frac * 0.02 * (rng.random::<f64>() - 0.5);
            }
        }
        self.world_from_base = move_base(&self.world_from_base, v.displacement(dt));
    }
}
