//! One control step of the core (`cargo bench`), two ways:
//!
//! - `control_step`: per mode group and system size, on units on a circle around a shared
//!   object (`control::ideal::circle_system`) with ideal base dynamics: 2, 8, 32 and 64 mobile
//!   manipulators (arm on a holonomic base), and 128 units as 64 fixed arms plus 64 bases
//!   without arms (target sets are 64-bit masks: at most 64 arms and 64 bases). One
//!   `Controller::step` from a warmed state (object held, formation captured) with the deadman
//!   held and a small command on every axis.
//! - `shipped`: the shipped simulated systems (the paper's simulation, its legged experiment,
//!   the ring of six) in groups 4, 5 and 6, one step taken 2 s into a full-stick drive on the
//!   embedded simulator, where the limits act and the stop predictions cover legged bases.

use coop_teleop::config::{ControlConfig, FilterConfig};
use coop_teleop::control::ideal::{CircleSpec, circle_system};
use coop_teleop::control::safety::{OperatorCommand, OperatorInput};
use coop_teleop::control::{Controller, Event};
use criterion::{BatchSize, BenchmarkId, Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use std::sync::Arc;

fn spec(units: Vec<(bool, usize, bool)>) -> CircleSpec {
    let k = units.len();
    CircleSpec {
        radius: 1.2 + 0.05 * k as f64,
        object_radius: 0.2 + 0.05 * k as f64,
        object_height: 0.8,
        jitter: vec![(0.0, 0.0, 0.0); k],
        reach_slack: 0.5,
        lag: (0.0, 0.0),
        units,
    }
}

fn systems() -> Vec<(String, CircleSpec)> {
    let mut out: Vec<(String, CircleSpec)> = [2usize, 8, 32, 64]
        .iter()
        .map(|k| (format!("{k}"), spec(vec![(true, 0, true); *k])))
        .collect();
    let mut mixed = vec![(false, 0, true); 64];
    mixed.extend(vec![(true, 0, false); 64]);
    out.push(("128".into(), spec(mixed)));
    out
}

fn operator(seq: u64, deadman: bool, time: f64) -> OperatorInput {
    OperatorInput {
        session: Some(1),
        command: Some(OperatorCommand {
            seq,
            axes: [0.05, 0.03, 0.02, 0.02, 0.01, 0.03],
            deadman,
            received: time,
        }),
    }
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("control_step");
    for (units, spec) in systems() {
        let (system, mut plant) = circle_system(&spec);
        for g in 1..=6u64 {
            let exists = coop_teleop::modes::Group::from_number(g)
                .is_some_and(|grp| grp.count(system.n() as u32, system.m() as u32) > 0);
            if !exists {
                continue;
            }
            // The exact plant localises exactly: no pose filter.
            let mut ctl = Controller::new(Arc::clone(&system), ControlConfig::default())
                .with_filter(FilterConfig {
                    enabled: false,
                    ..FilterConfig::default()
                });
            let dt = 1.0 / 250.0;
            plant.time = 0.0;
            let select = vec![Event::Select {
                group: g,
                targets: vec![],
            }];
            for (k, deadman) in [false, true, true].iter().enumerate() {
                let events = if k == 0 { select.clone() } else { vec![] };
                let input = plant.input(&system, operator(k as u64, *deadman, plant.time), events);
                let out = ctl.step(&input);
                assert!(
                    out.freeze.is_empty(),
                    "warm-up of group {g} with {units} units froze: {:?}",
                    out.freeze
                );
                plant.time += dt;
            }
            let input = plant.input(&system, operator(9, true, plant.time), vec![]);
            group.bench_with_input(
                BenchmarkId::new(format!("group{g}"), &units),
                &input,
                |b, input| {
                    b.iter_batched_ref(
                        || ctl.clone(),
                        |ctl| black_box(ctl.step(input)),
                        BatchSize::SmallInput,
                    )
                },
            );
        }
    }
    group.finish();
}

/// A step of the shipped systems mid-drive.
fn shipped(c: &mut Criterion) {
    use coop_teleop::bench::{BenchConfig, Session};
    use coop_teleop::config::FollowerLaw;
    let mut group = c.benchmark_group("shipped");
    for (file, name) in [
        ("config/sim-paper.toml", "sim-paper"),
        ("config/legged-sim.toml", "legged-sim"),
        ("config/large.toml", "large"),
    ] {
        let Ok(bc) = BenchConfig::load(std::path::Path::new(file)) else {
            continue;
        };
        for (g, axes) in [
            (4u64, [0.6, 0.0, 0.3, 0.5, 0.0, 0.0]),
            (5, [1.0, 0.0, 0.0, 0.0, 0.0, 0.4]),
            (6, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        ] {
            if coop_teleop::modes::Group::from_number(g)
                .is_none_or(|grp| grp.count(bc.system.n() as u32, bc.system.m() as u32) == 0)
            {
                continue;
            }
            let mut s = Session::new(&bc, FollowerLaw::ClosedLoop, true);
            let mut events = vec![Event::Select {
                group: g,
                targets: vec![],
            }];
            while s.time() < 3.5 {
                let t = s.time();
                let (a, deadman) = if t < 1.2 {
                    ([0.0; 6], false)
                } else if t < 1.5 {
                    ([0.0; 6], true)
                } else {
                    (axes, true)
                };
                s.tick(a, deadman, std::mem::take(&mut events));
            }
            let input = s.next_input(axes, true);
            group.bench_with_input(
                BenchmarkId::new(format!("group{g}"), name),
                &input,
                |b, input| {
                    b.iter_batched_ref(
                        || s.controller.clone(),
                        |ctl| black_box(ctl.step(input)),
                        BatchSize::SmallInput,
                    )
                },
            );
        }
    }
    group.finish();
}

criterion_group!(benches, bench, shipped);
criterion_main!(benches);
