//! Groups 2-6: the held object, the formation, the strain guard, and the tick of a cooperative
//! mode (DESIGN §4-§6).
//!
//! One tick: check that everything the mode needs is localised, linked and reporting; establish
//! the object if none is held; check the strain measured from EE feedback; capture the
//! formation at mode entry; turn the operator's command into a request (the leader's velocity,
//! the object's twist); let the [`Planner`] decide how much of it is safe and what every base
//! is sent; evolve the object; and give every grasping arm its target by the one rule.

use super::formation::Follower;
use super::limits::Limit;
use super::object::{GraspError, HeldObject, pairwise};
use super::step::{Plan, Planner};
use super::{Controller, Freeze, Measured, TickOutput, planar_gap};
use crate::geometry::{Iso, Planar, Twist, apply_twist};
use crate::modes::{Group, Mode};
use crate::sets::ArmSet;
use crate::system::Part;
use nalgebra::Vector3;
use std::sync::Arc;

fn asked_now(request: &crate::geometry::BaseVelocity, twist: &Twist) -> bool {
    !request.is_zero() || !twist.is_zero()
}

/// The strain of `object` measured from the world EE poses `ees` (grasp order): the largest
/// change of a pairwise distance since establishment, and the pair of arms it is between.
pub(super) fn measured_strain(object: &HeldObject, ees: &[(usize, Iso)]) -> (f64, (usize, usize)) {
    let positions: Vec<Vector3<f64>> = ees.iter().map(|(_, p)| p.translation.vector).collect();
    let now = pairwise(&positions);
    let rest = pairwise(
        &object
            .object_from_ee
            .iter()
            .map(|(_, g)| g.translation.vector)
            .collect::<Vec<_>>(),
    );
    let mut worst = (0.0, (0, 0));
    let mut k = 0;
    for i in 0..ees.len() {
        for j in i + 1..ees.len() {
            if let (Some(d), Some(d0)) = (now.get(k), rest.get(k)) {
                let s = (d - d0).abs();
                if s > worst.0 {
                    worst = (s, (ees[i].0, ees[j].0));
                }
            }
            k += 1;
        }
    }
    worst
}

impl Controller {
    /// The operator's request this tick: the leader's base velocity and (group 4) the
    /// object's twist, both zero unless motion is allowed.
    fn request(
        &self,
        mode: Mode,
        active: bool,
        axes: [f64; 6],
        limits: &mut Vec<Limit>,
    ) -> (crate::geometry::BaseVelocity, Twist) {
        let s = &self.config.speeds;
        let request = match mode.leader() {
            Some(l) if active => self.base_request(l, axes, limits),
            _ => crate::geometry::BaseVelocity::ZERO,
        };
        let twist = if mode.group == Group::Cooperative && active {
            Twist {
                linear: Vector3::new(axes[0], axes[1], axes[2]) * s.object_linear,
                angular: Vector3::new(axes[3], axes[4], axes[5]) * s.object_angular,
            }
        } else {
            Twist::zero()
        };
        (request, twist)
    }

    /// Where the object is this tick before it moves: it rides with the leader in groups 3
    /// and 5, from where it was when the motion started — and stays with the leader after a
    /// stop too, while the leader coasts to rest (that is the stop the limits predicted).
    fn carried_object(
        &mut self,
        mode: Mode,
        at_rest: bool,
        leader_now: Option<Iso>,
        object: &HeldObject,
    ) -> Iso {
        let carrying = matches!(
            mode.group,
            Group::BaseCarriesObject | Group::BasesCarryObject
        );
        if carrying
            && at_rest
            && self.carry.is_none()
            && let Some(wl) = leader_now
        {
            self.carry = Some(wl.inverse() * object.world_from_object);
        }
        match (self.carry, leader_now) {
            (Some(lo), Some(wl)) if carrying => wl * lo,
            _ => object.world_from_object,
        }
    }

    /// Takes the step's plan into the output (limits, margins, step scale, base commands),
    /// and updates the followers: their new integrals, desired poses and errors.
    fn apply_plan(
        &mut self,
        m: &Measured,
        plan: &Plan,
        asked: bool,
        leader_now: Option<Iso>,
        out: &mut TickOutput,
    ) {
        out.limits.extend(plan.limits.iter().copied());
        out.stop_margins = plan.stop_margins.clone();
        if asked {
            out.step_scale = plan.alpha;
        }
        out.base_commands = plan.commands.clone();
        out.moving = (asked && plan.alpha > 0.0) || out.base_commands.iter().any(|c| !c.is_zero());
        let Some(formation) = self.formation.as_mut() else {
            return;
        };
        for (f, i) in formation.iter_mut().zip(&plan.integrals) {
            f.integral = *i;
        }
        if let Some(wl) = leader_now.map(|p| Planar::from_pose(&p)) {
            for f in formation.iter() {
                let desired = f.desired(wl);
                out.formation_targets[f.base] = Some(desired);
                out.formation_errors[f.base] =
                    m.world_from_base[f.base].map(|p| planar_gap(desired, Planar::from_pose(&p)));
            }
        }
    }

    /// Groups 2-6 on one tick: checks and guards, the request, the step's plan under every
    /// limit, then the object moves per group and every grasping arm follows it.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn cooperative(
        &mut self,
        m: &Measured,
        mode: Mode,
        grasp: ArmSet,
        active: bool,
        axes: [f64; 6],
        now: f64,
        dt: f64,
        out: &mut TickOutput,
    ) {
        self.check_needs(m, mode, grasp, out);
        if self.object.as_ref().is_some_and(|o| o.grasp != grasp) {
            self.object = None;
        }
        if !out.freeze.is_empty() {
            self.carry = None;
            return;
        }
        // An object is only established from bases at rest: one still coasting would take its
        // arm along a path no prediction of this mode made.
        let at_rest = self.guard_coasting(mode, grasp, now, out);
        if !at_rest && self.object.is_none() {
            return;
        }
        let Some(object) = self.ensure_object(m, grasp, out) else {
            return;
        };
        let strain_ok = self.guard_strain(m, &object, out);
        if at_rest {
            self.capture_formation(m, mode);
        }

        let leader = mode.leader();
        let active = active && strain_ok && at_rest;
        let (request, twist) = self.request(mode, active, axes, &mut out.limits);
        let leader_now = leader.and_then(|l| m.world_from_base[l]);
        let world_from_object = self.carried_object(mode, at_rest, leader_now, &object);

        let followers = self.formation.clone().unwrap_or_default();
        let plan = Planner {
            system: &self.system,
            config: &self.config,
            group: mode.group,
            leader,
            object: &object,
            world_from_object,
            world_from_base: &m.world_from_base,
            logs: &self.logs,
            previous: &self.commands,
            followers: &followers,
            now,
            dt,
            request,
            twist,
            axes: (self.translation_axes, self.rotation_axes),
            mount_from_ee: &m.mount_from_ee,
            last_targets: &self.targets,
            active,
            previous_alpha: self.last_alpha,
        }
        .plan();
        self.last_alpha = if asked_now(&request, &twist) {
            plan.alpha
        } else {
            1.0
        };
        let asked = !request.is_zero() || !twist.is_zero();
        self.apply_plan(m, &plan, asked, leader_now, out);

        // Evolve the object, then the one rule for every grasping arm.
        let world_from_object = if mode.group == Group::Cooperative {
            apply_twist(
                &world_from_object,
                &plan.twist,
                dt,
                self.translation_axes,
                self.rotation_axes,
            )
        } else {
            world_from_object
        };
        if let Some(o) = self.object.as_mut() {
            o.world_from_object = world_from_object;
        }
        self.hold_object(m, &object, &world_from_object);
    }

    /// Freezes for everything the mode needs that is missing: a base's localisation or link, a
    /// grasping arm's link or feedback.
    fn check_needs(&self, m: &Measured, mode: Mode, grasp: ArmSet, out: &mut TickOutput) {
        let sys = Arc::clone(&self.system);
        let mut needed = mode.moving_bases();
        for a in grasp.iter() {
            if let Some(b) = sys.arms[a].base() {
                needed.insert(b);
            }
        }
        for b in needed.iter() {
            if !m.base_link_ok[b] {
                out.freeze.push(Freeze::LinkDown(Part::Base(b)));
            } else if m.world_from_base[b].is_none() {
                out.freeze.push(Freeze::StaleLocalisation(b));
                out.tracking_ok = false;
            }
        }
        for a in grasp.iter() {
            if !m.arm_link_ok[a] {
                out.freeze.push(Freeze::LinkDown(Part::Arm(a)));
            } else if m.mount_from_ee[a].is_none() {
                out.freeze.push(Freeze::NoFeedback(a));
            }
            if let Some(g) = self.grippers[a].filter(|g| !g.holds()) {
                out.freeze.push(Freeze::Gripper(a, g.shown_state()));
            }
        }
    }

    /// The held object, established from the grasp set's EEs if none is held (once the pose
    /// filters of their bases have settled).
    fn ensure_object(
        &mut self,
        m: &Measured,
        grasp: ArmSet,
        out: &mut TickOutput,
    ) -> Option<HeldObject> {
        if self.object.is_none() {
            let unsettled: Vec<usize> = grasp
                .iter()
                .filter_map(|a| self.system.arms[a].base())
                .filter(|b| !m.settled[*b])
                .collect();
            if !unsettled.is_empty() {
                out.freeze
                    .extend(unsettled.into_iter().map(Freeze::Settling));
                out.freeze.dedup();
                return None;
            }
            let ees: Vec<(usize, Iso)> = grasp
                .iter()
                .filter_map(|a| Some((a, m.world_from_mount[a]? * m.mount_from_ee[a]?)))
                .collect();
            match HeldObject::establish(grasp, &ees) {
                Ok(obj) => {
                    // Grasping arms now follow the object: start from where they are. A new
                    // object is carried from where it is now.
                    for (a, _) in &ees {
                        self.targets[*a] = m.mount_from_ee[*a];
                    }
                    self.object = Some(obj);
                    self.carry = None;
                    self.strain_frozen = false;
                }
                Err(GraspError::Coincident(a, b)) => {
                    out.freeze.push(Freeze::DegenerateGrasp(a, b));
                    return None;
                }
                Err(GraspError::TooFew) => return None,
            }
        }
        self.object.clone()
    }

    /// The measured strain guard: beyond `freeze_m` cooperative motion freezes (and stays
    /// frozen until the strain is back below `warn_m`). Returns whether motion may go on.
    fn guard_strain(&mut self, m: &Measured, object: &HeldObject, out: &mut TickOutput) -> bool {
        let ees: Vec<(usize, Iso)> = object
            .object_from_ee
            .iter()
            .filter_map(|(a, _)| Some((*a, m.world_from_mount[*a]? * m.mount_from_ee[*a]?)))
            .collect();
        if ees.len() != object.object_from_ee.len() {
            return true;
        }
        let (strain, (a, b)) = measured_strain(object, &ees);
        let s = &self.config.strain;
        if strain > s.freeze_m {
            self.strain_frozen = true;
        } else if strain < s.warn_m {
            self.strain_frozen = false;
        }
        if self.strain_frozen {
            out.freeze.push(Freeze::Strain(a, b, strain));
            self.carry = None;
        }
        !self.strain_frozen
    }

    /// Right after a mode change, the mode's motion waits for every base it involves (the ones
    /// it moves and the ones carrying grasping arms) to have stopped from what earlier modes
    /// commanded: a base still coasting into a new mode would drag the object (or its arm)
    /// along a path no prediction of this mode made. Returns whether they are at rest.
    fn guard_coasting(
        &mut self,
        mode: Mode,
        grasp: ArmSet,
        now: f64,
        out: &mut TickOutput,
    ) -> bool {
        if !self.coast_guard {
            return true;
        }
        let sys = Arc::clone(&self.system);
        let mut involved = mode.moving_bases();
        for a in grasp.iter() {
            if let Some(b) = sys.arms[a].base() {
                involved.insert(b);
            }
        }
        let moving: Vec<usize> = involved
            .iter()
            .filter(|b| {
                let d = &sys.bases[*b].dynamics;
                let log = &self.logs[*b];
                !log.last().is_zero()
                    || log
                        .velocity_at(d, now + d.delay)
                        .to_array()
                        .iter()
                        .chain(log.velocity_at(d, now).to_array().iter())
                        .any(|v| v.abs() > 1e-3)
            })
            .collect();
        if moving.is_empty() {
            self.coast_guard = false;
            return true;
        }
        out.freeze.extend(moving.into_iter().map(Freeze::Coasting));
        false
    }

    /// Captures the followers' places in the formation when a base-set mode is entered.
    fn capture_formation(&mut self, m: &Measured, mode: Mode) {
        let base_set = matches!(
            mode.group,
            Group::BasesCarryObject | Group::BasesObjectFixed
        );
        let Some(l) = mode.leader() else {
            return;
        };
        if !base_set || self.formation.is_some() {
            return;
        }
        let Some(wl) = m.world_from_base[l].map(|p| Planar::from_pose(&p)) else {
            return;
        };
        let followers = mode
            .moving_bases()
            .iter()
            .filter(|b| *b != l)
            .filter_map(|b| {
                let wf = Planar::from_pose(&m.world_from_base[b]?);
                Some(Follower {
                    base: b,
                    leader_from_follower: wl.inverse().compose(wf),
                    integral: Default::default(),
                })
            })
            .collect();
        self.formation = Some(followers);
    }
}
