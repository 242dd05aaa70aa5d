//! The `--meta PATH` document of `formation simulate`: which trajectory file it
//! describes (with its SHA-256), from which input (with its SHA-256), with which
//! settings and tool version, and the unit and meaning of every column.

use serde::Serialize;

use crate::layout::{self, ColumnKind, Columns};

/// One column of the trajectory as the file names it.
#[derive(Serialize)]
pub struct MetaColumn {
    /// The name in the header (CSV) or the key in a sample record (JSON).
    pub name: String,
    /// SI unit, `1` for a dimensionless number, `mixed` for a sum of terms of several units.
    pub unit: &'static str,
    /// What it is.
    pub description: &'static str,
    /// For JSON output: where the key lives (`sample`, `robots`, `dynamic`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub record: Option<&'static str>,
}

/// A file and its hash.
#[derive(Serialize)]
pub struct HashedFile {
    /// The path as given, or `-` for standard output.
    pub file: String,
    /// Lower-case hexadecimal SHA-256 (FIPS 180-4) of its bytes.
    pub sha256: String,
    /// Its size in bytes.
    pub bytes: u64,
}

/// The whole document.
#[derive(Serialize)]
pub struct Meta<'a> {
    /// Always `formation simulate`.
    pub tool: &'static str,
    /// The version of `formation` that wrote the trajectory.
    pub tool_version: &'static str,
    /// The `.formation` file simulated.
    pub input: HashedFile,
    /// The trajectory written.
    pub output: HashedFile,
    /// `csv` or `json`.
    pub format: &'static str,
    /// `wide` or `long` (CSV only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub layout: Option<&'static str>,
    /// The formation's name.
    pub formation: &'a str,
    /// The robots, in file order.
    pub robots: &'a [String],
    /// The integration settings used (command-line overrides applied).
    pub settings: &'a formation_core::SimulationSettings,
    /// Saturation and sampled-data control, if any.
    pub plant: &'a formation_core::plant::PlantOptions,
    /// For `--from REPORT --claim ID`: the report, the claim, and the start time.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub replay: Option<serde_json::Value>,
    /// Every column, in file order.
    pub columns: Vec<MetaColumn>,
}

fn column(name: String, kind: ColumnKind, record: Option<&'static str>) -> MetaColumn {
    MetaColumn { name, unit: kind.unit, description: kind.description, record }
}

/// The columns of a CSV trajectory, as its header names them.
pub fn csv_columns(names: &[String], columns: Columns, long: bool) -> Vec<MetaColumn> {
    let wide = layout::wide_columns(names.len(), columns);
    let header = layout::header_names(names, columns, long);
    let kinds: Vec<ColumnKind> = if long {
        let mut k: Vec<ColumnKind> = wide.iter().filter(|c| c.robot.is_none()).map(|c| c.kind).collect();
        k.push(layout::ROBOT_NAME_COLUMN);
        k.extend(wide.iter().filter(|c| c.robot == Some(0)).map(|c| c.kind));
        k
    } else {
        wide.iter().map(|c| c.kind).collect()
    };
    header.into_iter().zip(kinds).map(|(n, k)| column(n, k, None)).collect()
}

/// The keys of a JSON trajectory's samples: those of the sample, of its `robots`
/// records and (dynamic files) of its `dynamic` records.
pub fn json_columns(columns: Columns) -> Vec<MetaColumn> {
    let mut out: Vec<MetaColumn> =
        layout::GLOBAL_COLUMNS.iter().map(|&k| column(k.name.into(), k, Some("sample"))).collect();
    if columns.dynamic {
        out.push(column(layout::V2_COLUMN.name.into(), layout::V2_COLUMN, Some("sample")));
    }
    out.push(column("robot".into(), layout::ROBOT_NAME_COLUMN, Some("robots")));
    let robot = layout::ROBOT_COLUMNS.iter().chain(&layout::COMMANDED_COLUMNS);
    out.extend(robot.map(|&k| column(k.name.into(), k, Some("robots"))));
    if columns.dynamic {
        out.push(column("robot".into(), layout::ROBOT_NAME_COLUMN, Some("dynamic")));
        let dynamic = layout::DYNAMIC_ROBOT_COLUMNS.iter().chain(&layout::COMMANDED_TORQUE_COLUMNS);
        out.extend(dynamic.map(|&k| column(k.name.into(), k, Some("dynamic"))));
    }
    if columns.safety {
        // The same quantities as the CSV's `safety.*` columns, under `safety`; a
        // filtered run's `v_cmd`, `omega_cmd` are the nominal command.
        for k in layout::SAFETY_COLUMNS {
            let name = k.name.trim_start_matches("safety.");
            out.push(column(name.into(), k, Some("safety")));
        }
    }
    out
}
