//! A finished run as columns, in the program's CSV layouts (`formation_cli::layout`):
//! the same column names, in the same order, with the same values as the CSV, before
//! they are turned into decimals.

use formation_cli::layout::{header_names, row_values, wide_columns, Columns, Shape, ROBOT_NAME_COLUMN};
use formation_core::simulate::Sample;

/// The samples of a run as wide rows (every row `width` values long).
pub struct Rows {
    columns: Columns,
    values: Vec<f64>,
    width: usize,
    samples: usize,
}

/// One column: floats, or the long layout's robot names.
pub enum Column {
    /// Values, one per row.
    Float(Vec<f64>),
    /// The `robot` column.
    Names(Vec<String>),
}

/// A trajectory as named columns with their units.
pub struct Table {
    /// Column names, as in the CSV header.
    pub names: Vec<String>,
    /// SI units (`1`: dimensionless; empty for `robot`).
    pub units: Vec<&'static str>,
    /// The columns.
    pub columns: Vec<Column>,
}

impl Rows {
    /// No rows yet.
    pub fn new(columns: Columns) -> Self {
        Rows { columns, values: Vec::new(), width: 0, samples: 0 }
    }

    /// Appends one sample's row.
    pub fn push(&mut self, s: &Sample) {
        let before = self.values.len();
        row_values(&mut self.values, s, self.columns);
        self.width = self.values.len() - before;
        self.samples += 1;
    }

    /// The wide layout: one row per sample, `NAME.x` per robot.
    pub fn wide(&self, names: &[String]) -> Table {
        let kinds = wide_columns(names.len(), self.columns);
        let header = header_names(names, self.columns, false);
        let columns = (0..header.len())
            .map(|k| Column::Float((0..self.samples).map(|r| self.values[r * self.width + k]).collect()))
            .collect();
        Table { names: header, units: kinds.iter().map(|c| c.kind.unit).collect(), columns }
    }

    /// The long layout: one row per sample and robot, with a `robot` column.
    pub fn long(&self, names: &[String]) -> Table {
        let Shape::Long(shape) = Shape::long(names, self.columns) else {
            unreachable!("Shape::long is long")
        };
        let kinds = wide_columns(names.len(), self.columns);
        let header = header_names(names, self.columns, true);
        let rows = self.samples * names.len();
        let row = |r: usize| &self.values[r * self.width..(r + 1) * self.width];
        let mut columns = Vec::with_capacity(header.len());
        let mut units = Vec::with_capacity(header.len());
        for &k in &shape.global {
            let mut c = Vec::with_capacity(rows);
            for r in 0..self.samples {
                c.extend(std::iter::repeat_n(row(r)[k], names.len()));
            }
            columns.push(Column::Float(c));
            units.push(kinds[k].kind.unit);
        }
        let mut robot = Vec::with_capacity(rows);
        for _ in 0..self.samples {
            robot.extend(names.iter().cloned());
        }
        columns.push(Column::Names(robot));
        units.push(ROBOT_NAME_COLUMN.unit);
        let per_robot = shape.robots.first().map_or(0, |(_, idx)| idx.len());
        for j in 0..per_robot {
            let mut c = Vec::with_capacity(rows);
            for r in 0..self.samples {
                c.extend(shape.robots.iter().map(|(_, idx)| row(r)[idx[j]]));
            }
            columns.push(Column::Float(c));
            units.push(shape.robots.first().map_or("", |(_, idx)| kinds[idx[j]].kind.unit));
        }
        Table { names: header, units, columns }
    }
}
