//! A gamepad plugged into the server machine (gilrs), as a command source.
//!
//! The default layout is the browser's (README, "Gamepad layout"): left stick x/y, right stick
//! yaw/pitch, triggers z, D-pad left/right roll, D-pad up/down speed scale, LB deadman (hold),
//! RB precision (hold), A cycle target, Y cycle group, B e-stop, Start reset, X rotation axes,
//! R3 (right stick press) the targeted arms' grippers (close; open when all are closed).
//! With `[gamepad] rumble` the active pad rumbles on the browser's haptic cues, where it has
//! force feedback ([`crate::rumble`]).
//! The pad drives only when the operator chose it as input source (`input_source`); its
//! e-stop button works whatever the source, because stopping is never "driving".
//!
//! Lifecycle: [`spawn`] starts a thread that owns the gilrs context (hot-plug included) and
//! polls the active pad at 50 Hz; no gamepad support (no `/dev/input`, no udev) is a log line,
//! not an error. A pad that disconnects sends a zero command with the deadman released.

use crate::backend::Clock;
use crate::config::GamepadConfig;
use crate::control::Event;
use crate::control::safety::OperatorCommand;
use crate::geometry::AxesFrame;
use crate::protocol::client::InputSource;
use crate::rumble::{Cues, Rumbler, cue};
use crate::runtime::desk::Desk;
use crate::runtime::snapshot::Snapshot;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;
use tokio::sync::watch;

/// The state of a standard-layout pad, device-independent: what the mapping reads.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct PadState {
    /// Left stick x, right = +1.
    pub left_x: f64,
    /// Left stick y, up = +1.
    pub left_y: f64,
    /// Right stick x, right = +1.
    pub right_x: f64,
    /// Right stick y, up = +1.
    pub right_y: f64,
    /// Left trigger, 0 to 1.
    pub lt: f64,
    /// Right trigger, 0 to 1.
    pub rt: f64,
    /// Buttons held.
    pub buttons: Buttons,
}

/// Buttons of the standard layout.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Buttons {
    /// A / cross (south).
    pub a: bool,
    /// B / circle (east).
    pub b: bool,
    /// X / square (west).
    pub x: bool,
    /// Y / triangle (north).
    pub y: bool,
    /// Left bumper.
    pub lb: bool,
    /// Right bumper.
    pub rb: bool,
    /// Start / options.
    pub start: bool,
    /// D-pad up.
    pub up: bool,
    /// D-pad down.
    pub down: bool,
    /// D-pad left.
    pub left: bool,
    /// D-pad right.
    pub right: bool,
    /// Right stick press (R3).
    pub r3: bool,
}

/// Turns pad states into commands and button-press events, with the default layout.
#[derive(Clone, Debug)]
pub(crate) struct Mapper {
    deadzone: f64,
    /// Speed scale, 0.1 to 1, changed with the D-pad.
    pub scale: f64,
    rotation: AxesFrame,
    last: Buttons,
}

/// Radial deadzone on a stick, rescaled so the output starts at 0 at the deadzone's edge.
fn stick(x: f64, y: f64, deadzone: f64) -> (f64, f64) {
    let r = (x * x + y * y).sqrt();
    if !r.is_finite() || r <= deadzone {
        return (0.0, 0.0);
    }
    let k = ((r - deadzone) / (1.0 - deadzone)).min(1.0) / r;
    (x * k, y * k)
}

impl Mapper {
    /// A mapper with this stick deadzone.
    pub(crate) fn new(deadzone: f64) -> Self {
        Mapper {
            deadzone: deadzone.clamp(0.0, 0.9),
            scale: 1.0,
            rotation: AxesFrame::Local,
            last: Buttons::default(),
        }
    }

    /// The command axes `[x, y, z, roll, pitch, yaw]`, the deadman, and the events of the
    /// buttons pressed since the last call.
    pub(crate) fn map(&mut self, pad: &PadState) -> ([f64; 6], bool, Vec<Event>) {
        let b = pad.buttons;
        let pressed = |now: bool, before: bool| now && !before;
        let mut events = Vec::new();
        if pressed(b.a, self.last.a) {
            events.push(Event::CycleTarget);
        }
        if pressed(b.y, self.last.y) {
            events.push(Event::CycleGroup);
        }
        if pressed(b.b, self.last.b) {
            events.push(Event::Estop);
        }
        if pressed(b.start, self.last.start) {
            events.push(Event::Reset);
        }
        if pressed(b.r3, self.last.r3) {
            events.push(Event::GripperToggle);
        }
        if pressed(b.x, self.last.x) {
            self.rotation = match self.rotation {
                AxesFrame::Local => AxesFrame::World,
                AxesFrame::World => AxesFrame::Local,
            };
            events.push(Event::Frames {
                translation: None,
                rotation: Some(self.rotation),
            });
        }
        if pressed(b.up, self.last.up) {
            self.scale = (self.scale + 0.1).min(1.0);
        }
        if pressed(b.down, self.last.down) {
            self.scale = (self.scale - 0.1).max(0.1);
        }
        self.last = b;
        let (lx, ly) = stick(pad.left_x, pad.left_y, self.deadzone);
        let (rx, ry) = stick(pad.right_x, pad.right_y, self.deadzone);
        let trig = |v: f64| {
            if v.is_finite() && v > self.deadzone {
                v.min(1.0)
            } else {
                0.0
            }
        };
        let roll = f64::from(u8::from(b.right)) - f64::from(u8::from(b.left));
        let k = self.scale * if b.rb { 0.25 } else { 1.0 };
        let axes =
            [ly, -lx, trig(pad.rt) - trig(pad.lt), roll, ry, -rx].map(|v| (v * k).clamp(-1.0, 1.0));
        (axes, b.lb, events)
    }
}

/// A running gamepad thread.
pub(crate) struct GamepadHandle {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Drop for GamepadHandle {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Starts the gamepad thread when enabled in the config.
pub(crate) fn spawn(
    config: &GamepadConfig,
    desk: Arc<Desk>,
    clock: Clock,
    snapshots: watch::Receiver<Arc<Snapshot>>,
) -> Option<GamepadHandle> {
    if !config.enabled {
        return None;
    }
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    let deadzone = config.deadzone;
    let cues = config.rumble.then_some(snapshots);
    let thread = std::thread::Builder::new()
        .name("gamepad".into())
        .spawn(move || run(deadzone, &desk, clock, &flag, cues));
    match thread {
        Ok(t) => Some(GamepadHandle {
            stop,
            thread: Some(t),
        }),
        Err(e) => {
            tracing::warn!("cannot start the gamepad thread: {e}");
            None
        }
    }
}

fn read(pad: &gilrs::Gamepad<'_>) -> PadState {
    use gilrs::{Axis, Button};
    let v = |a: Axis| f64::from(pad.value(a));
    let trigger = |b: Button| pad.button_data(b).map_or(0.0, |d| f64::from(d.value()));
    let p = |b: Button| pad.is_pressed(b);
    PadState {
        left_x: v(Axis::LeftStickX),
        left_y: v(Axis::LeftStickY),
        right_x: v(Axis::RightStickX),
        right_y: v(Axis::RightStickY),
        lt: trigger(Button::LeftTrigger2),
        rt: trigger(Button::RightTrigger2),
        buttons: Buttons {
            a: p(Button::South),
            b: p(Button::East),
            x: p(Button::West),
            y: p(Button::North),
            lb: p(Button::LeftTrigger),
            rb: p(Button::RightTrigger),
            start: p(Button::Start),
            up: p(Button::DPadUp),
            down: p(Button::DPadDown),
            left: p(Button::DPadLeft),
            right: p(Button::DPadRight),
            r3: p(Button::RightThumb),
        },
    }
}

fn run(
    deadzone: f64,
    desk: &Desk,
    clock: Clock,
    stop: &AtomicBool,
    mut snapshots: Option<watch::Receiver<Arc<Snapshot>>>,
) {
    let mut gilrs = match gilrs::Gilrs::new() {
        Ok(g) => g,
        Err(e) => {
            tracing::info!(
                "no gamepad support on this machine ({e}); the browser remains the input"
            );
            return;
        }
    };
    let mut mapper = Mapper::new(deadzone);
    let mut active: Option<gilrs::GamepadId> = gilrs.gamepads().next().map(|(id, _)| id);
    desk.set_server_gamepad(active.is_some());
    match active {
        Some(id) => tracing::info!("server gamepad: {}", gilrs.gamepad(id).name()),
        None => tracing::info!("no gamepad on the server machine yet (plug one in at any time)"),
    }
    let mut seq: u64 = 0;
    let mut rumbler = Rumbler::default();
    let mut cues: Option<Cues> = None;
    while !stop.load(Ordering::Relaxed) {
        while let Some(ev) = gilrs.next_event_blocking(Some(Duration::from_millis(20))) {
            match ev.event {
                gilrs::EventType::Connected => {
                    tracing::info!("server gamepad connected: {}", gilrs.gamepad(ev.id).name());
                    active.get_or_insert(ev.id);
                }
                gilrs::EventType::Disconnected if Some(ev.id) == active => {
                    tracing::warn!("server gamepad disconnected: zero command, deadman released");
                    seq += 1;
                    desk.gamepad_command(OperatorCommand {
                        seq,
                        axes: [0.0; 6],
                        deadman: false,
                        received: clock.now(),
                    });
                    active = gilrs.gamepads().map(|(id, _)| id).find(|id| *id != ev.id);
                    mapper = Mapper::new(deadzone);
                }
                // Activity on another pad makes it the active one.
                gilrs::EventType::ButtonPressed(..) if Some(ev.id) != active => {
                    active = Some(ev.id)
                }
                _ => {}
            }
            if stop.load(Ordering::Relaxed) {
                break;
            }
        }
        desk.set_server_gamepad(active.is_some());
        // Cues while this pad drives (as the browser cues only while its page operates).
        if let (Some(rx), Some(id)) = (snapshots.as_mut(), active) {
            let now = Cues::of(&rx.borrow_and_update().output);
            let driving = desk.operator_input().1.source == InputSource::ServerGamepad;
            if let Some(c) = cues.and_then(|before| cue(before, now)).filter(|_| driving) {
                rumbler.play(&mut gilrs, id, c);
            }
            cues = Some(now);
        }
        let Some(pad) = active.and_then(|id| gilrs.connected_gamepad(id)) else {
            continue;
        };
        let (axes, deadman, events) = mapper.map(&read(&pad));
        desk.set_gamepad_scale(mapper.scale);
        seq += 1;
        desk.gamepad_command(OperatorCommand {
            seq,
            axes,
            deadman,
            received: clock.now(),
        });
        for e in events {
            if let Err(err) = desk.gamepad_request(e) {
                tracing::debug!("gamepad button ignored: {err}");
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_layout() {
        let mut m = Mapper::new(0.1);
        let pad = PadState {
            left_y: 1.0,
            left_x: -1.0,
            right_x: 1.0,
            right_y: 0.5,
            rt: 1.0,
            buttons: Buttons {
                lb: true,
                right: true,
                ..Default::default()
            },
            ..Default::default()
        };
        let (axes, deadman, events) = m.map(&pad);
        assert!(deadman && events.is_empty());
        // Left stick up-left: forward and left (radial deadzone keeps the direction).
        assert!(
            axes[0] > 0.6 && (axes[0] - axes[1]).abs() < 1e-9,
            "{axes:?}"
        );
        assert_eq!(axes[2], 1.0, "RT raises");
        assert_eq!(axes[3], 1.0, "D-pad right rolls");
        assert!(
            axes[4] > 0.3 && axes[5] < -0.6,
            "right stick: pitch up, yaw right: {axes:?}"
        );
    }

    #[test]
    fn deadzone_and_edges() {
        let mut m = Mapper::new(0.2);
        let (axes, deadman, _) = m.map(&PadState {
            left_x: 0.15,
            right_y: -0.19,
            lt: 0.1,
            ..Default::default()
        });
        assert_eq!(axes, [0.0; 6]);
        assert!(!deadman);
        let press = PadState {
            buttons: Buttons {
                a: true,
                b: true,
                ..Default::default()
            },
            ..Default::default()
        };
        let (_, _, ev) = m.map(&press);
        assert_eq!(ev, vec![Event::CycleTarget, Event::Estop]);
        let (_, _, ev) = m.map(&press);
        assert!(ev.is_empty(), "held buttons fire once");
        let r3 = PadState {
            buttons: Buttons {
                r3: true,
                ..Default::default()
            },
            ..Default::default()
        };
        let (_, _, ev) = m.map(&r3);
        assert_eq!(
            ev,
            vec![Event::GripperToggle],
            "R3 toggles the targeted grippers"
        );
        let down = PadState {
            buttons: Buttons {
                down: true,
                ..Default::default()
            },
            ..Default::default()
        };
        m.map(&down);
        m.map(&PadState::default());
        m.map(&down);
        assert!((m.scale - 0.8).abs() < 1e-9);
        let (axes, _, _) = m.map(&PadState {
            left_y: 1.0,
            buttons: Buttons {
                rb: true,
                down: true,
                ..Default::default()
            },
            ..Default::default()
        });
        assert!(
            (axes[0] - 0.8 * 0.25).abs() < 1e-9,
            "precision scales: {axes:?}"
        );
    }
}
