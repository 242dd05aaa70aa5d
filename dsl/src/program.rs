//! The compiled program of one file: the shared expression graph with the
//! instruction lists ([`Code`]) of every robot path and of ω₀, and the
//! [`CompiledPath`] and [`CompiledScalar`] that evaluate them as core's paths and
//! scalar functions (the f64 hot path by jets for body-frame offsets).

use std::collections::HashMap;
use std::sync::{Arc, OnceLock};

// The instruction lists' former home: `formation_dsl::program::Code` keeps working.
pub use crate::code::{Code, Outputs};
use crate::family::{PathFamily, MAX_MEMBERS};
use crate::graph::{Const, Graph, Node, NodeId, Var};
use crate::scalar::Scalar;

/// A centre `(x₀, y₀)` and offset `(lx, ly)` of a body-frame path, as graph nodes.
pub type BodyFrame = ((NodeId, NodeId), (NodeId, NodeId));

/// A robot path to compile: its derivatives `x[k]`, `y[k]` (one group per order)
/// and, for a body-frame offset `ξ₀ + R(θ₀) l`, the centre and offset it came from.
#[derive(Clone, Debug)]
pub struct PathNodes {
    /// `x⁽ᵏ⁾`, `k = 0 ..`.
    pub x: Vec<NodeId>,
    /// `y⁽ᵏ⁾`, as many as `x`.
    pub y: Vec<NodeId>,
    /// `Some((ξ₀, l))` for `centre + body(lx, ly)`: `(x₀, y₀)` and `(lx, ly)`.
    pub body: Option<BodyFrame>,
}

/// How the f64 hot path evaluates a robot path.
#[derive(Clone, Copy, Debug)]
enum Hot {
    /// The shared code plus the peeled order-0 offset (`-0.0`, the additive
    /// identity of f64, where there is none).
    Direct { code: usize, offset: [f64; 2] },
    /// `ξ₀ + R(θ₀) l` by Taylor jets on the centre's derivatives
    /// ([`formation_core::path::body_offset_into`]): far fewer operations than the
    /// symbolic derivatives of the quotient. `centre` has one order more than the path.
    Body { centre: usize, offset: BodyOffset },
}

/// The offset `l` of a body-frame path on the hot path.
#[derive(Clone, Copy, Debug)]
enum BodyOffset {
    Const([f64; 2]),
    Code(usize),
}

/// One robot's path in a [`Program`].
#[derive(Clone, Debug)]
struct RobotPath {
    /// `codes[code]`: the path without `offset`, one group `[x⁽ᵏ⁾, y⁽ᵏ⁾]` per order.
    code: usize,
    /// Constants added to x and y at order 0. They are peeled off so that robots
    /// whose paths differ only by a constant world-frame offset share one code.
    offset: [Option<Const>; 2],
    hot: Hot,
}

/// The shared expression graph of one file with the instruction lists of every
/// robot path and of ω₀. Identical path codes are compiled once and shared.
#[derive(Clone, Debug)]
pub struct Program {
    graph: Graph,
    codes: Vec<Arc<PathCode>>,
    paths: Vec<RobotPath>,
    omega0: Code,
    /// The robots' path families for interval evaluation, built when first asked for
    /// (only the rigorous claims evaluate over intervals).
    families: OnceLock<Families>,
}

/// The robots grouped into [`PathFamily`]s.
#[derive(Clone, Debug, Default)]
struct Families {
    list: Vec<Arc<PathFamily>>,
    /// Per robot, its family and its index there.
    of_robot: Vec<Option<(usize, usize)>>,
}

/// `(base, c)` if `id` is `c + base` or `base − c` (as `base + (−c)`) for a constant c.
fn peel(graph: &Graph, id: NodeId) -> (NodeId, Option<Const>) {
    match *graph.node(id) {
        Node::Add(a, b) => match graph.as_const(a) {
            Some(c) => (b, Some(c)),
            None => (id, None),
        },
        Node::Sub(a, b) => match graph.as_const(b) {
            Some(c) => (a, Some(Const { value: -c.value, lo: -c.hi, hi: -c.lo })),
            None => (id, None),
        },
        _ => (id, None),
    }
}

/// Codes by their groups, so that identical ones are compiled once.
struct Codes<'g> {
    graph: &'g Graph,
    codes: Vec<Arc<PathCode>>,
    index: HashMap<Vec<Vec<NodeId>>, usize>,
}

impl Codes<'_> {
    fn get(&mut self, groups: Vec<Vec<NodeId>>) -> usize {
        if let Some(&i) = self.index.get(&groups) {
            return i;
        }
        self.codes.push(Arc::new(PathCode(Code::new(self.graph, Var::S, &groups))));
        self.index.insert(groups, self.codes.len() - 1);
        self.codes.len() - 1
    }
}

impl Program {
    /// Assembles a program: compiles each robot path (one group per derivative
    /// order, outputs `[x⁽ᵏ⁾, y⁽ᵏ⁾]`), sharing identical codes; `omega0` has one
    /// group per order with one output.
    pub fn new(mut graph: Graph, paths: &[PathNodes], omega0: Code) -> Program {
        // The centres and offsets of body-frame paths need their own derivatives
        // (the centre one order more); if the graph has no room, those robots run
        // their symbolic code.
        let body_parts: Vec<Option<[Vec<NodeId>; 4]>> = paths
            .iter()
            .map(|p| {
                let ((x0, y0), (lx, ly)) = p.body?;
                let n = p.x.len();
                let mut chain = |root: NodeId, len: usize| {
                    let mut d = vec![root];
                    for k in 1..len {
                        let next = graph.derivative(d[k - 1], Var::S);
                        d.push(next);
                    }
                    d
                };
                let parts = [chain(x0, n + 1), chain(y0, n + 1), chain(lx, n), chain(ly, n)];
                (!graph.overflowed()).then_some(parts)
            })
            .collect();
        let mut codes = Codes { graph: &graph, codes: Vec::new(), index: HashMap::new() };
        let pairs = |x: &[NodeId], y: &[NodeId]| -> Vec<Vec<NodeId>> {
            x.iter().zip(y).map(|(&a, &b)| vec![a, b]).collect()
        };
        let mut robots = Vec::with_capacity(paths.len());
        for (p, parts) in paths.iter().zip(&body_parts) {
            let (bx, ox) = peel(codes.graph, p.x[0]);
            let (by, oy) = peel(codes.graph, p.y[0]);
            let mut groups = pairs(&p.x, &p.y);
            groups[0] = vec![bx, by];
            let code = codes.get(groups);
            let offset = [ox, oy];
            let hot = match parts {
                Some([cx, cy, lx, ly]) => {
                    let centre = codes.get(pairs(cx, cy));
                    let constant = |d: &[NodeId]| {
                        d[1..]
                            .iter()
                            .all(|&n| codes.graph.as_const(n).is_some_and(|c| c.value == 0.0))
                            .then(|| codes.graph.as_const(d[0]).map(|c| c.value))
                            .flatten()
                    };
                    let offset = match (constant(lx), constant(ly)) {
                        (Some(a), Some(b)) => BodyOffset::Const([a, b]),
                        _ => BodyOffset::Code(codes.get(pairs(lx, ly))),
                    };
                    Hot::Body { centre, offset }
                }
                None => Hot::Direct { code, offset: offset.map(|o| o.map_or(-0.0, |c| c.value)) },
            };
            robots.push(RobotPath { code, offset, hot });
        }
        let codes = codes.codes;
        Program { graph, codes, paths: robots, omega0, families: OnceLock::new() }
    }

    /// Robot `robot`'s path family and its index there, if it has one: robots in
    /// file order, at most eight to a family, grouped where their joint
    /// code is at most three quarters of their own codes together (they share a
    /// centre path, or are one path with world offsets).
    pub fn family(&self, robot: usize) -> Option<(Arc<PathFamily>, usize)> {
        let families = self.families.get_or_init(|| {
            let mut f = Families { list: Vec::new(), of_robot: vec![None; self.paths.len()] };
            for (chunk, robots) in self.paths.chunks(MAX_MEMBERS).enumerate() {
                if robots.len() < 2 {
                    continue;
                }
                let first = chunk * MAX_MEMBERS;
                let total: usize = robots.iter().map(|r| self.codes[r.code].0.len()).sum();
                let Some(family) = self
                    .family_of(&(first..first + robots.len()).collect::<Vec<_>>())
                    .filter(|j| 4 * j.len() <= 3 * total)
                else {
                    continue;
                };
                for k in 0..robots.len() {
                    f.of_robot[first + k] = Some((f.list.len(), k));
                }
                f.list.push(Arc::new(family));
            }
            f
        });
        let (i, k) = families.of_robot.get(robot).copied().flatten()?;
        Some((Arc::clone(&families.list[i]), k))
    }

    /// The family of the given robots' paths, member k being `robots[k]`, whatever
    /// their joint code's size ([`Program::family`] chooses the families verify
    /// uses). `None` if a robot is out of range or their codes differ in orders.
    pub fn family_of(&self, robots: &[usize]) -> Option<PathFamily> {
        let own: Vec<(&Code, [Option<Const>; 2])> = robots
            .iter()
            .map(|&r| self.paths.get(r).map(|p| (&self.codes[p.code].0, p.offset)))
            .collect::<Option<_>>()?;
        PathFamily::new(&self.graph, &own)
    }

    /// The expression graph (for printing and for compiling further nodes).
    pub fn graph(&self) -> &Graph {
        &self.graph
    }

    /// The instruction list of robot `robot`'s path, less the constants that
    /// [`Program::path_offset`] adds at order 0 (so robots whose paths differ only
    /// by those share it).
    pub fn path_code(&self, robot: usize) -> &Code {
        &self.codes[self.paths[robot].code].0
    }

    /// The constants added to `x` and `y` at order 0 of robot `robot`'s path, if any.
    pub fn path_offset(&self, robot: usize) -> [Option<Const>; 2] {
        self.paths[robot].offset
    }

    /// Number of distinct compiled path codes (robots share identical ones).
    pub fn code_count(&self) -> usize {
        self.codes.len()
    }

    /// The instruction list of ω₀.
    pub fn omega0_code(&self) -> &Code {
        &self.omega0
    }

    /// Number of robot paths.
    pub fn robot_count(&self) -> usize {
        self.paths.len()
    }

    /// Compiles extra nodes of the graph (e.g. `x'² + y'²`) into a reusable code.
    pub fn code_for(&self, input: Var, groups: &[Vec<NodeId>]) -> Code {
        Code::new(&self.graph, input, groups)
    }

    /// `[x⁽ᵏ⁾(s), y⁽ᵏ⁾(s)]` for `k = 0 ..= order` of robot `robot`, over any
    /// [`Scalar`] (allocates). This runs the symbolic derivatives, for every kind
    /// of path; over intervals it is the rigorous enclosure.
    pub fn eval_path<S: Scalar>(&self, robot: usize, s: S, order: usize) -> Vec<[S; 2]> {
        let p = &self.paths[robot];
        let mut out: Vec<[S; 2]> =
            self.codes[p.code].0.eval(s, order).into_iter().map(|g| [g[0], g[1]]).collect();
        // The same operation, operand order aside, as the `c + base` node peeled off.
        for (v, c) in out[0].iter_mut().zip(&p.offset) {
            if let Some(c) = c {
                *v = S::from_const(c) + *v;
            }
        }
        out
    }

    /// `ω₀⁽ᵏ⁾(t)` for `k = 0 ..= order` (order ≤ 2), over any [`Scalar`].
    pub fn eval_omega0<S: Scalar>(&self, t: S, order: usize) -> Vec<S> {
        self.omega0.eval(t, order).into_iter().map(|g| g[0]).collect()
    }
}

/// A robot's compiled path ξᵢ(s): a [`formation_core::Path`] evaluated from the
/// shared [`Program`].
#[derive(Clone)]
pub struct CompiledPath {
    program: Arc<Program>,
    robot: usize,
    hot: HotPath,
    max_order: usize,
}

/// [`Hot`] with the codes themselves: one pointer less to chase per evaluation.
#[derive(Clone, Debug)]
enum HotPath {
    Direct { code: Arc<PathCode>, offset: [f64; 2] },
    Body { centre: Arc<PathCode>, offset: Result<Arc<PathCode>, [f64; 2]> },
}

impl CompiledPath {
    /// Robot `robot`'s path in `program`.
    pub fn new(program: Arc<Program>, robot: usize) -> CompiledPath {
        assert!(robot < program.paths.len(), "no robot {robot}");
        let p = &program.paths[robot];
        let code = |i: usize| program.codes[i].clone();
        let hot = match p.hot {
            Hot::Direct { code: c, offset } => HotPath::Direct { code: code(c), offset },
            Hot::Body { centre, offset } => HotPath::Body {
                centre: code(centre),
                offset: match offset {
                    BodyOffset::Code(i) => Ok(code(i)),
                    BodyOffset::Const(l) => Err(l),
                },
            },
        };
        let max_order = program.codes[p.code].0.groups() - 1;
        CompiledPath { program, robot, hot, max_order }
    }

    /// The program it evaluates.
    pub fn program(&self) -> &Arc<Program> {
        &self.program
    }

    /// Its robot's index.
    pub fn robot(&self) -> usize {
        self.robot
    }
}

impl std::fmt::Debug for CompiledPath {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CompiledPath")
            .field("robot", &self.robot)
            .field("instructions", &self.program.path_code(self.robot).len())
            .finish()
    }
}

impl formation_core::Path for CompiledPath {
    fn max_order(&self) -> usize {
        self.max_order
    }

    #[inline]
    fn eval_into(&self, s: f64, out: &mut [nalgebra::Vector2<f64>]) {
        let n = out.len();
        assert!(n <= self.max_order + 1, "order {} above max_order", n - 1);
        match &self.hot {
            HotPath::Direct { code, offset } => {
                code.0.eval_pairs(s, out);
                if let Some(o) = out.first_mut() {
                    o.x += offset[0];
                    o.y += offset[1];
                }
            }
            HotPath::Body { centre, offset } => {
                const LEN: usize = formation_core::path::MAX_ORDER + 2;
                let mut c = [nalgebra::Vector2::zeros(); LEN];
                let mut l = [nalgebra::Vector2::zeros(); LEN];
                centre.0.eval_pairs(s, &mut c[..n + 1]);
                match offset {
                    Err([x, y]) => l[0] = nalgebra::Vector2::new(*x, *y),
                    Ok(code) => code.0.eval_pairs(s, &mut l[..n]),
                }
                formation_core::path::body_offset_into(&c[..n + 1], &l[..n], out);
            }
        }
    }

    fn split_offset(&self) -> Option<(&dyn formation_core::Path, nalgebra::Vector2<f64>)> {
        match &self.hot {
            HotPath::Direct { code, offset } => {
                Some((code.as_ref(), nalgebra::Vector2::new(offset[0], offset[1])))
            }
            HotPath::Body { .. } => None,
        }
    }

    fn enclosure(&self) -> Option<&dyn formation_core::IntervalPath> {
        Some(self)
    }
}

/// A path code shared by robots: groups `[x⁽ᵏ⁾, y⁽ᵏ⁾]`, evaluated as a
/// [`formation_core::Path`] (the base of [`CompiledPath`]'s `split_offset`).
#[derive(Clone, Debug)]
pub struct PathCode(Code);

impl formation_core::Path for PathCode {
    fn max_order(&self) -> usize {
        self.0.groups() - 1
    }

    #[inline]
    fn eval_into(&self, s: f64, out: &mut [nalgebra::Vector2<f64>]) {
        self.0.eval_pairs(s, out)
    }
}

/// ω₀(t) compiled: a [`formation_core::ScalarFunction`] with derivatives to order 2.
#[derive(Clone)]
pub struct CompiledScalar {
    program: Arc<Program>,
}

impl CompiledScalar {
    /// ω₀ of `program`.
    pub fn new(program: Arc<Program>) -> CompiledScalar {
        CompiledScalar { program }
    }

    /// The program it evaluates.
    pub fn program(&self) -> &Arc<Program> {
        &self.program
    }
}

impl std::fmt::Debug for CompiledScalar {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CompiledScalar").field("instructions", &self.program.omega0.len()).finish()
    }
}

impl formation_core::ScalarFunction for CompiledScalar {
    fn max_order(&self) -> usize {
        self.program.omega0.groups() - 1
    }

    #[inline]
    fn eval_into(&self, t: f64, out: &mut [f64]) {
        let Some(order) = out.len().checked_sub(1) else {
            return;
        };
        let code = &self.program.omega0;
        assert!(order < code.groups(), "order {order} above max_order");
        code.with_f64(t, order, |r| {
            for (k, o) in out.iter_mut().enumerate() {
                *o = r.get(k, 0);
            }
        })
    }

    fn enclosure(&self) -> Option<&dyn formation_core::IntervalFunction> {
        Some(self)
    }
}
