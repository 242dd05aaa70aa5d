//! The filter of one evaluation (docs/theory.md section 11): minimise
//! `Σᵢ (vᵢ − vᵢ⁰)² + w_ω (ωᵢ − ωᵢ⁰)²` subject to every barrier's condition
//! ([`super::barrier`]) and the actuator limits `|vᵢ| ≤ v_max`, `|ωᵢ| ≤ ω_max`.
//!
//! - When the nominal command satisfies every condition and limit, it passes **bit
//!   for bit** and no QP is formed.
//! - Otherwise the conditions the nominal command violates enter; the QP separates
//!   into the connected components of the graph of entered barriers, each solved
//!   exactly by [`crate::qp`], warm-started with the previous active rows. Every
//!   other considered barrier is then checked at the solution, and the violated
//!   ones enter and their components are solved again (the lazy scheme: exact on
//!   termination, since a solution of a relaxation that is feasible for the whole
//!   QP solves it).
//! - The applied input (clipped to the limits) is re-checked against the exact
//!   conditions `ḣ(u) ≥ −g h`; where a solve failed, was infeasible or the re-check
//!   fails, the component stops (u = 0, feasible on the safe set, fact 1), and if
//!   that is not enough every robot stops. Both are counted.
//! - Pairs farther apart than the sensing distance are not considered: with limits
//!   the proved D* of fact 5 (the QP is unchanged), a user's `sensing` (a local
//!   filter), or none (every pair). Neighbours come from a uniform grid of that cell.

use std::collections::{HashMap, HashSet};

use super::barrier::{
    sensing_distance, speed_bound, BarrierCondition, BarrierKind, ConditionContext, LookAhead, Timing,
};
use super::{FilterStats, SafetySample, SafetySpec, TOLERANCE};
use crate::formation::{ActuatorLimits, Pose};
use crate::qp::{QpProblem, QpSolver, QpStatus};

/// Why a filter cannot be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SafetyError {
    /// The sampled filter's condition (fact 3) needs both limits of every robot.
    #[error("robot `{robot}`: the sampled safety filter needs v_max and omega_max (its condition bounds the look-ahead point's speed by sqrt(v_max² + λ² omega_max²))")]
    SampledNeedsLimits {
        /// The robot without them.
        robot: String,
    },
    /// One limit per robot.
    #[error("the safety filter has limits for {given} robots, the formation has {robots}")]
    LimitCount {
        /// Limits given.
        given: usize,
        /// Robots.
        robots: usize,
    },
}

/// Identifies a QP row across evaluations, for the warm start.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum RowKey {
    /// Robot i's limit: 0 v ≤ v_max, 1 −v ≤ v_max, 2 ω ≤ ω_max, 3 −ω ≤ ω_max.
    Limit(usize, u8),
    /// A barrier with a sign pattern of its |ω| terms.
    Barrier(BarrierKind, u8),
}

/// The exact safety filter with its scratch space and statistics.
#[derive(Debug)]
pub struct SafetyFilter {
    spec: SafetySpec,
    timing: Timing,
    limits: Vec<ActuatorLimits>,
    speed_bounds: Vec<f64>,
    /// Pairs whose look-ahead points are farther apart are not considered.
    sensing: f64,
    /// Whether `sensing` is at least the proved D* (or infinite).
    exact: bool,
    qp: QpSolver,
    warm: HashSet<RowKey>,
    stats: FilterStats,
    points: Vec<LookAhead>,
    conditions: Vec<BarrierCondition>,
    entered: Vec<bool>,
    over_limit: Vec<bool>,
    parent: Vec<usize>,
}

/// One robot's input `[v, ω]`.
pub type Input = [f64; 2];

impl SafetyFilter {
    /// A filter for robots with these limits (robot order, `names` for messages).
    pub fn new(
        spec: &SafetySpec,
        timing: Timing,
        limits: &[ActuatorLimits],
        names: &[&str],
    ) -> Result<Self, SafetyError> {
        if limits.len() != names.len() {
            return Err(SafetyError::LimitCount { given: limits.len(), robots: names.len() });
        }
        let lambda = spec.lookahead;
        let both = |l: &ActuatorLimits| l.v_max.zip(l.omega_max);
        if let Timing::Sampled { .. } = timing {
            if let Some(k) = limits.iter().position(|l| both(l).is_none()) {
                return Err(SafetyError::SampledNeedsLimits { robot: names[k].to_string() });
            }
        }
        let speed_bounds: Vec<f64> = limits
            .iter()
            .map(|l| both(l).map_or(f64::INFINITY, |(v, w)| speed_bound(v, w, lambda)))
            .collect();
        let s_bar = speed_bounds.iter().copied().fold(0.0, f64::max);
        let w_max = limits.iter().map(|l| l.omega_max.unwrap_or(f64::INFINITY)).fold(0.0, f64::max);
        let proved = if s_bar.is_finite() && w_max.is_finite() {
            sensing_distance(spec, timing, s_bar, w_max)
        } else {
            f64::INFINITY
        };
        let (sensing, exact) = match spec.sensing {
            Some(d) if d < proved => (d, false),
            _ => (proved, true),
        };
        let n = limits.len();
        Ok(SafetyFilter {
            spec: spec.clone(),
            timing,
            limits: limits.to_vec(),
            speed_bounds,
            sensing,
            exact,
            qp: QpSolver::new(),
            warm: HashSet::new(),
            stats: FilterStats::default(),
            points: Vec::with_capacity(n),
            conditions: Vec::new(),
            entered: Vec::new(),
            over_limit: vec![false; n],
            parent: (0..n).collect(),
        })
    }

    /// The distance between look-ahead points beyond which pairs are not considered.
    pub fn sensing(&self) -> f64 {
        self.sensing
    }

    /// Whether this filter is the exact one (every pair that can constrain the QP
    /// is considered), not a local-sensing filter.
    pub fn is_exact(&self) -> bool {
        self.exact
    }

    /// What the filter did so far.
    pub fn stats(&self) -> &FilterStats {
        &self.stats
    }

    /// The settings.
    pub fn spec(&self) -> &SafetySpec {
        &self.spec
    }

    /// Filters `nominal` (per robot `[v⁰, ω⁰]`) at `poses` into `out`; returns the
    /// sample's safety columns.
    pub fn apply(&mut self, poses: &[Pose], nominal: &[Input], out: &mut [Input]) -> SafetySample {
        self.stats.evaluations += 1;
        out.copy_from_slice(nominal);
        let d_min = self.consider(poses);
        let h_min = self.conditions.iter().map(|c| c.h).fold(f64::INFINITY, f64::min);
        let mut sample = SafetySample { h_min, d_min, ..SafetySample::default() };
        let mut any = false;
        for (i, u) in nominal.iter().enumerate() {
            self.over_limit[i] = !self.within_limits(i, *u);
            any |= self.over_limit[i];
        }
        self.entered.clear();
        for c in &self.conditions {
            let violated = super::below(c.slack(nominal), 0.0);
            self.entered.push(violated);
            any |= violated;
        }
        if !any {
            self.warm.clear();
            return sample;
        }
        self.stats.active += 1;
        sample.active = 1;
        let mut failed = self.solve_lazily(out);
        if !failed && !self.recheck(out) {
            failed = true;
        }
        if failed {
            let floor = TOLERANCE / self.timing.effective_gain(self.spec.gain);
            if self.conditions.iter().any(|c| super::below(c.h, floor)) {
                self.stats.outside_safe_set += 1;
            } else {
                self.stats.fallbacks += 1;
            }
            sample.fallback = 1;
            self.fall_back(out);
        }
        sample.change =
            nominal.iter().zip(out.iter()).map(|(a, b)| (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sum();
        sample
    }

    /// Whether every barrier considered at `poses` has h ≥ 0.
    pub fn in_safe_set(&mut self, poses: &[Pose]) -> bool {
        self.consider(poses);
        self.conditions.iter().all(|c| c.h >= 0.0)
    }

    /// Fills `points` and `conditions` with the barriers within the sensing distance;
    /// returns the smallest centre distance over the pairs considered.
    fn consider(&mut self, poses: &[Pose]) -> f64 {
        let lambda = self.spec.lookahead;
        self.points.clear();
        self.points.extend(poses.iter().map(|p| LookAhead::of(*p, lambda)));
        self.conditions.clear();
        let ctx =
            ConditionContext { spec: &self.spec, timing: self.timing, speed_bounds: &self.speed_bounds };
        let mut d_min = f64::INFINITY;
        let sensing = self.sensing;
        let points = &self.points;
        let conditions = &mut self.conditions;
        let mut visit = |i: usize, j: usize| {
            let (i, j) = (i.min(j), i.max(j));
            if (points[i].point - points[j].point).norm() < sensing {
                let dc = ((poses[i].x - poses[j].x).powi(2) + (poses[i].y - poses[j].y).powi(2)).sqrt();
                d_min = d_min.min(dc);
                conditions.push(ctx.pair(i, j, &points[i], &points[j]));
            }
        };
        neighbours(points, sensing, &mut visit);
        for (i, point) in points.iter().enumerate() {
            for o in 0..self.spec.obstacles.len() {
                conditions.push(ctx.obstacle(i, o, point));
            }
        }
        d_min
    }

    fn within_limits(&self, i: usize, u: Input) -> bool {
        let l = self.limits[i];
        l.v_max.is_none_or(|m| u[0].abs() <= m) && l.omega_max.is_none_or(|m| u[1].abs() <= m)
    }

    fn find(&mut self, mut i: usize) -> usize {
        while self.parent[i] != i {
            self.parent[i] = self.parent[self.parent[i]];
            i = self.parent[i];
        }
        i
    }

    /// Solves the components of the entered barriers, adding the barriers their
    /// solutions violate until none is; returns whether a solve failed.
    fn solve_lazily(&mut self, out: &mut [Input]) -> bool {
        let n = out.len();
        let nominal: Vec<Input> = out.to_vec();
        loop {
            for i in 0..n {
                self.parent[i] = i;
            }
            for k in 0..self.conditions.len() {
                if self.entered[k] && self.conditions[k].count == 2 {
                    let [i, j] = self.conditions[k].robots;
                    let (a, b) = (self.find(i), self.find(j));
                    if a != b {
                        self.parent[a] = b;
                    }
                }
            }
            // Robots in the QP: over a limit or in an entered barrier.
            let mut members: HashMap<usize, Vec<usize>> = HashMap::new();
            let mut involved = self.over_limit.clone();
            for (k, c) in self.conditions.iter().enumerate() {
                if self.entered[k] {
                    for &i in c.robots() {
                        involved[i] = true;
                    }
                }
            }
            for (i, &inv) in involved.iter().enumerate() {
                if inv {
                    let root = self.find(i);
                    members.entry(root).or_default().push(i);
                }
            }
            let mut by_root: HashMap<usize, Vec<usize>> = HashMap::new();
            for k in 0..self.conditions.len() {
                if self.entered[k] {
                    let root = self.find(self.conditions[k].robots[0]);
                    by_root.entry(root).or_default().push(k);
                }
            }
            let mut roots: Vec<usize> = members.keys().copied().collect();
            roots.sort_unstable();
            let mut warm_next = HashSet::new();
            for root in roots {
                let robots = &members[&root];
                let barriers = by_root.get(&root).map(Vec::as_slice).unwrap_or(&[]);
                self.stats.largest_component = self.stats.largest_component.max(robots.len());
                match self.solve_component(robots, barriers, &nominal, &mut warm_next) {
                    Some(x) => {
                        for (k, &i) in robots.iter().enumerate() {
                            out[i] = self.clipped(i, [x[2 * k], x[2 * k + 1]]);
                        }
                    }
                    None => return true,
                }
            }
            self.warm = warm_next;
            let mut added = false;
            for k in 0..self.conditions.len() {
                if !self.entered[k] && self.conditions[k].slack(out) < -0.5 * TOLERANCE {
                    self.entered[k] = true;
                    added = true;
                }
            }
            if !added {
                return false;
            }
            self.stats.lazy_additions += 1;
        }
    }

    fn clipped(&self, i: usize, u: Input) -> Input {
        let l = self.limits[i];
        let clip = |x: f64, m: Option<f64>| m.map_or(x, |m| x.clamp(-m, m));
        [clip(u[0], l.v_max), clip(u[1], l.omega_max)]
    }

    /// The QP of one component; `None` if it failed or is infeasible.
    fn solve_component(
        &mut self,
        robots: &[usize],
        barriers: &[usize],
        nominal: &[Input],
        warm_next: &mut HashSet<RowKey>,
    ) -> Option<Vec<f64>> {
        if barriers.is_empty() {
            // Limits alone: with a diagonal cost the QP's solution is the clip.
            return Some(robots.iter().flat_map(|&i| self.clipped(i, nominal[i])).collect());
        }
        let m = robots.len();
        let nv = 2 * m;
        let local: HashMap<usize, usize> = robots.iter().enumerate().map(|(k, &i)| (i, k)).collect();
        let mut weights = Vec::with_capacity(nv);
        let mut target = Vec::with_capacity(nv);
        for &i in robots {
            weights.extend_from_slice(&[1.0, self.spec.omega_weight]);
            target.extend_from_slice(&nominal[i]);
        }
        let mut rows = Vec::new();
        let mut rhs = Vec::new();
        let mut keys = Vec::new();
        // A x ≥ b, one row at a time.
        let mut push = |coeffs: &[(usize, f64)], b: f64, key: RowKey, rows: &mut Vec<f64>| {
            let start = rows.len();
            rows.resize(start + nv, 0.0);
            for &(col, v) in coeffs {
                rows[start + col] += v;
            }
            rhs.push(b);
            keys.push(key);
        };
        for (k, &i) in robots.iter().enumerate() {
            let l = self.limits[i];
            if let Some(vm) = l.v_max {
                push(&[(2 * k, -1.0)], -vm, RowKey::Limit(i, 0), &mut rows);
                push(&[(2 * k, 1.0)], -vm, RowKey::Limit(i, 1), &mut rows);
            }
            if let Some(wm) = l.omega_max {
                push(&[(2 * k + 1, -1.0)], -wm, RowKey::Limit(i, 2), &mut rows);
                push(&[(2 * k + 1, 1.0)], -wm, RowKey::Limit(i, 3), &mut rows);
            }
        }
        for &b in barriers {
            let c = self.conditions[b];
            let signed = c.c[..c.count].iter().any(|&x| x != 0.0);
            let patterns = if signed { 1u8 << c.count } else { 1 };
            for pattern in 0..patterns {
                let mut coeffs = [(0usize, 0.0f64); 4];
                for r in 0..c.count {
                    let col = 2 * local[&c.robots[r]];
                    let sigma = if pattern >> r & 1 == 1 { -1.0 } else { 1.0 };
                    coeffs[2 * r] = (col, c.a[r][0]);
                    coeffs[2 * r + 1] = (col + 1, c.a[r][1] - sigma * c.c[r]);
                }
                push(&coeffs[..2 * c.count], c.rhs, RowKey::Barrier(c.kind, pattern), &mut rows);
            }
        }
        let warm: Vec<usize> =
            keys.iter().enumerate().filter(|(_, k)| self.warm.contains(k)).map(|(r, _)| r).collect();
        let problem = QpProblem::new(weights, target, rows, rhs).ok()?;
        let solution = self.qp.solve(&problem, &warm);
        self.stats.solves += 1;
        if solution.rank_deficient {
            self.stats.rank_deficient += 1;
        }
        if solution.status != QpStatus::Solved {
            return None;
        }
        warm_next.extend(solution.active.iter().map(|&r| keys[r]));
        Some(solution.x)
    }

    /// The exact conditions `ḣ(u) ≥ −g h` (slack ≥ −ε) and the limits at `u`.
    fn recheck(&self, u: &[Input]) -> bool {
        (0..u.len()).all(|i| self.within_limits(i, u[i]))
            && self.conditions.iter().all(|c| c.slack(u) >= -TOLERANCE)
    }

    /// u = 0 for the robots of every violated condition's component, then for all.
    fn fall_back(&mut self, out: &mut [Input]) {
        let violated: Vec<usize> = self
            .conditions
            .iter()
            .filter(|c| super::below(c.slack(out), -TOLERANCE))
            .flat_map(|c| c.robots().to_vec())
            .collect();
        let roots: HashSet<usize> = violated.into_iter().map(|i| self.find(i)).collect();
        for (i, u) in out.iter_mut().enumerate() {
            let root = self.find(i);
            if roots.contains(&root) || !self.within_limits(i, *u) {
                *u = [0.0, 0.0];
            }
        }
        if !self.recheck(out) {
            out.iter_mut().for_each(|u| *u = [0.0, 0.0]);
        }
        self.warm.clear();
    }
}

/// Calls `visit(i, j)` for every pair of points that may lie within `cell` of each
/// other (every pair when `cell` is infinite): a uniform grid, O(N) for bounded
/// density.
fn neighbours(points: &[LookAhead], cell: f64, visit: &mut impl FnMut(usize, usize)) {
    let n = points.len();
    if !cell.is_finite() || n < 32 {
        for i in 0..n {
            for j in i + 1..n {
                visit(i, j);
            }
        }
        return;
    }
    let key = |p: &LookAhead| ((p.point.x / cell).floor() as i64, (p.point.y / cell).floor() as i64);
    let mut grid: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    for (i, p) in points.iter().enumerate() {
        grid.entry(key(p)).or_default().push(i);
    }
    for (i, p) in points.iter().enumerate() {
        let (cx, cy) = key(p);
        for dx in -1..=1 {
            for dy in -1..=1 {
                if let Some(list) = grid.get(&(cx + dx, cy + dy)) {
                    for &j in list {
                        if j > i {
                            visit(i, j);
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
impl SafetyFilter {
    /// The naive sampled filter: the continuous condition held over a period, with
    /// no margin for the arcs (to show that the margin matters).
    pub(super) fn without_sampled_margin(mut self) -> Self {
        self.speed_bounds.iter_mut().for_each(|s| *s = 0.0);
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The re-check is on the applied input and is the exact condition: an input that
    /// breaks a barrier's condition (or a limit) fails it, u = 0 on the safe set passes.
    #[test]
    fn the_recheck_refuses_an_input_that_breaks_a_barrier() {
        let spec = SafetySpec::new(0.5);
        let limits = [ActuatorLimits { v_max: Some(1.0), omega_max: Some(2.0), tau_max: None }; 2];
        let mut f = SafetyFilter::new(&spec, Timing::Continuous, &limits, &["a", "b"]).unwrap();
        // Head-on, 1 m apart: look-ahead points 0.75 m + 1e-3 apart, just in S.
        let poses =
            [Pose { x: 0.0, y: 0.0, theta: 0.0 }, Pose { x: 1.001, y: 0.0, theta: std::f64::consts::PI }];
        f.consider(&poses);
        assert!(f.recheck(&[[0.0; 2]; 2]));
        assert!(!f.recheck(&[[1.0, 0.0], [1.0, 0.0]]), "driving into each other must fail");
        assert!(!f.recheck(&[[0.0, 3.0], [0.0, 0.0]]), "a limit must fail");
        // The filter's own answer passes it, and differs from the nominal command.
        let mut u = [[0.0; 2]; 2];
        let s = f.apply(&poses, &[[1.0, 0.0], [1.0, 0.0]], &mut u);
        assert_eq!((s.active, s.fallback), (1, 0));
        assert!(f.recheck(&u) && u[0][0] < 1.0);
    }
}
