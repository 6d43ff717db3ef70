//! The bounded byte [`Reader`] every parser of this module reads with: each read is
//! bounds-checked and fails with a [`WireError`] naming the field and its datagram offset, and
//! counts and sizes read from the wire are checked against the bytes that remain.

use super::{HEADER_LEN, WireError};

/// Wire size of a 3-vector of f32.
pub(super) const VEC3: usize = 12;
/// Wire size of a quaternion of f32.
pub(super) const QUAT: usize = 16;

/// Reads `n` items with `item`, stopping at the first error.
pub(super) fn repeat<T>(
    n: usize,
    mut item: impl FnMut() -> Result<T, WireError>,
) -> Result<Vec<T>, WireError> {
    let mut items = Vec::with_capacity(n);
    for _ in 0..n {
        items.push(item()?);
    }
    Ok(items)
}

/// A cursor over a byte slice whose every read is bounds-checked.
pub(super) struct Reader<'a> {
    data: &'a [u8],
    pos: usize,
    /// Datagram offset of `data[0]`, for error messages.
    base: usize,
}

impl<'a> Reader<'a> {
    pub(super) fn new(data: &'a [u8], base: usize) -> Self {
        Reader { data, pos: 0, base }
    }

    /// A reader over a payload (offsets counted as in the datagram).
    pub(super) fn payload(data: &'a [u8]) -> Self {
        Reader::new(data, HEADER_LEN)
    }

    pub(super) fn offset(&self) -> usize {
        self.base.saturating_add(self.pos)
    }

    pub(super) fn remaining(&self) -> usize {
        self.data.len().saturating_sub(self.pos)
    }

    pub(super) fn rest(&mut self) -> &'a [u8] {
        let rest = self.data.get(self.pos..).unwrap_or_default();
        self.pos = self.data.len();
        rest
    }

    fn take(&mut self, n: usize, what: &'static str) -> Result<&'a [u8], WireError> {
        let slice = self
            .pos
            .checked_add(n)
            .and_then(|end| self.data.get(self.pos..end))
            .ok_or(WireError::Truncated {
                what,
                offset: self.offset(),
                needed: n,
                available: self.remaining(),
            })?;
        self.pos = self.pos.saturating_add(n);
        Ok(slice)
    }

    pub(super) fn array<const N: usize>(
        &mut self,
        what: &'static str,
    ) -> Result<[u8; N], WireError> {
        let at = self.offset();
        let available = self.remaining();
        self.take(N, what)?
            .try_into()
            .map_err(|_| WireError::Truncated {
                what,
                offset: at,
                needed: N,
                available,
            })
    }

    pub(super) fn u8(&mut self, what: &'static str) -> Result<u8, WireError> {
        Ok(u8::from_le_bytes(self.array(what)?))
    }

    pub(super) fn u16(&mut self, what: &'static str) -> Result<u16, WireError> {
        Ok(u16::from_le_bytes(self.array(what)?))
    }

    pub(super) fn i32(&mut self, what: &'static str) -> Result<i32, WireError> {
        Ok(i32::from_le_bytes(self.array(what)?))
    }

    pub(super) fn u32(&mut self, what: &'static str) -> Result<u32, WireError> {
        Ok(u32::from_le_bytes(self.array(what)?))
    }

    pub(super) fn u64(&mut self, what: &'static str) -> Result<u64, WireError> {
        Ok(u64::from_le_bytes(self.array(what)?))
    }

    pub(super) fn f32(&mut self, what: &'static str) -> Result<f32, WireError> {
        Ok(f32::from_le_bytes(self.array(what)?))
    }

    pub(super) fn f64(&mut self, what: &'static str) -> Result<f64, WireError> {
        Ok(f64::from_le_bytes(self.array(what)?))
    }

    pub(super) fn vec3(&mut self, what: &'static str) -> Result<[f32; 3], WireError> {
        Ok([self.f32(what)?, self.f32(what)?, self.f32(what)?])
    }

    pub(super) fn quat(&mut self, what: &'static str) -> Result<[f32; 4], WireError> {
        Ok([
            self.f32(what)?,
            self.f32(what)?,
            self.f32(what)?,
            self.f32(what)?,
        ])
    }

    /// A NUL-terminated string (invalid UTF-8 is replaced, not refused: names are for people).
    pub(super) fn cstr(&mut self, what: &'static str) -> Result<String, WireError> {
        let at = self.offset();
        let rest = self.data.get(self.pos..).unwrap_or_default();
        let len = rest
            .iter()
            .position(|b| *b == 0)
            .ok_or(WireError::Unterminated { what, offset: at })?;
        let bytes = self.take(len.saturating_add(1), what)?;
        Ok(String::from_utf8_lossy(bytes.get(..len).unwrap_or_default()).into_owned())
    }

    /// A fixed-size, NUL-padded string field.
    pub(super) fn fixed_str(&mut self, n: usize, what: &'static str) -> Result<String, WireError> {
        let bytes = self.take(n, what)?;
        let len = bytes.iter().position(|b| *b == 0).unwrap_or(bytes.len());
        Ok(String::from_utf8_lossy(bytes.get(..len).unwrap_or_default()).into_owned())
    }

    /// Reads an i32 count and checks it against the bytes left (`min_item` bytes each at least).
    pub(super) fn count(
        &mut self,
        what: &'static str,
        min_item: usize,
    ) -> Result<usize, WireError> {
        let at = self.offset();
        let count = self.i32(what)?;
        self.check_count(what, at, count, min_item)
    }

    pub(super) fn check_count(
        &self,
        what: &'static str,
        at: usize,
        count: i32,
        min_item: usize,
    ) -> Result<usize, WireError> {
        let remaining = self.remaining();
        let max = remaining.checked_div(min_item).unwrap_or(remaining);
        match usize::try_from(count) {
            Ok(n) if n <= max => Ok(n),
            _ => Err(WireError::BadCount {
                what,
                offset: at,
                count: i64::from(count),
                remaining,
                max,
            }),
        }
    }

    /// Reads an i32 byte size and splits off a reader over that many bytes.
    pub(super) fn sized(&mut self, what: &'static str) -> Result<Reader<'a>, WireError> {
        let at = self.offset();
        let size = self.i32(what)?;
        let remaining = self.remaining();
        let bad = WireError::BadSize {
            what,
            offset: at,
            size: i64::from(size),
            remaining,
        };
        let n = usize::try_from(size).map_err(|_| bad.clone())?;
        let base = self.offset();
        let data = self.take(n, what).map_err(|_| bad)?;
        Ok(Reader::new(data, base))
    }

    /// The end of a sized section: its contents must fill it exactly.
    pub(super) fn finish_section(&self, what: &'static str) -> Result<(), WireError> {
        if self.remaining() == 0 {
            Ok(())
        } else {
            Err(WireError::SizeMismatch {
                what,
                offset: self.base,
                size: self.data.len(),
                used: self.pos,
            })
        }
    }

    /// The end of a message: nothing may be left.
    pub(super) fn finish(&self, what: &'static str) -> Result<(), WireError> {
        if self.remaining() == 0 {
            Ok(())
        } else {
            Err(WireError::TrailingBytes {
                what,
                offset: self.offset(),
                end: self.base.saturating_add(self.data.len()),
            })
        }
    }
}
