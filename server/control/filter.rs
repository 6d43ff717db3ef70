//! The per-base pose filter: motion-capture jitter out, latency compensated (DESIGN §6).
//!
//! Every grasping arm's target is computed from its base's *measured* pose, so whatever noise
//! the localisation has goes straight into the arm targets and squeezes the object. This is a
//! Kalman filter per base, built around what the console knows of the base:
//! - **position** (world x, y, z): position and velocity, with the velocity change that the
//!   base's dynamics model ([`super::dynamics`]) expects from the commands sent fed in as a
//!   known input, so the filter can trust its prediction (and smooth hard) without lagging
//!   when the base accelerates; what the model does not know (its speed error, a push) is the
//!   process noise `acceleration_noise`;
//! - **gait sway** (legged bases, world x and y): a resonator at the base's gait frequency
//!   (`[unit.base.dynamics] gait_hz`) whose amplitude and phase the filter tracks, so the
//!   sideways sway of a walking base — real motion the arms must compensate — is followed
//!   while broadband noise is not;
//! - **orientation**: an error-state filter on SO(3) (rotation vector and angular velocity per
//!   world axis), the model's yaw-rate change fed in likewise.
//!
//! Samples are filtered at their capture time; the estimate is then predicted to *now* (sway
//! included), which compensates the localisation latency. Lifecycle: one [`PoseFilter`] per
//! base, fed by [`PoseFilter::update`] with every new sample (repeated or older samples are
//! ignored) and read by [`PoseFilter::estimate`] once per tick; a jump larger than the reset
//! thresholds (a relocalisation, a swapped rigid body) or a gap in the samples restarts it.

pub(crate) use crate::config::FilterConfig;
use crate::geometry::{BaseVelocity, Iso, heading};
use nalgebra::{
    Matrix2, Matrix4, Rotation2, Translation3, UnitQuaternion, Vector2, Vector3, Vector4,
};

/// The body velocity the base's dynamics model gives at a time (what
/// [`super::dynamics::CommandLog::model_velocity`] answers).
pub(crate) trait ModelVelocity {
    /// The model's body velocity at `t`.
    fn at(&self, t: f64) -> BaseVelocity;
}

impl<F: Fn(f64) -> BaseVelocity> ModelVelocity for F {
    fn at(&self, t: f64) -> BaseVelocity {
        self(t)
    }
}

/// One horizontal axis: position, velocity and the sway resonator's two components
/// (`sway = a`, `b = da/dt / omega`).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Horizontal {
    x: Vector4<f64>,
    p: Matrix4<f64>,
}

/// One axis of a position-velocity pair (height), or of a rotation error and its rate.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Pair {
    x: Vector2<f64>,
    p: Matrix2<f64>,
}

/// The filter's state at the time of its latest sample.
#[derive(Clone, Copy, Debug, PartialEq)]
struct State {
    stamp: f64,
    horizontal: [Horizontal; 2],
    height: Pair,
    rotation: UnitQuaternion<f64>,
    /// Per world axis: `[error, angular velocity]` (the error is folded into `rotation` after
    /// each update, so it is zero between updates).
    angular: [Pair; 3],
}

/// One base's filter.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct PoseFilter {
    state: Option<State>,
    /// Stamp of the first sample since the last restart.
    since: Option<f64>,
    /// Samples taken in since the start.
    pub samples: u64,
    /// Restarts since the start.
    pub resets: u64,
}

/// The world-frame planar velocity of a base at heading `yaw` moving at body velocity `v`.
fn world_velocity(yaw: f64, v: BaseVelocity) -> Vector2<f64> {
    Rotation2::new(yaw) * Vector2::new(v.forward, v.lateral)
}

/// What the filter needs to know of the base besides the sample: its gait, for the sway
/// resonator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct BaseModel {
    /// Gait frequency of the sway resonator, Hz; 0 for a base that does not sway.
    pub gait_hz: f64,
    /// The sway amplitude expected at the base's speed now, metres (its dynamics' `sway_at`):
    /// the resonator follows a sway of about this size, and lets it die out when the base
    /// stands still.
    pub sway_amplitude: f64,
    /// How far the base's achieved speed may still be from its model's, per axis of its own
    /// frame (forward, lateral, yaw): every velocity change the model predicts is that uncertain.
    pub speed_tolerance: [f64; 3],
}

/// Time constant with which the sway estimate dies out once the base no longer walks, s.
const SWAY_DECAY_S: f64 = 0.2;

fn pair_transition(dt: f64) -> Matrix2<f64> {
    Matrix2::new(1.0, dt, 0.0, 1.0)
}

/// Process noise of a white-noise acceleration of spectral density `q` over `dt`.
fn pair_noise(q: f64, dt: f64) -> Matrix2<f64> {
    Matrix2::new(
        q * dt.powi(3) / 3.0,
        q * dt.powi(2) / 2.0,
        q * dt.powi(2) / 2.0,
        q * dt,
    )
}

impl Pair {
    fn new(value: f64, rate: f64, sigma: f64, rate_sigma: f64) -> Self {
        Pair {
            x: Vector2::new(value, rate),
            p: Matrix2::new(sigma * sigma, 0.0, 0.0, rate_sigma * rate_sigma),
        }
    }

    /// Predicts over `dt` with a known rate change `du` (applied half way through) that may be
    /// off by the fraction `tolerance`.
    fn predict(&mut self, dt: f64, du: f64, q: f64, tolerance: f64) {
        self.x = Vector2::new(self.x[0] + (self.x[1] + 0.5 * du) * dt, self.x[1] + du);
        let f = pair_transition(dt);
        self.p = f * self.p * f.transpose() + pair_noise(q, dt);
        // The model's predicted change may be off by the tolerance: while the model says the
        // base accelerates, its velocity is that much less certain (a random walk whose
        // intensity follows the predicted acceleration).
        if dt > 0.0 {
            self.p[(1, 1)] += (tolerance * du).powi(2) / dt;
        }
    }

    /// Takes in a measurement `z` of the value with variance `r`.
    fn update(&mut self, z: f64, r: f64) {
        let s = self.p[(0, 0)] + r;
        if s <= 0.0 {
            return;
        }
        let k = Vector2::new(self.p[(0, 0)], self.p[(1, 0)]) / s;
        let innovation = z - self.x[0];
        self.x += k * innovation;
        let kh = Matrix2::new(k[0], 0.0, k[1], 0.0);
        self.p = (Matrix2::identity() - kh) * self.p;
    }
}

impl Horizontal {
    fn new(value: f64, rate: f64, sigma: f64, sway: f64, config: &FilterConfig) -> Self {
        let v = config.initial_speed_sigma.powi(2);
        let s = sway.powi(2);
        Horizontal {
            x: Vector4::new(value, rate, 0.0, 0.0),
            p: Matrix4::from_diagonal(&Vector4::new(sigma * sigma, v, s, s)),
        }
    }

    fn transition(dt: f64, omega: f64) -> Matrix4<f64> {
        let (sn, cs) = (omega * dt).sin_cos();
        Matrix4::new(
            1.0, dt, 0.0, 0.0, //
            0.0, 1.0, 0.0, 0.0, //
            0.0, 0.0, cs, sn, //
            0.0, 0.0, -sn, cs,
        )
    }

    fn predict(&mut self, dt: f64, du: f64, omega: f64, base: BaseModel, config: &FilterConfig) {
        let amplitude = base.sway_amplitude;
        let mut f = Self::transition(dt, omega);
        // Standing still, a sway dies out; walking, it wanders in amplitude and phase at a
        // rate proportional to its expected size.
        let wander = config.sway_noise * amplitude;
        if omega > 0.0 && wander <= 1e-9 {
            let k = (-dt / SWAY_DECAY_S).exp();
            for i in 2..4 {
                for j in 0..4 {
                    f[(i, j)] *= k;
                }
            }
        }
        self.x = f * self.x;
        self.x[0] += 0.5 * du * dt;
        self.x[1] += du;
        let mut q = Matrix4::zeros();
        let pn = pair_noise(config.acceleration_noise.powi(2), dt);
        q.fixed_view_mut::<2, 2>(0, 0).copy_from(&pn);
        if omega > 0.0 {
            let s = wander.powi(2) * dt;
            q[(2, 2)] = s;
            q[(3, 3)] = s;
        }
        self.p = f * self.p * f.transpose() + q;
        if dt > 0.0 {
            let tol = base.speed_tolerance[0].max(base.speed_tolerance[1]);
            self.p[(1, 1)] += (tol * du).powi(2) / dt;
        }
    }

    fn update(&mut self, z: f64, r: f64, sway: bool) {
        let h = if sway {
            Vector4::new(1.0, 0.0, 1.0, 0.0)
        } else {
            Vector4::new(1.0, 0.0, 0.0, 0.0)
        };
        let ph = self.p * h;
        let s = h.dot(&ph) + r;
        if s <= 0.0 {
            return;
        }
        let k = ph / s;
        let innovation = z - h.dot(&self.x);
        self.x += k * innovation;
        self.p = (Matrix4::identity() - k * h.transpose()) * self.p;
        if !sway {
            self.x[2] = 0.0;
            self.x[3] = 0.0;
        }
    }

    /// The position the filter estimates (smooth motion plus sway).
    fn position(&self) -> f64 {
        self.x[0] + self.x[2]
    }

    /// The velocity it estimates (smooth motion plus sway), given the gait's `omega`.
    fn velocity(&self, omega: f64) -> f64 {
        self.x[1] + omega * self.x[3]
    }
}

impl State {
    /// The state predicted to `t`, the model's velocity change fed in.
    fn predicted(
        &self,
        t: f64,
        model: &impl ModelVelocity,
        base: BaseModel,
        config: &FilterConfig,
    ) -> State {
        let dt = t - self.stamp;
        if dt <= 0.0 {
            return *self;
        }
        let mut s = *self;
        let yaw0 = heading(&self.rotation);
        let yaw1 = yaw0 + self.angular[2].x[1] * dt;
        let (v0, v1) = (model.at(self.stamp), model.at(t));
        let dv = world_velocity(yaw1, v1) - world_velocity(yaw0, v0);
        let omega = Self::omega(base, config);
        for (axis, h) in s.horizontal.iter_mut().enumerate() {
            h.predict(dt, dv[axis], omega, base, config);
        }
        s.height
            .predict(dt, 0.0, config.acceleration_noise.powi(2), 0.0);
        let dw = [0.0, 0.0, v1.yaw_rate - v0.yaw_rate];
        let q = [
            config.tilt_acceleration_noise,
            config.tilt_acceleration_noise,
            config.yaw_acceleration_noise,
        ];
        let mut turn = Vector3::zeros();
        for (axis, a) in s.angular.iter_mut().enumerate() {
            let w0 = a.x[1];
            a.predict(dt, dw[axis], q[axis].powi(2), base.speed_tolerance[2]);
            turn[axis] = (w0 + 0.5 * dw[axis]) * dt;
            a.x[0] = 0.0;
        }
        s.rotation = UnitQuaternion::from_scaled_axis(turn) * s.rotation;
        s.stamp = t;
        s
    }

    fn omega(base: BaseModel, config: &FilterConfig) -> f64 {
        if config.track_sway && base.gait_hz > 0.0 {
            2.0 * std::f64::consts::PI * base.gait_hz
        } else {
            0.0
        }
    }

    fn pose(&self) -> Iso {
        Iso::from_parts(
            Translation3::new(
                self.horizontal[0].position(),
                self.horizontal[1].position(),
                self.height.x[0],
            ),
            self.rotation,
        )
    }
}

impl PoseFilter {
    /// Takes in a sample `world_from_base` captured at `stamp`. Returns true when it restarted
    /// the filter.
    pub(crate) fn update(
        &mut self,
        config: &FilterConfig,
        base: BaseModel,
        world_from_base: &Iso,
        stamp: f64,
        model: &impl ModelVelocity,
    ) -> bool {
        let restart = match &self.state {
            None => true,
            Some(s) if stamp <= s.stamp => return false,
            Some(s) => stamp - s.stamp > config.reset_gap_s,
        };
        self.samples += 1;
        let fresh = || {
            let t = world_from_base.translation.vector;
            let v = model.at(stamp);
            let w = world_velocity(heading(&world_from_base.rotation), v);
            let sp = config.position_noise_m;
            let sa = config.angle_noise_rad;
            let rate = config.initial_speed_sigma;
            State {
                stamp,
                horizontal: [
                    Horizontal::new(t.x, w.x, sp, base.sway_amplitude, config),
                    Horizontal::new(t.y, w.y, sp, base.sway_amplitude, config),
                ],
                height: Pair::new(t.z, 0.0, sp, rate),
                rotation: world_from_base.rotation,
                // A base barely ever starts out tilting: a tenth of the speed uncertainty.
                angular: [
                    Pair::new(0.0, 0.0, sa, 0.1 * rate),
                    Pair::new(0.0, 0.0, sa, 0.1 * rate),
                    Pair::new(0.0, v.yaw_rate, sa, rate),
                ],
            }
        };
        let Some(prev) = self.state.filter(|_| !restart) else {
            self.state = Some(fresh());
            self.since = Some(stamp);
            self.resets += 1;
            return true;
        };
        let mut s = prev.predicted(stamp, model, base, config);
        let z = world_from_base.translation.vector;
        let r_q = (world_from_base.rotation * s.rotation.inverse()).scaled_axis();
        if (z - s.pose().translation.vector).norm() > config.reset_distance_m
            || r_q.norm() > config.reset_angle_rad
        {
            self.state = Some(fresh());
            self.since = Some(stamp);
            self.resets += 1;
            return true;
        }
        let rp = config.position_noise_m.powi(2);
        let sway = State::omega(base, config) > 0.0;
        s.horizontal[0].update(z.x, rp, sway);
        s.horizontal[1].update(z.y, rp, sway);
        s.height.update(z.z, rp);
        let ra = config.angle_noise_rad.powi(2);
        let mut correction = Vector3::zeros();
        for (axis, a) in s.angular.iter_mut().enumerate() {
            a.update(r_q[axis], ra);
            correction[axis] = a.x[0];
            a.x[0] = 0.0;
        }
        s.rotation = UnitQuaternion::from_scaled_axis(correction) * s.rotation;
        self.state = Some(s);
        false
    }

    /// The estimated `world_from_base` at `now` and its world-frame linear (m/s) and yaw
    /// (rad/s) velocity, if a sample has been taken in.
    pub(crate) fn estimate(
        &self,
        config: &FilterConfig,
        base: BaseModel,
        now: f64,
        model: &impl ModelVelocity,
    ) -> Option<(Iso, Vector3<f64>, f64)> {
        let s = self.state?.predicted(now, model, base, config);
        let omega = State::omega(base, config);
        let linear = Vector3::new(
            s.horizontal[0].velocity(omega),
            s.horizontal[1].velocity(omega),
            s.height.x[1],
        );
        Some((s.pose(), linear, s.angular[2].x[1]))
    }

    /// The base's body velocity at the latest sample without its gait sway (what its speed gain
    /// is learnt from), and that sample's time.
    pub(crate) fn smooth_velocity(
        &self,
        _config: &FilterConfig,
        _base: BaseModel,
        _model: &impl ModelVelocity,
    ) -> Option<(BaseVelocity, f64)> {
        let s = self.state?;
        let yaw = heading(&s.rotation);
        let world = Vector2::new(s.horizontal[0].x[1], s.horizontal[1].x[1]);
        let body = Rotation2::new(-yaw) * world;
        Some((
            BaseVelocity {
                forward: body.x,
                lateral: body.y,
                yaw_rate: s.angular[2].x[1],
            },
            s.stamp,
        ))
    }

    /// Whether the filter has taken in samples for at least `settle_s` since it (re)started:
    /// before that its estimate still carries the noise of its first samples, and an object
    /// established from it would be off by that much for good.
    pub(crate) fn settled(&self, settle_s: f64) -> bool {
        match (self.since, self.state) {
            (Some(since), Some(s)) => s.stamp - since >= settle_s,
            _ => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Planar;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    fn still(_: f64) -> BaseVelocity {
        BaseVelocity::ZERO
    }

    const WHEELS: BaseModel = BaseModel {
        gait_hz: 0.0,
        sway_amplitude: 0.0,
        speed_tolerance: [0.1; 3],
    };

    #[test]
    fn noise_is_reduced_and_a_still_base_stays_put() {
        let config = FilterConfig::default();
        let mut f = PoseFilter::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let n = Normal::new(0.0, 0.0005).expect("normal");
        let a = Normal::new(0.0, 0.002).expect("normal");
        let mut raw = Vec::new();
        let mut filtered = Vec::new();
        for k in 0..1200 {
            let t = k as f64 / 120.0;
            let z = Iso::from_parts(
                Translation3::new(n.sample(&mut rng), n.sample(&mut rng), 0.0),
                UnitQuaternion::from_scaled_axis(Vector3::new(
                    a.sample(&mut rng),
                    a.sample(&mut rng),
                    a.sample(&mut rng),
                )) * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 1.5),
            );
            f.update(&config, WHEELS, &z, t, &still);
            if k > 120 {
                let (e, _, _) = f
                    .estimate(&config, WHEELS, t + 0.012, &still)
                    .expect("estimate");
                let level = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 1.5);
                let tilt = |q: UnitQuaternion<f64>| {
                    let r = (q * level.inverse()).scaled_axis();
                    r.x.hypot(r.y)
                };
                raw.push((z.translation.vector.norm(), tilt(z.rotation)));
                filtered.push((e.translation.vector.norm(), tilt(e.rotation)));
            }
        }
        let rms = |v: &[(f64, f64)], i: usize| {
            (v.iter()
                .map(|x| if i == 0 { x.0 * x.0 } else { x.1 * x.1 })
                .sum::<f64>()
                / v.len() as f64)
                .sqrt()
        };
        assert!(
            rms(&filtered, 0) < 0.5 * rms(&raw, 0),
            "position noise reduced: {} from {}",
            rms(&filtered, 0),
            rms(&raw, 0)
        );
        assert!(
            rms(&filtered, 1) < 0.3 * rms(&raw, 1),
            "orientation noise reduced: {} from {}",
            rms(&filtered, 1),
            rms(&raw, 1)
        );
    }

    #[test]
    fn latency_is_compensated_for_a_base_moving_as_its_model_says() {
        // A base turning on a circle at 0.3 m/s and 0.4 rad/s, sampled at 120 Hz with 20 ms of
        // latency; the model knows the velocity. The estimate at "now" is where it is now.
        let config = FilterConfig::default();
        let v = BaseVelocity::from_array([0.3, 0.0, 0.4]);
        let model = move |_: f64| v;
        let truth = |t: f64| {
            Planar {
                x: 0.0,
                y: 0.0,
                yaw: 0.0,
            }
            .compose(v.displacement(t))
            .to_pose(0.0)
        };
        let mut f = PoseFilter::default();
        let mut worst: f64 = 0.0;
        for k in 0..600 {
            let now = k as f64 * 0.004;
            let stamp = ((now - 0.02) * 120.0).floor() / 120.0;
            if stamp >= 0.0 {
                f.update(&config, WHEELS, &truth(stamp), stamp, &model);
            }
            if now > 1.0 {
                let (e, lin, w) = f.estimate(&config, WHEELS, now, &model).expect("estimate");
                worst = worst.max((e.translation.vector - truth(now).translation.vector).norm());
                assert!(
                    (w - 0.4).abs() < 1e-3 && (lin.norm() - 0.3).abs() < 2e-3,
                    "{w} {lin}"
                );
            }
        }
        assert!(worst < 1e-3, "latency compensated to {worst} m");
    }

    #[test]
    fn an_unmodelled_speed_error_is_tracked() {
        // The model says 0.3 m/s; the base goes 7 % faster.
        let config = FilterConfig::default();
        let mut f = PoseFilter::default();
        let model = |_: f64| BaseVelocity::from_array([0.3, 0.0, 0.0]);
        let mut worst: f64 = 0.0;
        for k in 0..400 {
            let t = k as f64 / 120.0;
            let x = 0.321 * t;
            f.update(&config, WHEELS, &Iso::translation(x, 0.0, 0.0), t, &model);
            let (e, _, _) = f.estimate(&config, WHEELS, t, &model).expect("estimate");
            if t > 2.0 {
                worst = worst.max((e.translation.x - x).abs());
            }
        }
        assert!(worst < 5e-4, "converged on the true speed: {worst}");
    }

    #[test]
    fn a_gait_sway_is_followed_through_the_latency() {
        // A legged base walking straight at 0.3 m/s swaying ±5 mm sideways at its 2.5 Hz gait,
        // sampled at 120 Hz with 12 ms of latency and 0.5 mm of noise.
        let config = FilterConfig::default();
        let legged = BaseModel {
            gait_hz: 2.5,
            sway_amplitude: 0.005,
            speed_tolerance: [0.1; 3],
        };
        let w = 2.0 * std::f64::consts::PI * 2.5;
        let y = |t: f64| 0.005 * (w * t).sin();
        let model = |_: f64| BaseVelocity::from_array([0.3, 0.0, 0.0]);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let n = Normal::new(0.0, 0.0005).expect("normal");
        let mut f = PoseFilter::default();
        let mut err = Vec::new();
        for k in 0..1500 {
            let now = k as f64 * 0.004;
            let stamp = ((now - 0.012) * 120.0).floor() / 120.0;
            if stamp >= 0.0 {
                let z = Iso::translation(0.3 * stamp, y(stamp) + n.sample(&mut rng), 0.0);
                f.update(&config, legged, &z, stamp, &model);
            }
            if now > 2.0 {
                let (e, _, _) = f.estimate(&config, legged, now, &model).expect("estimate");
                err.push(e.translation.y - y(now));
            }
        }
        let rms = (err.iter().map(|e| e * e).sum::<f64>() / err.len() as f64).sqrt();
        assert!(
            rms < 0.6e-3,
            "sway followed within {rms} m RMS (amplitude 5 mm)"
        );
    }

    #[test]
    fn a_jump_or_a_gap_restarts_it_and_old_samples_are_ignored() {
        let config = FilterConfig::default();
        let mut f = PoseFilter::default();
        assert!(f.update(&config, WHEELS, &Iso::identity(), 0.0, &still));
        assert!(!f.update(
            &config,
            WHEELS,
            &Iso::translation(0.001, 0.0, 0.0),
            0.01,
            &still
        ));
        assert!(
            !f.update(
                &config,
                WHEELS,
                &Iso::translation(5.0, 0.0, 0.0),
                0.005,
                &still
            ),
            "older: ignored"
        );
        assert!(
            f.update(
                &config,
                WHEELS,
                &Iso::translation(1.0, 0.0, 0.0),
                0.02,
                &still
            ),
            "a jump restarts"
        );
        let e = f
            .estimate(&config, WHEELS, 0.02, &still)
            .map(|e| e.0.translation.x);
        assert_eq!(e, Some(1.0));
        assert!(
            f.update(
                &config,
                WHEELS,
                &Iso::translation(1.0, 0.0, 0.0),
                1.0,
                &still
            ),
            "a gap restarts"
        );
        assert_eq!(f.resets, 3);
    }
}

#[cfg(test)]
mod stop_tests {
    use super::*;
    use crate::control::dynamics::{BaseDynamics, CommandLog};

    #[test]
    fn a_modelled_stop_is_followed() {
        let config = FilterConfig::default();
        let d = BaseDynamics {
            delay: 0.0,
            time_constant: 0.05,
            speed_tolerance: 0.05,
            sway: 0.0,
            gait_hz: 0.0,
            max_accel: BaseVelocity::from_array([1.0, 1.0, 2.0]),
            max_decel: None,
            max_velocity: BaseVelocity::from_array([1.0, 1.0, 1.5]),
        };
        let mut log = CommandLog::default();
        let mut f = PoseFilter::default();
        // True yaw integrated at 1 ms with the same lag.
        let (mut yaw, mut w) = (0.0f64, 0.0f64);
        let mut worst: f64 = 0.0;
        let mut next_sample = 0.0;
        for k in 0..1500 {
            let now = k as f64 * 0.004;
            let cmd = if now < 4.0 { 0.25 } else { 0.0 };
            let model = |t: f64| log.model_velocity(&d, t);
            // Truth up to now.
            for _ in 0..4 {
                w += (cmd_at(now - 0.004, 4.0) - w) * (1.0 - (-0.001f64 / 0.05).exp());
                yaw += w * 0.001;
            }
            if now >= next_sample {
                let z = Iso::from_parts(
                    Translation3::identity(),
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
                );
                f.update(&config, WHEELS_MODEL, &z, now, &model);
                next_sample += 1.0 / 120.0;
            }
            if now > 1.0 {
                let (e, _, we) = f
                    .estimate(&config, WHEELS_MODEL, now, &model)
                    .expect("estimate");
                let err = (e.rotation
                    * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw).inverse())
                .scaled_axis()
                .z;
                worst = worst.max(err.abs());
                let _ = we;
            }
            log.record(&d, now, BaseVelocity::from_array([0.0, 0.0, cmd]));
        }
        assert!(
            worst < 2e-4,
            "yaw followed through the stop within {worst} rad"
        );
    }

    fn cmd_at(t: f64, stop: f64) -> f64 {
        if t < stop { 0.25 } else { 0.0 }
    }

    const WHEELS_MODEL: BaseModel = BaseModel {
        gait_hz: 0.0,
        sway_amplitude: 0.0,
        speed_tolerance: [0.02; 3],
    };
}
