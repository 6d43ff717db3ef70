//! Sets of arms and sets of bases by index ([`ArmSet`], [`BaseSet`]): grasp sets, mode targets,
//! the bases a mode moves or a prediction covers. One 64-bit word each (bit `i` = arm or base
//! `i`; systems have at most 64 of each), typed so that an arm set can never be used where a
//! base set is meant.

use std::fmt;
use std::marker::PhantomData;
use std::ops::{BitAnd, BitOr, BitOrAssign};

/// Marks a [`Set`] of arms.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum OfArms {}

/// Marks a [`Set`] of bases.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum OfBases {}

/// Arms by index.
pub(crate) type ArmSet = Set<OfArms>;
/// Bases by index.
pub(crate) type BaseSet = Set<OfBases>;

/// A set of indices below 64 of one kind of part.
pub struct Set<K> {
    bits: u64,
    kind: PhantomData<fn() -> K>,
}

impl<K> Set<K> {
    /// No member.
    pub const EMPTY: Self = Set::from_bits(0);

    /// The set whose members are the set bits of `bits`.
    pub const fn from_bits(bits: u64) -> Self {
        Set {
            bits,
            kind: PhantomData,
        }
    }

    /// The bits (bit `i` set = `i` is a member).
    pub const fn bits(self) -> u64 {
        self.bits
    }

    /// Every index below `k` (all 64 for `k >= 64`).
    pub const fn full(k: usize) -> Self {
        Set::from_bits(if k >= 64 { u64::MAX } else { (1u64 << k) - 1 })
    }

    /// Only `i` (empty for `i >= 64`).
    pub const fn single(i: usize) -> Self {
        Set::from_bits(if i < 64 { 1 << i } else { 0 })
    }

    /// Whether `i` is a member.
    pub const fn contains(self, i: usize) -> bool {
        i < 64 && self.bits & (1 << i) != 0
    }

    /// Adds `i` (ignored for `i >= 64`).
    pub fn insert(&mut self, i: usize) {
        self.bits |= Set::<K>::single(i).bits;
    }

    /// The set without `i`.
    pub const fn without(self, i: usize) -> Self {
        Set::from_bits(self.bits & !Set::<K>::single(i).bits)
    }

    /// Number of members.
    pub const fn len(self) -> usize {
        self.bits.count_ones() as usize
    }

    /// Whether there is no member.
    pub const fn is_empty(self) -> bool {
        self.bits == 0
    }

    /// Whether every member of `self` is below `k`.
    pub const fn within(self, k: usize) -> bool {
        self.bits & !Set::<K>::full(k).bits == 0
    }

    /// The members, ascending.
    pub fn iter(self) -> impl Iterator<Item = usize> {
        let mut m = self.bits;
        std::iter::from_fn(move || {
            if m == 0 {
                None
            } else {
                let i = m.trailing_zeros() as usize;
                m &= m - 1;
                Some(i)
            }
        })
    }
}

// Written out rather than derived: a derive would require `K` itself to be `Clone`, `Eq`, ….
impl<K> Clone for Set<K> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<K> Copy for Set<K> {}
impl<K> PartialEq for Set<K> {
    fn eq(&self, other: &Self) -> bool {
        self.bits == other.bits
    }
}
impl<K> Eq for Set<K> {}
impl<K> std::hash::Hash for Set<K> {
    fn hash<H: std::hash::Hasher>(&self, state: &mut H) {
        self.bits.hash(state);
    }
}
impl<K> Default for Set<K> {
    fn default() -> Self {
        Set::EMPTY
    }
}

impl<K> fmt::Debug for Set<K> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_set().entries(self.iter()).finish()
    }
}

impl<K> BitOr for Set<K> {
    type Output = Self;
    fn bitor(self, rhs: Self) -> Self {
        Set::from_bits(self.bits | rhs.bits)
    }
}

impl<K> BitOrAssign for Set<K> {
    fn bitor_assign(&mut self, rhs: Self) {
        self.bits |= rhs.bits;
    }
}

impl<K> BitAnd for Set<K> {
    type Output = Self;
    fn bitand(self, rhs: Self) -> Self {
        Set::from_bits(self.bits & rhs.bits)
    }
}

impl<K> FromIterator<usize> for Set<K> {
    fn from_iter<I: IntoIterator<Item = usize>>(iter: I) -> Self {
        let mut s = Set::EMPTY;
        for i in iter {
            s.insert(i);
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn members_and_edges() {
        let s: ArmSet = [0, 2, 63].into_iter().collect();
        assert_eq!(s.iter().collect::<Vec<_>>(), vec![0, 2, 63]);
        assert_eq!(s.len(), 3);
        assert!(s.contains(63) && !s.contains(1) && !s.contains(64));
        assert_eq!(ArmSet::full(64).len(), 64);
        assert_eq!(ArmSet::full(3).bits(), 0b111);
        assert!(ArmSet::single(64).is_empty());
        assert!(!s.within(63) && s.within(64));
        assert_eq!(s.without(2).iter().collect::<Vec<_>>(), vec![0, 63]);
        assert_eq!(format!("{s:?}"), "{0, 2, 63}");
    }

    proptest! {
        #[test]
        fn iterating_and_collecting_round_trip(bits in any::<u64>()) {
            let s = BaseSet::from_bits(bits);
            let back: BaseSet = s.iter().collect();
            prop_assert_eq!(back, s);
            prop_assert_eq!(s.iter().count(), s.len());
            prop_assert!(s.iter().all(|i| s.contains(i)));
            prop_assert!((s | BaseSet::single(5)).contains(5));
            prop_assert_eq!(s & BaseSet::EMPTY, BaseSet::EMPTY);
        }
    }
}
