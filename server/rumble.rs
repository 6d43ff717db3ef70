//! Rumble on the server machine's gamepad: the same haptic cues the browser gives
//! (`web/static/js/feedback.js`) — a limit starts acting, the grasp strain reaches its warning
//! level, motion freezes — played as gilrs force-feedback effects on a pad that supports them.
//!
//! The cue is a pure function of two consecutive states ([`Cues::of`], [`cue`]), unit-tested;
//! [`Rumbler`] holds the gilrs effects, built only for a pad that reports force feedback (and
//! logs once per pad what it supports). Switched off with `[gamepad] rumble = false`.

use crate::control::{StrainLevel, TickOutput};
use gilrs::ff::{BaseEffect, BaseEffectType, EffectBuilder, Repeat, Replay, Ticks};
use std::collections::{HashMap, HashSet};

/// What the cues look at in one state.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct Cues {
    /// A limit acts while motion is allowed.
    pub limit: bool,
    /// The measured grasp strain is at or above its warning level.
    pub strain: bool,
    /// Cooperative motion is frozen.
    pub freeze: bool,
}

impl Cues {
    /// The cues of one tick's output.
    pub(crate) fn of(out: &TickOutput) -> Cues {
        Cues {
            limit: !out.limits.is_empty() && out.safety.active,
            strain: out
                .object
                .as_ref()
                .is_some_and(|o| o.strain_level != StrainLevel::Ok),
            freeze: !out.freeze.is_empty(),
        }
    }
}

/// A cue to play.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) enum Cue {
    /// A limit started acting.
    Limit,
    /// The strain reached its warning level.
    Strain,
    /// Motion froze.
    Freeze,
}

impl Cue {
    /// Duration ms, strong and weak motor magnitudes (0 to 1): as the browser's.
    fn rumble(self) -> (u32, f32, f32) {
        match self {
            Cue::Limit => (120, 0.2, 0.6),
            Cue::Strain => (250, 0.5, 0.8),
            Cue::Freeze => (400, 1.0, 1.0),
        }
    }
}

/// The cue that started between `before` and `now`, if any: a freeze first, then the strain,
/// then a limit (one cue at a time, as the browser plays them).
pub(crate) fn cue(before: Cues, now: Cues) -> Option<Cue> {
    if now.freeze && !before.freeze {
        Some(Cue::Freeze)
    } else if now.strain && !before.strain {
        Some(Cue::Strain)
    } else if now.limit && !before.limit {
        Some(Cue::Limit)
    } else {
        None
    }
}

/// The force-feedback effects of the pads that have it, built once per pad and cue and
/// replayed (dropping an effect's handle would stop it).
#[derive(Default)]
pub(crate) struct Rumbler {
    /// Pads already told about (logged once each).
    seen: HashSet<gilrs::GamepadId>,
    effects: HashMap<(gilrs::GamepadId, Cue), gilrs::ff::Effect>,
}

impl Rumbler {
    /// Plays `cue` on pad `id`, if it supports force feedback (the first call per pad logs
    /// whether it does).
    pub(crate) fn play(&mut self, gilrs: &mut gilrs::Gilrs, id: gilrs::GamepadId, cue: Cue) {
        let pad = gilrs.gamepad(id);
        let ff = pad.is_ff_supported();
        if self.seen.insert(id) {
            if ff {
                tracing::info!(
                    "server gamepad {}: force feedback supported (rumble cues on)",
                    pad.name()
                );
            } else {
                tracing::info!(
                    "server gamepad {}: no force feedback (no rumble cues)",
                    pad.name()
                );
            }
        }
        if !ff {
            return;
        }
        if let Some(e) = self.effects.get(&(id, cue)) {
            if let Err(e) = e.play() {
                tracing::debug!("rumble not played: {e}");
            }
            return;
        }
        let (ms, strong, weak) = cue.rumble();
        let scheduling = Replay {
            play_for: Ticks::from_ms(ms),
            ..Default::default()
        };
        let magnitude = |m: f32| (m.clamp(0.0, 1.0) * f32::from(u16::MAX)) as u16;
        let effect = EffectBuilder::new()
            .add_effect(BaseEffect {
                kind: BaseEffectType::Strong {
                    magnitude: magnitude(strong),
                },
                scheduling,
                ..Default::default()
            })
            .add_effect(BaseEffect {
                kind: BaseEffectType::Weak {
                    magnitude: magnitude(weak),
                },
                scheduling,
                ..Default::default()
            })
            .repeat(Repeat::For(Ticks::from_ms(ms)))
            .gamepads(&[id])
            .finish(gilrs);
        match effect.and_then(|e| e.play().map(|()| e)) {
            Ok(e) => {
                self.effects.insert((id, cue), e);
            }
            Err(e) => tracing::debug!("rumble not played: {e}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CALM: Cues = Cues {
        limit: false,
        strain: false,
        freeze: false,
    };

    #[test]
    fn a_cue_on_each_rising_edge_only() {
        let limit = Cues {
            limit: true,
            ..CALM
        };
        let strain = Cues {
            strain: true,
            ..limit
        };
        let frozen = Cues {
            freeze: true,
            ..strain
        };
        assert_eq!(cue(CALM, limit), Some(Cue::Limit));
        assert_eq!(
            cue(limit, limit),
            None,
            "a limit that goes on acting cues once"
        );
        assert_eq!(cue(limit, strain), Some(Cue::Strain));
        assert_eq!(cue(strain, frozen), Some(Cue::Freeze));
        assert_eq!(cue(CALM, frozen), Some(Cue::Freeze), "the worst first");
        assert_eq!(cue(frozen, CALM), None, "nothing on a falling edge");
        assert_eq!(cue(frozen, limit), None);
    }
}
