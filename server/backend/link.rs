//! A connection's health as the loop sees it on every tick ([`Link`]), with a detail for people
//! ([`Detail`]) that is kept as pieces and put into words only when it is serialised.
//!
//! The control loop reads every link on every tick (the safety layer needs `up`), but the
//! words are read at the broadcast rate on another thread. So a back end builds its detail
//! from pieces it already has — static text, text shared with an `Arc` (built once, when what
//! it says changes), and numbers — and nothing on the loop's path formats or allocates.

use serde::Serialize;
use std::fmt;
use std::sync::Arc;

/// State of a robot or localisation connection, for the UI and the safety layer.
#[derive(Clone, Debug, PartialEq, Serialize, schemars::JsonSchema)]
pub struct Link {
    /// True when commands get through and feedback is fresh.
    pub up: bool,
    /// Back end kind: "sim", "rosbridge", "natnet", ...
    pub kind: &'static str,
    /// Short human-readable detail ("connected to ws://…", "reconnecting in 2.0 s: …", ...).
    #[schemars(with = "String")]
    pub detail: Detail,
}

impl Link {
    /// A link that is up.
    pub fn up(kind: &'static str, detail: impl Into<Detail>) -> Self {
        Link {
            up: true,
            kind,
            detail: detail.into(),
        }
    }

    /// A link that is down.
    pub fn down(kind: &'static str, detail: impl Into<Detail>) -> Self {
        Link {
            up: false,
            kind,
            detail: detail.into(),
        }
    }
}

/// One piece of a [`Detail`].
#[derive(Clone, Debug, Default, PartialEq)]
enum Piece {
    #[default]
    Empty,
    Static(&'static str),
    Shared(Arc<str>),
    Number {
        value: f64,
        decimals: u8,
    },
}

/// A sentence about a link, as pieces: appending copies or reference-counts what is there and
/// never allocates; [`fmt::Display`] (and serialisation) joins them. Beyond
/// [`Detail::CAPACITY`] pieces the sentence ends in "…".
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Detail {
    pieces: [Piece; Detail::CAPACITY],
    len: u8,
}

impl Detail {
    /// Most pieces a detail holds.
    pub const CAPACITY: usize = 16;

    /// An empty detail.
    pub fn new() -> Self {
        Detail::default()
    }

    fn push(mut self, piece: Piece) -> Self {
        let len = usize::from(self.len);
        if len < Self::CAPACITY {
            self.pieces[len] = piece;
            self.len += 1;
        } else {
            self.pieces[Self::CAPACITY - 1] = Piece::Static("…");
        }
        self
    }

    /// Appends static text.
    pub fn text(self, text: &'static str) -> Self {
        self.push(Piece::Static(text))
    }

    /// Appends shared text (a reference count, no copy).
    pub fn shared(self, text: &Arc<str>) -> Self {
        self.push(Piece::Shared(Arc::clone(text)))
    }

    /// Appends a number, written with `decimals` decimals when the detail is put into words.
    pub fn number(self, value: f64, decimals: u8) -> Self {
        self.push(Piece::Number { value, decimals })
    }

    /// Appends every piece of `other`.
    pub fn append(self, other: &Detail) -> Self {
        other.pieces[..usize::from(other.len)]
            .iter()
            .fold(self, |d, p| d.push(p.clone()))
    }

    /// True when nothing has been appended.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

impl fmt::Display for Detail {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for piece in &self.pieces[..usize::from(self.len)] {
            match piece {
                Piece::Empty => {}
                Piece::Static(s) => f.write_str(s)?,
                Piece::Shared(s) => f.write_str(s)?,
                Piece::Number { value, decimals } => {
                    write!(f, "{value:.prec$}", prec = usize::from(*decimals))?
                }
            }
        }
        Ok(())
    }
}

impl Serialize for Detail {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

impl From<&'static str> for Detail {
    fn from(text: &'static str) -> Self {
        Detail::new().text(text)
    }
}

impl From<&Arc<str>> for Detail {
    fn from(text: &Arc<str>) -> Self {
        Detail::new().shared(text)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joins_its_pieces_when_put_into_words() {
        let url: Arc<str> = Arc::from("ws://bridge:9090");
        let d = Detail::new()
            .text("reconnecting to ")
            .shared(&url)
            .text(" in ")
            .number(1.96, 1)
            .text(" s");
        assert_eq!(d.to_string(), "reconnecting to ws://bridge:9090 in 2.0 s");
        assert_eq!(
            serde_json::to_string(&Link::down("rosbridge", d))
                .ok()
                .as_deref(),
            Some(
                r#"{"up":false,"kind":"rosbridge","detail":"reconnecting to ws://bridge:9090 in 2.0 s"}"#
            )
        );
    }

    #[test]
    fn a_detail_too_long_ends_in_an_ellipsis() {
        let d = (0..40).fold(Detail::new(), |d, i| d.number(f64::from(i), 0).text(","));
        let words = d.to_string();
        assert_eq!(words, "0,1,2,3,4,5,6,7…");
        assert!(words.ends_with('…'), "{words}");
        let appended = Detail::from("a").append(&Detail::from("b").number(3.0, 0));
        assert_eq!(appended.to_string(), "ab3");
        assert!(Detail::new().is_empty() && !appended.is_empty());
    }
}
