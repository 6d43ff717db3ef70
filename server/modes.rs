//! The six mode groups, Equation (1), and mode selection (DESIGN §2, paper section 2 and Table 1).
//!
//! A mode is a group plus its target set. Counts are computed in closed form with exact `u128`
//! arithmetic (Equation (1) for up to 64 arms and 64 bases); modes are never listed to be counted.
//! Target sets of several parts are [`ArmSet`]s and [`BaseSet`]s (bit `i` = arm or base `i`).
//!
//! Fixed order of modes (the cycle order, and what `--list` prints):
//! groups 1 to 6; inside group 1 the arms in config order then the bases in config order; inside
//! groups 2 and 3 the bases in config order; inside groups 4, 5 and 6 the target masks in
//! increasing binary value, skipping masks of fewer than two parts (so for three arms: {0,1},
//! {0,2}, {1,2}, {0,1,2}). Cycling a target wraps inside its group; cycling a group skips groups
//! with no possible target and wraps from 6 to 1.

use crate::sets::{ArmSet, BaseSet, Set};
use crate::system::{MAX_PARTS, Part, System};
use serde::{Deserialize, Serialize};

/// One of the paper's six mode groups (Table 1), numbered as in the paper.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Group {
    /// 1: individual control of one arm or one base.
    Individual = 1,
    /// 2: move one base about the object fixed in the world.
    BaseObjectFixed = 2,
    /// 3: move one base and the object about the other arms.
    BaseCarriesObject = 3,
    /// 4: cooperative (bimanual) manipulation by a set of at least two arms.
    Cooperative = 4,
    /// 5: move a set of bases together, object carried.
    BasesCarryObject = 5,
    /// 6: move a set of bases together, object fixed in the world.
    BasesObjectFixed = 6,
}

impl Group {
    /// All groups in order.
    pub const ALL: [Group; 6] = [
        Group::Individual,
        Group::BaseObjectFixed,
        Group::BaseCarriesObject,
        Group::Cooperative,
        Group::BasesCarryObject,
        Group::BasesObjectFixed,
    ];

    /// The paper's number, 1 to 6.
    pub fn number(self) -> u8 {
        self as u8
    }

    /// The group with the paper's number `n`.
    pub fn from_number(n: u64) -> Option<Group> {
        Group::ALL
            .get(usize::try_from(n).ok()?.checked_sub(1)?)
            .copied()
    }

    /// The paper's name (generalised to any number of units, DESIGN §2).
    pub fn name(self) -> &'static str {
        match self {
            Group::Individual => "Individual control of a sub-system",
            Group::BaseObjectFixed => "Move base about object fixed in world",
            Group::BaseCarriesObject => "Move base and object about the other arms",
            Group::Cooperative => "Bimanual (cooperative) manipulation",
            Group::BasesCarryObject => "Move bases together, object carried",
            Group::BasesObjectFixed => "Move bases together, object fixed in world",
        }
    }

    /// True for groups 2 to 6, which assume the arms of the grasp set hold one rigid object.
    pub fn cooperative(self) -> bool {
        self != Group::Individual
    }

    /// Number of modes of this group for `n` arms and `m` bases (exact for n, m <= 64).
    pub fn count(self, n: u32, m: u32) -> u128 {
        match self {
            Group::Individual => u128::from(n) + u128::from(m),
            Group::BaseObjectFixed | Group::BaseCarriesObject => u128::from(m),
            Group::Cooperative => subsets_of_two_or_more(n),
            Group::BasesCarryObject | Group::BasesObjectFixed => subsets_of_two_or_more(m),
        }
    }
}

/// What a group's targets are.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum TargetKind {
    /// One arm or one base (group 1).
    Part,
    /// One base (groups 2 and 3).
    Base,
    /// A set of at least two arms (group 4).
    Arms,
    /// A set of at least two bases, the first of which leads (groups 5 and 6).
    Bases,
}

/// Whether a group moves bases.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum BasesMove {
    /// No base moves (group 4).
    No,
    /// The target moves, and it may be a base (group 1).
    IfTargeted,
    /// The targeted base or bases move (groups 2, 3, 5, 6).
    Yes,
}

/// What the held object does in a group.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ObjectMotion {
    /// No object is held (group 1: parts move on their own).
    None,
    /// The object stays where it is in the world; the arms move about it (groups 2, 6).
    Fixed,
    /// The object moves with the bases (groups 3, 5).
    Carried,
    /// The operator's command moves the object (group 4).
    Commanded,
}

/// What the operator's six axes command in a group.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Stick {
    /// The target: an arm's end-effector twist (mount frame), or a base's velocity (group 1).
    Target,
    /// The (leading) base's velocity: forward, lateral, yaw (groups 2, 3, 5, 6).
    BaseVelocity,
    /// The object's twist (group 4; axes as `options` chose).
    ObjectTwist,
}

/// The rules of a group, for a system of `n` arms and `m` bases: what the console does in it,
/// published in `hello` so a client never re-derives them from group numbers.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, schemars::JsonSchema)]
pub struct GroupTraits {
    /// What its targets are.
    pub targets: TargetKind,
    /// Fewest targets a mode of the group has.
    pub min_targets: usize,
    /// Most targets (0 when the group does not exist in the system).
    pub max_targets: usize,
    /// The first target leads and the others follow it.
    pub leader: bool,
    /// Whether bases move.
    pub moves_bases: BasesMove,
    /// The grasping arms hold one rigid object (groups 2 to 6).
    pub cooperative: bool,
    /// What the object does.
    pub object: ObjectMotion,
    /// What the six axes command.
    pub stick: Stick,
}

impl Group {
    /// The group's rules in a system of `n` arms and `m` bases.
    pub fn traits(self, n: usize, m: usize) -> GroupTraits {
        let (targets, min, max, leader, moves_bases, object, stick) = match self {
            Group::Individual => (
                TargetKind::Part,
                1,
                1,
                false,
                BasesMove::IfTargeted,
                ObjectMotion::None,
                Stick::Target,
            ),
            Group::BaseObjectFixed => (
                TargetKind::Base,
                1,
                1,
                false,
                BasesMove::Yes,
                ObjectMotion::Fixed,
                Stick::BaseVelocity,
            ),
            Group::BaseCarriesObject => (
                TargetKind::Base,
                1,
                1,
                false,
                BasesMove::Yes,
                ObjectMotion::Carried,
                Stick::BaseVelocity,
            ),
            Group::Cooperative => (
                TargetKind::Arms,
                2,
                n,
                false,
                BasesMove::No,
                ObjectMotion::Commanded,
                Stick::ObjectTwist,
            ),
            Group::BasesCarryObject => (
                TargetKind::Bases,
                2,
                m,
                true,
                BasesMove::Yes,
                ObjectMotion::Carried,
                Stick::BaseVelocity,
            ),
            Group::BasesObjectFixed => (
                TargetKind::Bases,
                2,
                m,
                true,
                BasesMove::Yes,
                ObjectMotion::Fixed,
                Stick::BaseVelocity,
            ),
        };
        let exists = self.count(n as u32, m as u32) > 0;
        GroupTraits {
            targets,
            min_targets: min,
            max_targets: if exists { max } else { 0 },
            leader,
            moves_bases,
            cooperative: self.cooperative(),
            object,
            stick,
        }
    }
}

/// `2^k - k - 1`: the number of subsets of at least two of `k` things.
fn subsets_of_two_or_more(k: u32) -> u128 {
    (1u128 << k) - u128::from(k) - 1
}

/// Errors of counting and selection.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ModeError {
    /// Fewer than two arms.
    #[error("cooperation needs at least 2 arms (got {0})")]
    TooFewArms(u64),
    /// More parts than the closed form is computed for.
    #[error(
        "at most {MAX_PARTS} arms and {MAX_PARTS} bases are supported (got {arms} arms, {bases} bases)"
    )]
    TooLarge {
        /// Arms asked for.
        arms: u64,
        /// Bases asked for.
        bases: u64,
    },
    /// Not a group number.
    #[error("there is no mode group {0}: groups are numbered 1 to 6")]
    NoSuchGroup(u64),
    /// A group with no possible target in this system.
    #[error("group {group} ({name}) does not exist in this system: it needs {needs}")]
    GroupAbsent {
        /// Group number.
        group: u8,
        /// Its name.
        name: &'static str,
        /// What it needs.
        needs: &'static str,
    },
    /// A target id that names no part.
    #[error("unknown part `{0}`: part ids are `<unit>.arm` or `<unit>.base`")]
    UnknownPart(String),
    /// A target set of the wrong kind or size for the group.
    #[error("group {group} takes {expects}; got {got}")]
    BadTargets {
        /// Group number.
        group: u8,
        /// What it takes.
        expects: &'static str,
        /// What was given.
        got: String,
    },
}

/// Per-group and total mode counts of a system: the JSON of `coop-teleop modes --json`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ModeCounts {
    /// `n`.
    pub arms: u32,
    /// `m`.
    pub bases: u32,
    /// Equation (1).
    pub total: u128,
    /// Each existing group (count > 0) in order.
    pub groups: Vec<GroupCount>,
}

/// Count of one group.
#[derive(Clone, Debug, PartialEq, Serialize, schemars::JsonSchema)]
pub struct GroupCount {
    /// Paper's number.
    pub group: u8,
    /// Paper's name.
    pub name: &'static str,
    /// Number of modes.
    pub count: u128,
}

/// Counts every group for `n` arms and `m` bases, or says why it cannot.
pub fn counts(n: u64, m: u64) -> Result<ModeCounts, ModeError> {
    if n > MAX_PARTS as u64 || m > MAX_PARTS as u64 {
        return Err(ModeError::TooLarge { arms: n, bases: m });
    }
    if n < 2 {
        return Err(ModeError::TooFewArms(n));
    }
    let (n, m) = (n as u32, m as u32);
    let groups: Vec<GroupCount> = Group::ALL
        .iter()
        .map(|g| GroupCount {
            group: g.number(),
            name: g.name(),
            count: g.count(n, m),
        })
        .filter(|g| g.count > 0)
        .collect();
    Ok(ModeCounts {
        arms: n,
        bases: m,
        total: total(n, m),
        groups,
    })
}

/// Equation (1) in closed form: `T = 2^n + 2^(m+1) + m - 3` (n >= 2, n, m <= 64).
pub fn total(n: u32, m: u32) -> u128 {
    (1u128 << n) + (1u128 << (m + 1)) + u128::from(m) - 3
}

/// What a mode acts on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Target {
    /// Group 1: one arm or one base.
    Part(Part),
    /// Groups 2 and 3: one base.
    Base(usize),
    /// Group 4: a set of at least two arms.
    Arms(ArmSet),
    /// Groups 5 and 6: a set of at least two bases and its leader (a member of the set).
    Bases {
        /// The bases, leader included.
        members: BaseSet,
        /// The base that takes the operator's velocity; the others follow it.
        leader: usize,
    },
}

/// A mode: a group and its target.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Mode {
    /// The group.
    pub group: Group,
    /// Its target.
    pub target: Target,
}

impl Mode {
    /// The base that takes the operator's velocity in groups 1 (when a base is targeted), 2, 3, 5, 6.
    pub fn leader(&self) -> Option<usize> {
        match self.target {
            Target::Part(Part::Base(b)) | Target::Base(b) => Some(b),
            Target::Bases { leader, .. } => Some(leader),
            _ => None,
        }
    }

    /// The bases this mode moves (leader and followers).
    pub fn moving_bases(&self) -> BaseSet {
        match self.target {
            Target::Part(Part::Base(b)) | Target::Base(b) => BaseSet::single(b),
            Target::Bases { members, .. } => members,
            _ => BaseSet::EMPTY,
        }
    }

    /// The targets as parts, leader first for base sets, otherwise in index order.
    pub fn parts(&self) -> Vec<Part> {
        match self.target {
            Target::Part(p) => vec![p],
            Target::Base(b) => vec![Part::Base(b)],
            Target::Arms(arms) => arms.iter().map(Part::Arm).collect(),
            Target::Bases { members, leader } => std::iter::once(Part::Base(leader))
                .chain(members.without(leader).iter().map(Part::Base))
                .collect(),
        }
    }
}

/// Mask of all `k` parts.
fn full_mask(k: usize) -> u64 {
    ArmSet::full(k).bits()
}

/// Rank of a mask among masks of >= 2 bits in increasing order: masks below it with >= 2 bits.
fn mask_rank(mask: u64) -> u128 {
    // Masks below `mask` with at most one bit: zero, and every power of two below it.
    let powers_below = u128::from(64 - (mask - 1).leading_zeros());
    u128::from(mask) - 1 - powers_below
}

/// Inverse of [`mask_rank`].
fn mask_unrank(rank: u128) -> Option<u64> {
    // mask = rank + 1 + p, where p = number of powers of two below mask.
    (2..=64u32).find_map(|p| {
        let candidate = u64::try_from(rank + 1 + u128::from(p)).ok()?;
        (candidate.count_ones() >= 2 && 64 - (candidate - 1).leading_zeros() == p)
            .then_some(candidate)
    })
}

/// The next mask of >= 2 bits within `k` bits after `mask`, wrapping to the first (`0b11`).
fn next_mask(mask: u64, k: usize) -> u64 {
    let full = full_mask(k);
    let mut v = mask.wrapping_add(1);
    if v.count_ones() < 2 {
        v = v.wrapping_add(1);
    }
    if v == 0 || v > full || v.count_ones() < 2 {
        0b11
    } else {
        v
    }
}

/// Mode selection for one system: the current mode, the grasp set, and where each group was
/// left, with the paper's two cycling buttons and direct selection.
#[derive(Clone, Debug)]
pub struct ModeSelector {
    n: usize,
    m: usize,
    mode: Mode,
    grasp: ArmSet,
    last: [Option<Target>; 6],
}

impl ModeSelector {
    /// Starts in group 1 on the first arm, with every arm in the grasp set.
    pub fn new(n: usize, m: usize) -> Self {
        ModeSelector {
            n,
            m,
            mode: Mode {
                group: Group::Individual,
                target: Target::Part(Part::Arm(0)),
            },
            grasp: ArmSet::full(n),
            last: [None; 6],
        }
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The grasp set: the arms that hold the object in groups 2 to 6, chosen by the last
    /// group-4 selection; all arms until then.
    pub fn grasp(&self) -> ArmSet {
        self.grasp
    }

    fn exists(&self, g: Group) -> bool {
        g.count(self.n as u32, self.m as u32) > 0
    }

    fn default_target(&self, g: Group) -> Target {
        match g {
            Group::Individual => Target::Part(Part::Arm(0)),
            Group::BaseObjectFixed | Group::BaseCarriesObject => Target::Base(0),
            Group::Cooperative => Target::Arms(self.grasp),
            Group::BasesCarryObject | Group::BasesObjectFixed => Target::Bases {
                members: BaseSet::full(self.m),
                leader: 0,
            },
        }
    }

    fn enter(&mut self, mode: Mode) {
        self.last[self.mode.group as usize - 1] = Some(self.mode.target);
        if let Target::Arms(arms) = mode.target {
            self.grasp = arms;
        }
        self.mode = mode;
    }

    /// Cycles to the next existing group (wrapping), at the target it was left at (group 4:
    /// the grasp set; groups 5 and 6: all bases, first base leading, on the first visit).
    pub fn cycle_group(&mut self) -> Mode {
        let start = self.mode.group as usize;
        let next = (1..=6)
            .map(|k| Group::ALL[(start - 1 + k) % 6])
            .find(|g| self.exists(*g))
            .unwrap_or(Group::Individual);
        let target = match next {
            Group::Cooperative => Target::Arms(self.grasp),
            g => self.last[g as usize - 1].unwrap_or_else(|| self.default_target(g)),
        };
        self.enter(Mode {
            group: next,
            target,
        });
        self.mode
    }

    /// Cycles to the next target inside the current group (wrapping).
    pub fn cycle_target(&mut self) -> Mode {
        let (n, m) = (self.n, self.m);
        let target = match self.mode.target {
            Target::Part(Part::Arm(i)) if i + 1 < n => Target::Part(Part::Arm(i + 1)),
            Target::Part(Part::Arm(_)) if m > 0 => Target::Part(Part::Base(0)),
            Target::Part(Part::Arm(_)) => Target::Part(Part::Arm(0)),
            Target::Part(Part::Base(j)) if j + 1 < m => Target::Part(Part::Base(j + 1)),
            Target::Part(Part::Base(_)) => Target::Part(Part::Arm(0)),
            Target::Base(j) => Target::Base((j + 1) % m.max(1)),
            Target::Arms(arms) => Target::Arms(next_set(arms, n)),
            Target::Bases { members, .. } => bases_led_by_first(next_set(members, m)),
        };
        self.enter(Mode {
            group: self.mode.group,
            target,
        });
        self.mode
    }

    /// Selects a group and target set directly (targets as part ids; for groups 5 and 6 the
    /// first listed base leads). An empty list selects the group at its default target.
    /// Validated: on error nothing changes.
    pub fn select(
        &mut self,
        system: &System,
        group: u64,
        targets: &[String],
    ) -> Result<Mode, ModeError> {
        let group = Group::from_number(group).ok_or(ModeError::NoSuchGroup(group))?;
        if !self.exists(group) {
            return Err(ModeError::GroupAbsent {
                group: group.number(),
                name: group.name(),
                needs: match group {
                    Group::BaseObjectFixed | Group::BaseCarriesObject => "at least one base",
                    _ => "at least two bases",
                },
            });
        }
        let parts = targets
            .iter()
            .map(|id| {
                system
                    .part(id)
                    .ok_or_else(|| ModeError::UnknownPart(id.clone()))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let target = if parts.is_empty() {
            match group {
                Group::Cooperative => Target::Arms(self.grasp),
                g => self.last[g as usize - 1].unwrap_or_else(|| self.default_target(g)),
            }
        } else {
            target_for(group, &parts, targets)?
        };
        self.enter(Mode { group, target });
        Ok(self.mode)
    }

    /// Position of the current mode in the fixed order (0-based) and within its group.
    pub fn position(&self) -> (u128, u128) {
        position(self.n, self.m, &self.mode)
    }
}

fn target_for(group: Group, parts: &[Part], ids: &[String]) -> Result<Target, ModeError> {
    let bad = |expects: &'static str| ModeError::BadTargets {
        group: group.number(),
        expects,
        got: format!("[{}]", ids.join(", ")),
    };
    let mut seen = 0u128; // arms in bits 0..64, bases in bits 64..128
    for p in parts {
        let bit = match p {
            Part::Arm(i) => 1u128 << i,
            Part::Base(i) => 1u128 << (64 + i),
        };
        if seen & bit != 0 {
            return Err(bad("distinct parts (a part is listed twice)"));
        }
        seen |= bit;
    }
    let arms = || -> Option<ArmSet> {
        parts
            .iter()
            .map(|p| match p {
                Part::Arm(i) => Some(*i),
                Part::Base(_) => None,
            })
            .collect()
    };
    let bases = || -> Option<BaseSet> {
        parts
            .iter()
            .map(|p| match p {
                Part::Base(i) => Some(*i),
                Part::Arm(_) => None,
            })
            .collect()
    };
    match group {
        Group::Individual => match parts {
            [p] => Ok(Target::Part(*p)),
            _ => Err(bad("exactly one arm or base")),
        },
        Group::BaseObjectFixed | Group::BaseCarriesObject => match parts {
            [Part::Base(b)] => Ok(Target::Base(*b)),
            _ => Err(bad("exactly one base")),
        },
        Group::Cooperative => match arms() {
            Some(arms) if arms.len() >= 2 => Ok(Target::Arms(arms)),
            _ => Err(bad("two or more arms")),
        },
        Group::BasesCarryObject | Group::BasesObjectFixed => match (bases(), parts.first()) {
            (Some(members), Some(Part::Base(leader))) if members.len() >= 2 => Ok(Target::Bases {
                members,
                leader: *leader,
            }),
            _ => Err(bad("two or more bases (the first listed leads)")),
        },
    }
}

/// Rank of a target inside its group in the fixed order.
fn rank_in_group(n: usize, target: &Target) -> u128 {
    match *target {
        Target::Part(Part::Arm(i)) => i as u128,
        Target::Part(Part::Base(j)) => (n + j) as u128,
        Target::Base(j) => j as u128,
        Target::Arms(arms) => mask_rank(arms.bits()),
        Target::Bases { members, .. } => mask_rank(members.bits()),
    }
}

/// Position of a mode in the fixed order: (index among all modes, index inside its group).
pub fn position(n: usize, m: usize, mode: &Mode) -> (u128, u128) {
    let before: u128 = Group::ALL
        .iter()
        .take_while(|g| **g != mode.group)
        .map(|g| g.count(n as u32, m as u32))
        .sum();
    let r = rank_in_group(n, &mode.target);
    (before + r, r)
}

/// The mode at position `index` of the fixed order, if any (inverse of [`position`]).
pub fn mode_at(n: usize, m: usize, index: u128) -> Option<Mode> {
    let mut rest = index;
    for g in Group::ALL {
        let c = g.count(n as u32, m as u32);
        if rest < c {
            let target = match g {
                Group::Individual if (rest as usize) < n => Target::Part(Part::Arm(rest as usize)),
                Group::Individual => Target::Part(Part::Base(rest as usize - n)),
                Group::BaseObjectFixed | Group::BaseCarriesObject => Target::Base(rest as usize),
                Group::Cooperative => Target::Arms(ArmSet::from_bits(mask_unrank(rest)?)),
                Group::BasesCarryObject | Group::BasesObjectFixed => {
                    bases_led_by_first(BaseSet::from_bits(mask_unrank(rest)?))
                }
            };
            return Some(Mode { group: g, target });
        }
        rest -= c;
    }
    None
}

/// Every mode in the fixed order, lazily (never materialised: for large systems take a prefix).
pub fn iter_modes(n: usize, m: usize) -> impl Iterator<Item = Mode> {
    Group::ALL.into_iter().flat_map(move |g| {
        let singles: Box<dyn Iterator<Item = Target>> = match g {
            Group::Individual => Box::new(
                (0..n)
                    .map(|i| Target::Part(Part::Arm(i)))
                    .chain((0..m).map(|j| Target::Part(Part::Base(j)))),
            ),
            Group::BaseObjectFixed | Group::BaseCarriesObject => Box::new((0..m).map(Target::Base)),
            Group::Cooperative => Box::new(masks(n).map(|a| Target::Arms(ArmSet::from_bits(a)))),
            Group::BasesCarryObject | Group::BasesObjectFixed => {
                Box::new(masks(m).map(|b| bases_led_by_first(BaseSet::from_bits(b))))
            }
        };
        singles.map(move |target| Mode { group: g, target })
    })
}

/// The set after `set` in the fixed order of sets of >= 2 of `k` members, wrapping.
fn next_set<K>(set: Set<K>, k: usize) -> Set<K> {
    Set::from_bits(next_mask(set.bits(), k))
}

/// A base set led by its lowest-numbered member (the default leader).
fn bases_led_by_first(members: BaseSet) -> Target {
    Target::Bases {
        members,
        leader: members.iter().next().unwrap_or(0),
    }
}

/// Masks of >= 2 of `k` bits in increasing order.
fn masks(k: usize) -> impl Iterator<Item = u64> {
    let full = full_mask(k);
    let mut cur: Option<u64> = (k >= 2).then_some(0b11);
    std::iter::from_fn(move || {
        let v = cur?;
        let next = next_mask(v, k);
        cur = (next > v && next <= full).then_some(next);
        Some(v)
    })
}

/// A mode described for display and the protocol.
#[derive(Clone, Debug, Serialize)]
pub struct ModeInfo {
    /// Paper's group number.
    pub group: u8,
    /// Paper's name.
    pub name: &'static str,
    /// Target part ids (leader first for base sets).
    pub targets: Vec<String>,
    /// Position in the fixed order of all modes, 0-based.
    pub index: u128,
    /// Total number of modes (Equation (1)).
    pub count: u128,
    /// Position inside the group, 0-based.
    pub group_index: u128,
    /// Number of modes of the group.
    pub group_count: u128,
}

/// Describes a mode of `system`.
pub fn describe(system: &System, mode: &Mode) -> ModeInfo {
    let (n, m) = (system.n(), system.m());
    let (index, group_index) = position(n, m, mode);
    ModeInfo {
        group: mode.group.number(),
        name: mode.group.name(),
        targets: mode
            .parts()
            .iter()
            .map(|p| system.part_id(*p).to_string())
            .collect(),
        index,
        count: total(n as u32, m as u32),
        group_index,
        group_count: mode.group.count(n as u32, m as u32),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    /// Brute force, independent of the closed form and of the iterator: walk every subset of the
    /// n + m parts and count the modes each group of Table 1 forms with it.
    fn brute_force(n: usize, m: usize) -> u128 {
        let mut t = 0u128;
        for subset in 0u64..(1 << (n + m)) {
            let arms = (subset & ((1 << n) - 1)).count_ones();
            let bases = (subset >> n).count_ones();
            let size = arms + bases;
            // Group 1: any single part.
            if size == 1 {
                t += 1;
            }
            // Groups 2 and 3: a single base.
            if arms == 0 && bases == 1 {
                t += 2;
            }
            // Group 4: two or more arms only.
            if bases == 0 && arms >= 2 {
                t += 1;
            }
            // Groups 5 and 6: two or more bases only.
            if arms == 0 && bases >= 2 {
                t += 2;
            }
        }
        t
    }

    #[test]
    fn paper_cases() {
        assert_eq!(total(2, 0), 3);
        assert_eq!(total(2, 1), 6);
        assert_eq!(total(2, 2), 11);
        let c = counts(2, 2).expect("counts");
        let per: Vec<_> = c.groups.iter().map(|g| (g.group, g.count)).collect();
        assert_eq!(per, vec![(1, 4), (2, 2), (3, 2), (4, 1), (5, 1), (6, 1)]);
        let c = counts(2, 0).expect("counts");
        assert_eq!(
            c.groups.iter().map(|g| g.group).collect::<Vec<_>>(),
            vec![1, 4]
        );
    }

    #[test]
    fn closed_form_equals_brute_force_and_the_iterator() {
        for n in 2..=10 {
            for m in 0..=8 {
                let closed = counts(n as u64, m as u64).expect("counts");
                let summed: u128 = closed.groups.iter().map(|g| g.count).sum();
                assert_eq!(closed.total, summed, "n={n} m={m}");
                assert_eq!(closed.total, brute_force(n, m), "n={n} m={m}");
                if n + m <= 14 {
                    assert_eq!(
                        iter_modes(n, m).count() as u128,
                        closed.total,
                        "n={n} m={m}"
                    );
                }
            }
        }
    }

    #[test]
    fn large_systems_count_exactly_and_refuse_beyond_64() {
        let c = counts(64, 64).expect("64 x 64");
        assert_eq!(c.total, (1u128 << 64) + (1u128 << 65) + 64 - 3);
        assert_eq!(counts(20, 0).expect("20").total, (1 << 20) - 3 + 2);
        assert!(matches!(counts(65, 1), Err(ModeError::TooLarge { .. })));
        assert!(matches!(counts(1, 1), Err(ModeError::TooFewArms(1))));
    }

    #[test]
    fn position_and_mode_at_are_inverse() {
        for (n, m) in [(2, 2), (3, 0), (4, 3), (5, 5)] {
            for (i, mode) in iter_modes(n, m).enumerate() {
                assert_eq!(position(n, m, &mode).0, i as u128, "{mode:?}");
                assert_eq!(mode_at(n, m, i as u128), Some(mode));
            }
            assert_eq!(mode_at(n, m, total(n as u32, m as u32)), None);
        }
        // Far into a huge system.
        let mode = Mode {
            group: Group::Cooperative,
            target: Target::Arms(ArmSet::from_bits(u64::MAX)),
        };
        let (i, _) = position(64, 64, &mode);
        assert_eq!(mode_at(64, 64, i), Some(mode));
    }

    fn paper_system() -> System {
        let text = r#"
[[unit]]
id = "husky"
[unit.base]
kind = "skid_steer"
[unit.arm]
base_from_mount = {}
reach = { max_radius = 0.9 }
[[unit]]
id = "dingo"
[unit.base]
kind = "holonomic"
[unit.arm]
base_from_mount = {}
reach = { max_radius = 0.7 }
"#;
        crate::config::from_text(text, Path::new("p.toml"))
            .expect("valid")
            .system
    }

    #[test]
    fn cycling_visits_every_mode_of_the_paper_system() {
        let s = paper_system();
        let mut sel = ModeSelector::new(2, 2);
        let mut seen = std::collections::HashSet::new();
        for _ in 0..6 {
            let g = sel.mode().group;
            loop {
                seen.insert(sel.mode());
                let next = sel.cycle_target();
                if seen.contains(&next) {
                    break;
                }
            }
            assert_eq!(sel.mode().group, g);
            sel.cycle_group();
        }
        assert_eq!(seen.len(), 11);
        assert_eq!(
            sel.mode().group,
            Group::Individual,
            "six group cycles wrap to group 1"
        );
        let info = describe(&s, &sel.mode());
        assert_eq!(info.count, 11);
    }

    #[test]
    fn cycle_group_skips_absent_groups() {
        let mut sel = ModeSelector::new(2, 0);
        assert_eq!(sel.cycle_group().group, Group::Cooperative);
        assert_eq!(sel.cycle_group().group, Group::Individual);
        let mut sel = ModeSelector::new(2, 1);
        let seq: Vec<u8> = (0..5).map(|_| sel.cycle_group().group.number()).collect();
        assert_eq!(seq, vec![2, 3, 4, 1, 2]);
    }

    #[test]
    fn direct_selection_is_validated_and_sets_the_grasp() {
        let s = paper_system();
        let mut sel = ModeSelector::new(2, 2);
        let before = sel.mode();
        let ids = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert!(matches!(
            sel.select(&s, 7, &[]),
            Err(ModeError::NoSuchGroup(7))
        ));
        assert!(matches!(
            sel.select(&s, 4, &ids(&["husky.arm"])),
            Err(ModeError::BadTargets { .. })
        ));
        assert!(matches!(
            sel.select(&s, 4, &ids(&["husky.arm", "husky.arm"])),
            Err(ModeError::BadTargets { .. })
        ));
        assert!(matches!(
            sel.select(&s, 2, &ids(&["husky.arm"])),
            Err(ModeError::BadTargets { .. })
        ));
        assert!(matches!(
            sel.select(&s, 5, &ids(&["x.base", "husky.base"])),
            Err(ModeError::UnknownPart(_))
        ));
        assert_eq!(sel.mode(), before, "failed selections change nothing");
        let m = sel
            .select(&s, 5, &ids(&["dingo.base", "husky.base"]))
            .expect("valid");
        assert_eq!(m.leader(), Some(1));
        assert_eq!(describe(&s, &m).targets, vec!["dingo.base", "husky.base"]);
        sel.select(&s, 4, &ids(&["dingo.arm", "husky.arm"]))
            .expect("valid");
        assert_eq!(sel.grasp(), ArmSet::from_bits(0b11));
    }

    #[test]
    fn mask_cycle_wraps() {
        let mut sel = ModeSelector::new(3, 0);
        sel.cycle_group(); // group 4 at the grasp set (all three arms)
        assert_eq!(sel.mode().target, Target::Arms(ArmSet::from_bits(0b111)));
        let order: Vec<Target> = (0..4).map(|_| sel.cycle_target().target).collect();
        assert_eq!(
            order,
            vec![
                Target::Arms(ArmSet::from_bits(0b011)),
                Target::Arms(ArmSet::from_bits(0b101)),
                Target::Arms(ArmSet::from_bits(0b110)),
                Target::Arms(ArmSet::from_bits(0b111))
            ]
        );
        // 64 arms: the last mask wraps to the first.
        assert_eq!(next_mask(u64::MAX, 64), 0b11);
    }
}
