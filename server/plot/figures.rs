//! The figure types, as data: each turns a recording's samples into panels of named lines
//! (axes, units and the lines the paper draws), or says why the recording cannot make it.
//! Drawing them is [`super::render`]'s.

use super::samples::Sample;

/// Most points a line segment keeps (evenly decimated beyond).
const MAX_POINTS: usize = 3000;
/// A pause longer than this between two kept samples (seconds) breaks a line: the figure
/// does not draw across times it leaves out.
const GAP_S: f64 = 0.25;

/// Part names per unit (config order): the arm's and the base's ids.
#[derive(Clone, Debug, Default)]
pub(crate) struct Names {
    /// Each unit's arm id, if it has an arm.
    pub(crate) arms: Vec<Option<String>>,
    /// Each unit's base id, if it has a base.
    pub(crate) bases: Vec<Option<String>>,
}

/// One named line, possibly in several pieces.
#[derive(Clone, Debug)]
pub(crate) struct Line {
    /// Its legend.
    pub(crate) name: String,
    /// Its pieces (x, y).
    pub(crate) segments: Vec<Vec<(f64, f64)>>,
    /// Drawn dashed (the paper's reference lines: the initial circle, the difference).
    pub(crate) dashed: bool,
    /// Colour index.
    pub(crate) colour: usize,
}

/// One set of axes.
#[derive(Clone, Debug)]
pub(crate) struct Panel {
    /// Horizontal axis label with unit.
    pub(crate) x_label: String,
    /// Vertical axis label with unit.
    pub(crate) y_label: String,
    /// Its lines.
    pub(crate) lines: Vec<Line>,
    /// Same scale on both axes (a trajectory in a plane).
    pub(crate) equal: bool,
}

/// A figure type.
pub(crate) struct FigureKind {
    /// Its name on the command line.
    pub(crate) name: &'static str,
    /// Its title.
    pub(crate) title: &'static str,
    /// What it shows (for `--list`).
    pub(crate) about: &'static str,
    build: fn(&[Sample], &Names) -> Result<Vec<Panel>, String>,
}

impl FigureKind {
    /// The panels from `samples`, or why there is nothing to draw.
    pub(crate) fn build(&self, samples: &[Sample], names: &Names) -> Result<Vec<Panel>, String> {
        (self.build)(samples, names)
    }
}

/// Every figure type.
pub(crate) const FIGURES: &[FigureKind] = &[
    FigureKind {
        name: "roll",
        title: "EE tracks during object roll (cf. Figure 7)",
        about: "EE tracks in the world y-z plane during bimanual manipulation (group 4), with the circle of the initial grasp (Figure 7: object roll)",
        build: |s, n| plane_tracks(s, n, 1, 2),
    },
    FigureKind {
        name: "yaw",
        title: "EE tracks during object yaw (cf. Figure 8)",
        about: "EE tracks in the world x-y plane during bimanual manipulation (group 4), with the circle of the initial grasp (Figure 8: object yaw)",
        build: |s, n| plane_tracks(s, n, 0, 1),
    },
    FigureKind {
        name: "ee-xyz",
        title: "EE displacements (cf. Figure 9)",
        about: "X, Y and Z displacement of every EE against time, whatever the mode (Figure 9)",
        build: ee_displacements,
    },
    FigureKind {
        name: "bases",
        title: "Bases and their difference in group 5 (cf. Figure 13)",
        about: "x and y of two bases and their difference against time during group 5 (Figure 13)",
        build: bases,
    },
    FigureKind {
        name: "ee-position",
        title: "EE positions in bimanual manipulation (cf. Figures 14-15)",
        about: "Cartesian position of each grasping EE against time during bimanual manipulation (Figures 14-15)",
        build: ee_positions,
    },
    FigureKind {
        name: "strain",
        title: "Grasp strain",
        about: "grasp strain, measured and simulated, against time while the object is held",
        build: strain,
    },
    FigureKind {
        name: "follower-error",
        title: "Follower formation error",
        about: "formation position and heading error of each follower base against time (groups 5 and 6)",
        build: follower_error,
    },
];

/// The figure type called `name`.
pub(crate) fn find(name: &str) -> Option<&'static FigureKind> {
    FIGURES.iter().find(|f| f.name == name)
}

/// Names of the figures `samples` can make.
pub(crate) fn available(samples: &[Sample], names: &Names) -> Vec<&'static str> {
    FIGURES
        .iter()
        .filter(|f| f.build(samples, names).is_ok())
        .map(|f| f.name)
        .collect()
}

const AXIS: [&str; 3] = ["x", "y", "z"];

/// A named track of `(t, x, y)` points.
type Track = (String, Vec<(f64, f64, f64)>);

/// Splits `(t, x, y)` at gaps in `t` into decimated `(x, y)` segments.
fn segments(points: &[(f64, f64, f64)]) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64, f64)>> = Vec::new();
    for &p in points {
        match out.last_mut() {
            Some(seg) if seg.last().is_some_and(|q| p.0 - q.0 <= GAP_S) => seg.push(p),
            _ => out.push(vec![p]),
        }
    }
    out.into_iter()
        .map(|seg| {
            let stride = seg.len().div_ceil(MAX_POINTS).max(1);
            let mut kept: Vec<(f64, f64)> =
                seg.iter().step_by(stride).map(|p| (p.1, p.2)).collect();
            if let Some(last) = seg.last()
                && (seg.len() - 1) % stride != 0
            {
                kept.push((last.1, last.2));
            }
            kept
        })
        .collect()
}

fn line(name: String, points: &[(f64, f64, f64)], colour: usize) -> Line {
    Line {
        name,
        segments: segments(points),
        dashed: false,
        colour,
    }
}

fn time_panel(y_label: String, lines: Vec<Line>) -> Panel {
    Panel {
        x_label: "time (s)".into(),
        y_label,
        lines,
        equal: false,
    }
}

/// The samples of bimanual manipulation with the object held.
fn manipulation(samples: &[Sample]) -> Result<Vec<&Sample>, String> {
    let held: Vec<&Sample> = samples
        .iter()
        .filter(|s| s.mode.group == 4 && s.object.as_ref().is_some_and(|o| o.held))
        .collect();
    if held.len() < 2 {
        return Err(
            "no bimanual manipulation (group 4 with the object held) in this time range".into(),
        );
    }
    Ok(held)
}

/// Each arm's EE over `samples` as `(t, f(p))`, with its name and its unit's index.
fn ee_points(
    samples: &[&Sample],
    names: &Names,
    f: impl Fn([f64; 3]) -> (f64, f64),
    with_time_x: bool,
) -> Vec<Track> {
    let mut out = Vec::new();
    for (k, name) in names.arms.iter().enumerate() {
        let Some(name) = name else { continue };
        let points: Vec<(f64, f64, f64)> = samples
            .iter()
            .filter_map(|s| {
                let p = s.robots.get(k)?.arm.as_ref()?.ee?.p;
                let (a, b) = f(p);
                Some(if with_time_x {
                    (s.time, s.time, b)
                } else {
                    (s.time, a, b)
                })
            })
            .collect();
        if !points.is_empty() {
            out.push((name.clone(), points));
        }
    }
    out
}

fn plane_tracks(
    samples: &[Sample],
    names: &Names,
    a: usize,
    b: usize,
) -> Result<Vec<Panel>, String> {
    let held = manipulation(samples)?;
    let tracks = ee_points(&held, names, |p| (p[a], p[b]), false);
    if tracks.len() < 2 {
        return Err("fewer than two EEs reported during bimanual manipulation".into());
    }
    let mut lines: Vec<Line> = tracks
        .iter()
        .enumerate()
        .map(|(i, (name, pts))| line(name.clone(), pts, i))
        .collect();
    // The circle through the EEs at the start: the object's centre, their distance across.
    let first = held[0];
    let ees: Vec<[f64; 3]> = first
        .robots
        .iter()
        .filter_map(|r| r.arm.as_ref()?.ee.map(|e| e.p))
        .collect();
    if let (Some(o), [e1, e2, ..]) = (&first.object, ees.as_slice()) {
        let d =
            ((e1[0] - e2[0]).powi(2) + (e1[1] - e2[1]).powi(2) + (e1[2] - e2[2]).powi(2)).sqrt();
        let (ca, cb) = (o.center[a], o.center[b]);
        let circle: Vec<(f64, f64)> = (0..=180)
            .map(|i| {
                let th = f64::from(i) * std::f64::consts::TAU / 180.0;
                (ca + d / 2.0 * th.cos(), cb + d / 2.0 * th.sin())
            })
            .collect();
        lines.push(Line {
            name: format!("initial grasp circle (d = {d:.3} m)"),
            segments: vec![circle],
            dashed: true,
            colour: 7,
        });
    }
    Ok(vec![Panel {
        x_label: format!("{} (m)", AXIS[a]),
        y_label: format!("{} (m)", AXIS[b]),
        lines,
        equal: true,
    }])
}

fn ee_displacements(samples: &[Sample], names: &Names) -> Result<Vec<Panel>, String> {
    let all: Vec<&Sample> = samples.iter().collect();
    let mut panels = Vec::new();
    for axis in 0..3 {
        let tracks = ee_points(&all, names, |p| (0.0, p[axis]), true);
        if tracks.is_empty() {
            return Err("no EE reported in this time range (no arms, or no arm feedback)".into());
        }
        let lines = tracks
            .iter()
            .enumerate()
            .map(|(i, (name, pts))| {
                let y0 = pts[0].2;
                let d: Vec<_> = pts.iter().map(|&(t, x, y)| (t, x, y - y0)).collect();
                line(name.clone(), &d, i)
            })
            .collect();
        panels.push(time_panel(
            format!("{} displacement (m)", AXIS[axis].to_uppercase()),
            lines,
        ));
    }
    Ok(panels)
}

fn bases(samples: &[Sample], names: &Names) -> Result<Vec<Panel>, String> {
    let group5: Vec<&Sample> = samples.iter().filter(|s| s.mode.group == 5).collect();
    if group5.is_empty() {
        return Err("no group 5 (bases together, object carried) in this time range".into());
    }
    let ids: Vec<(usize, &String)> = names
        .bases
        .iter()
        .enumerate()
        .filter_map(|(k, n)| n.as_ref().map(|n| (k, n)))
        .take(2)
        .collect();
    let [(k1, n1), (k2, n2)] = ids.as_slice() else {
        return Err("fewer than two bases in this system".into());
    };
    let pose = |s: &Sample, k: usize| s.robots.get(k)?.base.as_ref()?.pose.map(|p| p.p);
    let mut panels = Vec::new();
    for axis in 0..2 {
        let track = |k: usize| -> Vec<(f64, f64, f64)> {
            group5
                .iter()
                .filter_map(|s| pose(s, k).map(|p| (s.time, s.time, p[axis])))
                .collect()
        };
        let diff: Vec<(f64, f64, f64)> = group5
            .iter()
            .filter_map(|s| Some((s.time, s.time, pose(s, *k2)?[axis] - pose(s, *k1)?[axis])))
            .collect();
        let mut lines = vec![
            line((*n1).clone(), &track(*k1), 0),
            line((*n2).clone(), &track(*k2), 1),
        ];
        let mut d = line(format!("difference ({n2} - {n1})"), &diff, 7);
        d.dashed = true;
        lines.push(d);
        panels.push(time_panel(format!("{} (m)", AXIS[axis]), lines));
    }
    if panels
        .iter()
        .all(|p| p.lines.iter().all(|l| l.segments.is_empty()))
    {
        return Err("no base pose during group 5".into());
    }
    Ok(panels)
}

fn ee_positions(samples: &[Sample], names: &Names) -> Result<Vec<Panel>, String> {
    let held = manipulation(samples)?;
    let mut panels = Vec::new();
    for (k, name) in names.arms.iter().enumerate() {
        let Some(name) = name else { continue };
        let mut lines = Vec::new();
        for axis in 0..3 {
            let pts: Vec<(f64, f64, f64)> = held
                .iter()
                .filter_map(|s| {
                    let p = s.robots.get(k)?.arm.as_ref()?.ee?.p;
                    Some((s.time, s.time, p[axis]))
                })
                .collect();
            if !pts.is_empty() {
                lines.push(line(format!("{name} {}", AXIS[axis]), &pts, axis));
            }
        }
        if !lines.is_empty() {
            panels.push(time_panel(format!("{name} position (m)"), lines));
        }
    }
    if panels.is_empty() {
        return Err("no EE reported during bimanual manipulation".into());
    }
    Ok(panels)
}

fn strain(samples: &[Sample], _: &Names) -> Result<Vec<Panel>, String> {
    let held: Vec<(f64, &super::samples::Object)> = samples
        .iter()
        .filter_map(|s| s.object.as_ref().filter(|o| o.held).map(|o| (s.time, o)))
        .collect();
    if held.is_empty() {
        return Err("the object is never held in this time range".into());
    }
    let measured: Vec<_> = held
        .iter()
        .map(|(t, o)| (*t, *t, o.strain_measured * 1e3))
        .collect();
    let simulated: Vec<_> = held
        .iter()
        .filter_map(|(t, o)| o.strain_simulated.map(|v| (*t, *t, v * 1e3)))
        .collect();
    let mut lines = vec![line("measured".into(), &measured, 0)];
    if !simulated.is_empty() {
        lines.push(line("simulated".into(), &simulated, 1));
    }
    Ok(vec![time_panel("grasp strain (mm)".into(), lines)])
}

fn follower_error(samples: &[Sample], names: &Names) -> Result<Vec<Panel>, String> {
    let mut position = Vec::new();
    let mut heading = Vec::new();
    for (k, name) in names.bases.iter().enumerate() {
        let Some(name) = name else { continue };
        let errs: Vec<(f64, super::samples::FormationError)> = samples
            .iter()
            .filter_map(|s| Some((s.time, s.robots.get(k)?.base.as_ref()?.formation_error?)))
            .collect();
        if errs.is_empty() {
            continue;
        }
        let colour = position.len();
        let p: Vec<_> = errs
            .iter()
            .map(|(t, e)| (*t, *t, e.position * 1e3))
            .collect();
        let h: Vec<_> = errs
            .iter()
            .map(|(t, e)| (*t, *t, e.heading.to_degrees()))
            .collect();
        position.push(line(name.clone(), &p, colour));
        heading.push(line(name.clone(), &h, colour));
    }
    if position.is_empty() {
        return Err("no follower in formation (groups 5 and 6) in this time range".into());
    }
    Ok(vec![
        time_panel("formation position error (mm)".into(), position),
        time_panel("formation heading error (deg)".into(), heading),
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_break_at_gaps_and_keep_their_ends_when_decimated() {
        let mut pts: Vec<(f64, f64, f64)> = (0..10_000)
            .map(|i| (f64::from(i) * 0.004, f64::from(i), 0.0))
            .collect();
        pts.push((100.0, -1.0, 0.0));
        let segs = segments(&pts);
        assert_eq!(segs.len(), 2, "a gap breaks the line");
        assert!(segs[0].len() <= MAX_POINTS + 1, "{}", segs[0].len());
        assert_eq!(segs[0].first().map(|p| p.0), Some(0.0));
        assert_eq!(
            segs[0].last().map(|p| p.0),
            Some(9999.0),
            "the last point is kept"
        );
        assert_eq!(segs[1], vec![(-1.0, 0.0)]);
    }

    #[test]
    fn a_recording_without_arms_or_groups_makes_no_figure_and_says_why() {
        let sample: Sample = serde_json::from_str(
            r#"{"time":0,"mode":{"group":1},"robots":[{"base":{"pose":{"p":[0,0,0],"q":[0,0,0,1]},"formation_error":null},"arm":null}],"object":null}"#,
        )
        .expect("sample");
        let names = Names {
            arms: vec![None],
            bases: vec![Some("b".into())],
        };
        let samples = vec![sample.clone(), sample];
        assert!(available(&samples, &names).is_empty());
        let why = find("roll")
            .expect("roll")
            .build(&samples, &names)
            .expect_err("no data");
        assert!(why.contains("group 4"), "{why}");
        let why = find("ee-xyz")
            .expect("ee-xyz")
            .build(&samples, &names)
            .expect_err("no arms");
        assert!(why.contains("no EE"), "{why}");
    }
}
