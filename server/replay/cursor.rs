//! One connection's playback cursor over a recording: play, pause, speed and seek, advanced by
//! the real time that passed (passed in: no clock here). Pure and deterministic.

use crate::protocol::Playback;
use crate::protocol::client::{MAX_PLAYBACK_SPEED, MIN_PLAYBACK_SPEED};

/// Where playback is and how it moves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Cursor {
    start: f64,
    end: f64,
    time: f64,
    playing: bool,
    speed: f64,
}

/// What one advance of the cursor covered: recording times in `(from, to]` were passed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Passed {
    /// Where the cursor was.
    pub(crate) from: f64,
    /// Where it is now.
    pub(crate) to: f64,
    /// It reached the end (and paused there).
    pub(crate) ended: bool,
}

impl Passed {
    /// The playback instants passed: `start + k / hz` in `(from, to]`, and `to` itself at the
    /// end; at most the last `max` of them (a stalled stream catches up, it does not flood).
    pub(crate) fn instants(&self, start: f64, hz: f64, max: usize) -> Vec<f64> {
        let k = |t: f64| ((t - start) * hz + 1e-9).floor();
        let (first, last) = (k(self.from) + 1.0, k(self.to));
        let mut out: Vec<f64> = Vec::new();
        let mut i = (last - max as f64 + 1.0).max(first);
        while i <= last {
            out.push(start + i / hz);
            i += 1.0;
        }
        if self.ended && out.last().is_none_or(|t| *t < self.to) {
            out.push(self.to);
        }
        let skip = out.len().saturating_sub(max.max(1));
        out.drain(..skip);
        out
    }
}

impl Cursor {
    /// A paused cursor at `start` of a recording spanning `start..=end`, at `speed` (clamped to
    /// the playback range).
    pub(crate) fn new(start: f64, end: f64, speed: f64) -> Cursor {
        Cursor {
            start,
            end: end.max(start),
            time: start,
            playing: false,
            speed: clamp_speed(speed),
        }
    }

    /// Plays; at the end, from the start again.
    pub(crate) fn play(&mut self) {
        if self.time >= self.end {
            self.time = self.start;
        }
        self.playing = self.end > self.start;
    }

    /// Pauses.
    pub(crate) fn pause(&mut self) {
        self.playing = false;
    }

    /// Moves to `time`, clamped to the recording.
    pub(crate) fn seek(&mut self, time: f64) {
        self.time = time.clamp(self.start, self.end);
    }

    /// Sets the speed (the caller has checked it; clamped anyway).
    pub(crate) fn set_speed(&mut self, speed: f64) {
        self.speed = clamp_speed(speed);
    }

    /// Advances by `real_dt` seconds of real time when playing; stops at the end.
    pub(crate) fn advance(&mut self, real_dt: f64) -> Option<Passed> {
        if !self.playing || real_dt.is_nan() || real_dt <= 0.0 {
            return None;
        }
        let from = self.time;
        self.time = (self.time + real_dt * self.speed).min(self.end);
        let ended = self.time >= self.end;
        if ended {
            self.playing = false;
        }
        Some(Passed {
            from,
            to: self.time,
            ended,
        })
    }

    /// Playback time, seconds of the recording's controller time.
    pub(crate) fn time(&self) -> f64 {
        self.time
    }

    /// The `playback` message.
    pub(crate) fn status(&self) -> Playback {
        Playback {
            time: self.time,
            playing: self.playing,
            speed: self.speed,
        }
    }
}

fn clamp_speed(speed: f64) -> f64 {
    if speed.is_finite() {
        speed.clamp(MIN_PLAYBACK_SPEED, MAX_PLAYBACK_SPEED)
    } else {
        1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn playing_advances_at_the_speed_and_stops_at_the_end() {
        let mut c = Cursor::new(10.0, 12.0, 2.0);
        assert_eq!(c.advance(0.1), None, "paused: nothing passes");
        c.play();
        let p = c.advance(0.25).expect("playing");
        assert_eq!((p.from, p.to, p.ended), (10.0, 10.5, false));
        c.advance(5.0);
        assert_eq!(c.time(), 12.0);
        assert!(!c.status().playing, "the end pauses");
        c.play();
        assert_eq!(c.time(), 10.0, "play at the end starts again");
    }

    #[test]
    fn the_instants_passed_are_those_of_the_playback_rate() {
        let p = Passed {
            from: 1.0,
            to: 1.1,
            ended: false,
        };
        let at = p.instants(0.0, 30.0, 100);
        assert_eq!(at.len(), 3, "{at:?}");
        assert!((at[0] - 31.0 / 30.0).abs() < 1e-12 && (at[2] - 1.1).abs() < 1e-12);
        let none = Passed {
            from: 1.001,
            to: 1.002,
            ended: false,
        };
        assert!(
            none.instants(0.0, 30.0, 100).is_empty(),
            "slow play passes none"
        );
        let end = Passed {
            from: 1.001,
            to: 1.002,
            ended: true,
        };
        assert_eq!(
            end.instants(0.0, 30.0, 100),
            vec![1.002],
            "the end is shown"
        );
        let stall = Passed {
            from: 0.0,
            to: 100.0,
            ended: false,
        };
        let at = stall.instants(0.0, 30.0, 10);
        assert_eq!(at.len(), 10);
        assert!((at[9] - 100.0).abs() < 1e-9, "the latest are kept: {at:?}");
    }

    #[test]
    fn seek_and_speed_are_clamped() {
        let mut c = Cursor::new(0.0, 5.0, 1.0);
        c.seek(-3.0);
        assert_eq!(c.time(), 0.0);
        c.seek(7.0);
        assert_eq!(c.time(), 5.0);
        c.seek(2.0);
        c.set_speed(50.0);
        assert_eq!(c.status().speed, MAX_PLAYBACK_SPEED);
        c.set_speed(f64::NAN);
        assert_eq!(c.status().speed, 1.0);
        c.play();
        c.pause();
        assert_eq!(c.advance(1.0), None);
        assert_eq!(c.time(), 2.0);
    }
}
