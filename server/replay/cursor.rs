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
        if self.time >= self.end {
            self.playing = false;
        }
        Some(Passed {
            from,
            to: self.time,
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
        assert_eq!((p.from, p.to), (10.0, 10.5));
        c.advance(5.0);
        assert_eq!(c.time(), 12.0);
        assert!(!c.status().playing, "the end pauses");
        c.play();
        assert_eq!(c.time(), 10.0, "play at the end starts again");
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
