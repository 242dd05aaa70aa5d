//! The columns of a trajectory, their units, and the two CSV layouts: `wide` (one
//! row per output time, `NAME.x` per robot) and `long` (one row per time and robot,
//! with a `robot` column), both from one ordered list of columns so that the header,
//! the rows and the `--meta` document cannot disagree.

use formation_core::simulate::Sample;
use serde::Serialize;

/// Which optional column groups a trajectory has.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Columns {
    /// `V2` and per robot torques and estimates (dynamic files).
    pub dynamic: bool,
    /// Per robot the commanded inputs, when saturation is active (not with a
    /// safety filter, whose nominal columns replace them).
    pub commanded: bool,
    /// The safety filter's columns: per robot the nominal command, and the
    /// `safety.*` columns.
    pub safety: bool,
}

/// One column kind: its name (without the `NAME.` prefix), unit and meaning.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct ColumnKind {
    /// Name, e.g. `xe`.
    pub name: &'static str,
    /// SI unit, or `1` for a dimensionless number.
    pub unit: &'static str,
    /// What it is, with the equation that defines it.
    pub description: &'static str,
}

const fn kind(name: &'static str, unit: &'static str, description: &'static str) -> ColumnKind {
    ColumnKind { name, unit, description }
}

/// The columns shared by all robots, before the robots' (wide) or before `robot` (long).
pub const GLOBAL_COLUMNS: [ColumnKind; 4] = [
    kind("t", "s", "time"),
    kind("s0", "1", "centre path parameter s₀ (a path parameter has no unit)"),
    kind("s0_dot", "1/s", "ṡ₀ of (20), the rate the loop applies (held between updates in sampled runs)"),
    kind(
        "V",
        "mixed",
        "Lyapunov function V of (14): ½Σ(x_e² + y_e² + θ_e² + γᵢ(sᵢ − s₀)²), in m², rad² and 1",
    ),
];

/// `V2` of (33), dynamic files only; a global column.
pub const V2_COLUMN: ColumnKind =
    kind("V2", "mixed", "Lyapunov function V₂ of (33): V plus the velocity-error and estimate terms");

/// The per-robot columns, in order (later groups are appended after them).
pub const ROBOT_COLUMNS: [ColumnKind; 10] = [
    kind("x", "m", "position x"),
    kind("y", "m", "position y"),
    kind("theta", "rad", "integrated heading θ (continuous, not wrapped)"),
    kind("s", "1", "path parameter sᵢ"),
    kind("s_dot", "1/s", "ṡᵢ of (22), the rate the loop applies (held between updates in sampled runs)"),
    kind("xe", "m", "tracking error x_e of (7)"),
    kind("ye", "m", "tracking error y_e of (7)"),
    kind("thetae", "rad", "heading error θ_e of (7), wrapped into (−π, π]"),
    kind("v", "m/s", "forward speed v applied (12; dynamic files: the state ν)"),
    kind("omega", "rad/s", "turn rate ω applied (18; dynamic files: the state ν)"),
];

/// Per-robot columns of dynamic files: torques of (34) and the estimates Θ̂ of
/// Θ = (m_c a, M̄11, M̄22, D̄11, D̄12, D̄22).
pub const DYNAMIC_ROBOT_COLUMNS: [ColumnKind; 8] = [
    kind("tau_r", "N m", "right wheel torque τ_R of (34), as applied"),
    kind("tau_l", "N m", "left wheel torque τ_L of (34), as applied"),
    kind("theta_hat1", "kg m", "estimate of m_c a"),
    kind("theta_hat2", "kg", "estimate of M̄11"),
    kind("theta_hat3", "kg m²", "estimate of M̄22"),
    kind("theta_hat4", "kg/s", "estimate of D̄11"),
    kind("theta_hat5", "kg m/s", "estimate of D̄12"),
    kind("theta_hat6", "kg m²/s", "estimate of D̄22"),
];

/// Per-robot commanded inputs (saturation active).
pub const COMMANDED_COLUMNS: [ColumnKind; 2] = [
    kind("v_cmd", "m/s", "forward speed as commanded, before saturation"),
    kind("omega_cmd", "rad/s", "turn rate as commanded, before saturation"),
];

/// Per-robot commanded torques (saturation active, dynamic files).
pub const COMMANDED_TORQUE_COLUMNS: [ColumnKind; 2] = [
    kind("tau_r_cmd", "N m", "τ_R as commanded, before saturation"),
    kind("tau_l_cmd", "N m", "τ_L as commanded, before saturation"),
];

/// Per-robot nominal commands (safety filter active).
pub const NOMINAL_COLUMNS: [ColumnKind; 2] = [
    kind("v_nom", "m/s", "forward speed v⁰ of the law (12), before the safety filter"),
    kind("omega_nom", "rad/s", "turn rate ω⁰ of the law (18), before the safety filter"),
];

/// The safety filter's global columns (docs/theory.md section 11).
pub const SAFETY_COLUMNS: [ColumnKind; 4] = [
    kind(
        "safety.active",
        "1",
        "1 if the filter changed a command at this state (sampled: at the last instant)",
    ),
    kind(
        "safety.h_min",
        "mixed",
        "smallest barrier value h considered: m² for pairs and circles, m for walls (inf: none)",
    ),
    kind("safety.d_min", "m", "smallest centre distance over the pairs the filter considers (inf: none)"),
    kind("safety.fallback", "1", "1 if the fallback u = 0 was applied at this state"),
];

/// One column of the wide layout: a kind, and the robot it belongs to (`None`: global).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WideColumn {
    /// Its kind.
    pub kind: ColumnKind,
    /// The robot's index, or `None` for a global column.
    pub robot: Option<usize>,
}

/// The wide columns of `n` robots, in the order of [`row_values`]: `t, s0, s0_dot, V`,
/// then `x, y, theta, s, s_dot, xe, ye, thetae, v, omega` per robot; for dynamic
/// files then `V2` and `tau_r, tau_l, theta_hat1…6` per robot; with saturation then
/// `v_cmd, omega_cmd` (and `tau_r_cmd, tau_l_cmd`) per robot; with a safety filter
/// instead `v_nom, omega_nom` per robot, then `safety.active, safety.h_min,
/// safety.d_min, safety.fallback`.
pub fn wide_columns(n: usize, columns: Columns) -> Vec<WideColumn> {
    let global = |kind| WideColumn { kind, robot: None };
    let mut out: Vec<WideColumn> = GLOBAL_COLUMNS.into_iter().map(global).collect();
    let per_robot = |out: &mut Vec<WideColumn>, kinds: &[ColumnKind]| {
        for i in 0..n {
            out.extend(kinds.iter().map(|&kind| WideColumn { kind, robot: Some(i) }));
        }
    };
    per_robot(&mut out, &ROBOT_COLUMNS);
    if columns.dynamic {
        out.push(global(V2_COLUMN));
        per_robot(&mut out, &DYNAMIC_ROBOT_COLUMNS);
    }
    if columns.commanded && !columns.safety {
        let mut kinds = COMMANDED_COLUMNS.to_vec();
        if columns.dynamic {
            kinds.extend(COMMANDED_TORQUE_COLUMNS);
        }
        per_robot(&mut out, &kinds);
    }
    if columns.safety {
        per_robot(&mut out, &NOMINAL_COLUMNS);
        out.extend(SAFETY_COLUMNS.into_iter().map(global));
    }
    out
}

/// Appends the values of one wide row to `out`, in the order of [`wide_columns`].
pub fn row_values(out: &mut Vec<f64>, s: &Sample, columns: Columns) {
    out.extend([s.t, s.s0, s.s0_dot, s.lyapunov]);
    for r in &s.robots {
        out.extend([r.x, r.y, r.theta, r.s, r.s_dot, r.xe, r.ye, r.thetae, r.v, r.omega]);
    }
    if columns.dynamic {
        out.push(s.lyapunov2.unwrap_or(f64::NAN));
        for d in &s.dynamic {
            out.extend([d.tau_r, d.tau_l]);
            out.extend(d.theta_hat);
        }
    }
    if columns.commanded && !columns.safety {
        for (i, r) in s.robots.iter().enumerate() {
            out.extend([r.v_cmd, r.omega_cmd]);
            if let Some(d) = s.dynamic.get(i).filter(|_| columns.dynamic) {
                out.extend([d.tau_r_cmd, d.tau_l_cmd]);
            }
        }
    }
    if columns.safety {
        // A filtered loop's v_cmd, omega_cmd hold the nominal command.
        for r in &s.robots {
            out.extend([r.v_cmd, r.omega_cmd]);
        }
        let f = s.safety.unwrap_or_default();
        out.extend([f64::from(f.active), f.h_min, f.d_min, f64::from(f.fallback)]);
    }
}

/// How rows of wide values are written as CSV.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Shape {
    /// One line per wide row.
    Wide,
    /// One line per robot and wide row.
    Long(LongShape),
}

/// The long layout: which wide values make up each robot's line.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LongShape {
    /// Indices of the global values (`t, s0, s0_dot, V`, and `V2`).
    pub global: Vec<usize>,
    /// Per robot: its name and the indices of its values, in column order.
    pub robots: Vec<(String, Vec<usize>)>,
}

impl Shape {
    /// The long shape of `names`' trajectory with `columns`.
    pub fn long(names: &[String], columns: Columns) -> Shape {
        let wide = wide_columns(names.len(), columns);
        let of = |robot: Option<usize>| -> Vec<usize> {
            wide.iter().enumerate().filter(|(_, c)| c.robot == robot).map(|(k, _)| k).collect()
        };
        let robots = names.iter().enumerate().map(|(i, n)| (n.clone(), of(Some(i)))).collect();
        Shape::Long(LongShape { global: of(None), robots })
    }
}

/// The header's column names: `NAME.x` (wide), or `…, robot, x, …` (long).
pub fn header_names(names: &[String], columns: Columns, long: bool) -> Vec<String> {
    let wide = wide_columns(names.len(), columns);
    if long {
        let mut out: Vec<String> =
            wide.iter().filter(|c| c.robot.is_none()).map(|c| c.kind.name.to_string()).collect();
        out.push("robot".into());
        out.extend(wide.iter().filter(|c| c.robot == Some(0)).map(|c| c.kind.name.to_string()));
        out
    } else {
        wide.iter()
            .map(|c| match c.robot {
                Some(i) => format!("{}.{}", names[i], c.kind.name),
                None => c.kind.name.to_string(),
            })
            .collect()
    }
}

/// The long layout's `robot` column.
pub const ROBOT_NAME_COLUMN: ColumnKind = kind("robot", "", "the robot's name, as in the file");

#[cfg(test)]
mod tests {
    use super::*;

    fn names(n: usize) -> Vec<String> {
        (1..=n).map(|i| format!("r{i}")).collect()
    }

    #[test]
    fn header_and_rows_have_one_value_per_column() {
        for (dynamic, commanded, safety) in [false, true]
            .into_iter()
            .flat_map(|a| [(a, false, false), (a, true, false), (a, true, true), (a, false, true)])
        {
            {
                let columns = Columns { dynamic, commanded, safety };
                let n = 3;
                let mut s = Sample { robots: vec![Default::default(); n], ..Sample::default() };
                if dynamic {
                    s.dynamic = vec![Default::default(); n];
                }
                let mut values = Vec::new();
                row_values(&mut values, &s, columns);
                assert_eq!(values.len(), header_names(&names(n), columns, false).len(), "{columns:?}");
                let Shape::Long(long) = Shape::long(&names(n), columns) else { unreachable!() };
                let line = long.global.len() + 1 + long.robots[0].1.len();
                assert_eq!(line, header_names(&names(n), columns, true).len(), "{columns:?}");
                // Every wide value is used by exactly one robot line or is global.
                let mut used: Vec<usize> = long.global.clone();
                for (_, idx) in &long.robots {
                    used.extend(idx);
                }
                used.sort_unstable();
                assert_eq!(used, (0..values.len()).collect::<Vec<_>>());
            }
        }
    }

    #[test]
    fn wide_header_puts_the_rates_after_their_parameters() {
        let h = header_names(&names(2), Columns::default(), false);
        assert_eq!(&h[..6], ["t", "s0", "s0_dot", "V", "r1.x", "r1.y"]);
        assert_eq!(&h[7..9], ["r1.s", "r1.s_dot"]);
        let h = header_names(&names(2), Columns { dynamic: true, commanded: true, safety: false }, true);
        assert_eq!(&h[..7], ["t", "s0", "s0_dot", "V", "V2", "robot", "x"]);
        assert_eq!(h.last().map(String::as_str), Some("tau_l_cmd"));
    }

    #[test]
    fn a_filtered_trajectory_has_nominal_and_safety_columns_and_no_commanded_ones() {
        let columns = Columns { dynamic: false, commanded: true, safety: true };
        let h = header_names(&names(2), columns, false);
        assert!(!h.iter().any(|c| c.ends_with("_cmd")), "{h:?}");
        assert_eq!(&h[h.len() - 8..h.len() - 4], ["r1.v_nom", "r1.omega_nom", "r2.v_nom", "r2.omega_nom"]);
        assert_eq!(&h[h.len() - 4..], ["safety.active", "safety.h_min", "safety.d_min", "safety.fallback"]);
        let long = header_names(&names(2), columns, true);
        assert_eq!(
            &long[..9],
            [
                "t",
                "s0",
                "s0_dot",
                "V",
                "safety.active",
                "safety.h_min",
                "safety.d_min",
                "safety.fallback",
                "robot"
            ]
        );
        assert_eq!(&long[long.len() - 2..], ["v_nom", "omega_nom"]);
    }
}
