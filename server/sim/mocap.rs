//! Simulated motion capture: sampling rate, Gaussian noise, dropouts and latency.

use crate::config::SimMocapConfig;
use crate::control::Stamped;
use crate::geometry::Iso;
use nalgebra::{Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::collections::VecDeque;

/// The motion-capture model.
#[derive(Clone, Debug)]
pub(super) struct MocapModel {
    period: f64,
    next_sample: f64,
    noise_position: f64,
    noise_angle: f64,
    latency: f64,
    dropout: f64,
    /// Captured samples not yet delivered: (deliver at, body, sample).
    in_flight: VecDeque<(f64, usize, Stamped)>,
    /// Latest delivered sample per body.
    latest: Vec<Option<Stamped>>,
}

impl MocapModel {
    /// A model for `bodies` tracked bodies.
    pub(super) fn new(config: &SimMocapConfig, bodies: usize) -> Self {
        MocapModel {
            period: 1.0 / config.rate_hz,
            next_sample: 0.0,
            noise_position: config.noise_position_m,
            noise_angle: config.noise_angle_rad,
            latency: config.latency_s,
            dropout: config.dropout_probability,
            in_flight: VecDeque::new(),
            latest: vec![None; bodies],
        }
    }

    fn normal(sigma: f64, rng: &mut ChaCha8Rng) -> f64 {
        if sigma <= 0.0 {
            return 0.0;
        }
        Normal::new(0.0, sigma).map_or(0.0, |n| n.sample(rng))
    }

    /// Captures the bodies' true poses when a sample is due at `now`.
    pub(super) fn sample(&mut self, now: f64, world_from_body: &[Iso], rng: &mut ChaCha8Rng) {
        if now + 1e-12 < self.next_sample {
            return;
        }
        self.next_sample += self.period;
        if self.next_sample < now {
            self.next_sample = now + self.period;
        }
        for (i, truth) in world_from_body.iter().enumerate() {
            if self.dropout > 0.0 && rng.random::<f64>() < self.dropout {
                continue;
            }
            let dp = Vector3::new(
                Self::normal(self.noise_position, rng),
                Self::normal(self.noise_position, rng),
                Self::normal(self.noise_position, rng),
            );
            let da = Vector3::new(
                Self::normal(self.noise_angle, rng),
                Self::normal(self.noise_angle, rng),
                Self::normal(self.noise_angle, rng),
            );
            let pose = Iso::from_parts(
                Translation3::from(truth.translation.vector + dp),
                UnitQuaternion::from_scaled_axis(da) * truth.rotation,
            );
            self.in_flight
                .push_back((now + self.latency, i, Stamped { pose, stamp: now }));
        }
        // Bound memory if nobody reads.
        while self.in_flight.len() > 100_000 {
            self.in_flight.pop_front();
        }
    }

    /// Writes the latest sample of each body delivered by `now`.
    pub(super) fn delivered(&mut self, now: f64, out: &mut [Option<Stamped>]) {
        while let Some((at, i, s)) = self.in_flight.front().copied() {
            if at > now + 1e-12 {
                break;
            }
            self.in_flight.pop_front();
            if let Some(slot) = self.latest.get_mut(i) {
                *slot = Some(s);
            }
        }
        for (o, l) in out.iter_mut().zip(&self.latest) {
            *o = *l;
        }
    }
}
