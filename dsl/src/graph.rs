//! The hash-consed expression graph. Nodes are created only through simplifying
//! constructors, so equal subexpressions are one node and children always have
//! smaller ids than their parents (ids are a topological order).

use std::collections::HashMap;
use std::hash::{Hash, Hasher};

/// Default cap on the number of nodes: bad input gets an error, not unbounded memory.
pub const DEFAULT_NODE_LIMIT: usize = 1_000_000;

/// A node's index in its [`Graph`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct NodeId(pub u32);

impl NodeId {
    /// As an index.
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

/// A free variable.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[non_exhaustive]
pub enum Var {
    /// The path parameter `s`.
    S,
    /// Time `t` in `omega0(t)`.
    T,
    /// Parameter `i` of a `fn` body (substituted away when the `fn` is called).
    Param(u16),
}

/// The built-in functions of one argument.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Func {
    /// sin
    Sin,
    /// cos
    Cos,
    /// tan
    Tan,
    /// asin
    Asin,
    /// acos
    Acos,
    /// atan
    Atan,
    /// sinh
    Sinh,
    /// cosh
    Cosh,
    /// tanh
    Tanh,
    /// exp
    Exp,
    /// ln (natural logarithm)
    Ln,
    /// sqrt
    Sqrt,
}

impl Func {
    /// Every function of one argument, with its name in the language.
    pub const ALL: [(&'static str, Func); 12] = [
        ("sin", Func::Sin),
        ("cos", Func::Cos),
        ("tan", Func::Tan),
        ("asin", Func::Asin),
        ("acos", Func::Acos),
        ("atan", Func::Atan),
        ("sinh", Func::Sinh),
        ("cosh", Func::Cosh),
        ("tanh", Func::Tanh),
        ("exp", Func::Exp),
        ("ln", Func::Ln),
        ("sqrt", Func::Sqrt),
    ];

    /// The name in the language.
    pub fn name(self) -> &'static str {
        Func::ALL.iter().find(|(_, f)| *f == self).map(|(n, _)| *n).unwrap_or("?")
    }

    /// Looks a name up.
    pub fn from_name(name: &str) -> Option<Func> {
        Func::ALL.iter().find(|(n, _)| *n == name).map(|(_, f)| *f)
    }
}

/// A constant: the f64 used for ordinary evaluation and an enclosure `[lo, hi]`
/// of the exact real value, used by interval evaluation.
#[derive(Clone, Copy, Debug)]
pub struct Const {
    /// Nearest (or computed) f64.
    pub value: f64,
    /// Lower bound of the exact value.
    pub lo: f64,
    /// Upper bound of the exact value.
    pub hi: f64,
}

impl Const {
    /// An exactly representable constant.
    pub fn exact(value: f64) -> Const {
        let value = if value == 0.0 { 0.0 } else { value };
        Const { value, lo: value, hi: value }
    }

    /// Is the value exact (a point enclosure)?
    pub fn is_exact(&self) -> bool {
        self.lo == self.value && self.hi == self.value
    }

    /// π, enclosed.
    pub fn pi() -> Const {
        // f64 π is below the true π.
        let v = std::f64::consts::PI;
        Const { value: v, lo: v, hi: v.next_up() }
    }

    /// e, enclosed.
    pub fn e() -> Const {
        // f64 e is below the true e.
        let v = std::f64::consts::E;
        Const { value: v, lo: v, hi: v.next_up() }
    }

    /// A decimal literal: exact if the text is exactly representable, else the
    /// nearest f64 enclosed by its neighbours.
    pub fn literal(text: &str, value: f64) -> Const {
        if decimal_is_exact(text, value) {
            Const::exact(value)
        } else {
            Const { value, lo: value.next_down(), hi: value.next_up() }
        }
    }

    fn key(&self) -> (u64, u64, u64) {
        (self.value.to_bits(), self.lo.to_bits(), self.hi.to_bits())
    }

    fn neg(self) -> Const {
        Const { value: -self.value, lo: -self.hi, hi: -self.lo }
    }
}

impl PartialEq for Const {
    fn eq(&self, other: &Const) -> bool {
        self.key() == other.key()
    }
}
impl Eq for Const {}
impl Hash for Const {
    fn hash<H: Hasher>(&self, state: &mut H) {
        self.key().hash(state)
    }
}

/// Digits (no leading or trailing zeros) and decimal exponent of the first digit.
fn normalise_decimal(mantissa: &str, exp: i64) -> (String, i64) {
    let (int, frac) = mantissa.split_once('.').unwrap_or((mantissa, ""));
    let digits: String = format!("{int}{frac}");
    let lead = digits.len() - digits.trim_start_matches('0').len();
    let trimmed = digits.trim_start_matches('0').trim_end_matches('0').to_string();
    if trimmed.is_empty() {
        return (String::new(), 0);
    }
    (trimmed, exp + int.len() as i64 - lead as i64)
}

fn decimal_is_exact(text: &str, value: f64) -> bool {
    if !value.is_finite() {
        return false;
    }
    let lower = text.to_ascii_lowercase();
    let (m, e) = lower.split_once('e').unwrap_or((&lower, "0"));
    let Ok(e) = e.parse::<i64>() else {
        return false;
    };
    let lit = normalise_decimal(m, e);
    // The exact decimal expansion of an f64 has at most 767 significant digits.
    let exact = format!("{:.800e}", value.abs());
    let (m2, e2) = exact.split_once('e').unwrap_or((&exact, "0"));
    let e2: i64 = e2.parse().unwrap_or(0);
    normalise_decimal(m2, e2) == lit
}

/// One node of the graph.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Node {
    /// A constant.
    Const(Const),
    /// A free variable.
    Var(Var),
    /// `a + b` (operands ordered: constants first, then by id).
    Add(NodeId, NodeId),
    /// `a - b`.
    Sub(NodeId, NodeId),
    /// `a * b` (operands ordered like `Add`).
    Mul(NodeId, NodeId),
    /// `a / b`.
    Div(NodeId, NodeId),
    /// `-a`.
    Neg(NodeId),
    /// `a ^ n`, integer n.
    Powi(NodeId, i32),
    /// `a ^ b`, real b (needs a > 0).
    Pow(NodeId, NodeId),
    /// `f(a)`.
    Call(Func, NodeId),
    /// `atan2(y, x)`.
    Atan2(NodeId, NodeId),
}

impl Node {
    /// The children, in order.
    pub fn children(&self) -> impl Iterator<Item = NodeId> {
        let (a, b) = match *self {
            Node::Const(_) | Node::Var(_) => (None, None),
            Node::Neg(a) | Node::Powi(a, _) | Node::Call(_, a) => (Some(a), None),
            Node::Add(a, b)
            | Node::Sub(a, b)
            | Node::Mul(a, b)
            | Node::Div(a, b)
            | Node::Pow(a, b)
            | Node::Atan2(a, b) => (Some(a), Some(b)),
        };
        a.into_iter().chain(b)
    }
}

/// The shared, hash-consed expression DAG.
#[derive(Clone, Debug)]
pub struct Graph {
    nodes: Vec<Node>,
    index: HashMap<Node, NodeId>,
    limit: usize,
    overflowed: bool,
    diff_memo: HashMap<(NodeId, Var), NodeId>,
}

impl Default for Graph {
    fn default() -> Self {
        Graph::new(DEFAULT_NODE_LIMIT)
    }
}

impl Graph {
    /// An empty graph that holds at most `limit` nodes.
    pub fn new(limit: usize) -> Graph {
        let mut g = Graph {
            nodes: Vec::new(),
            index: HashMap::new(),
            limit: limit.max(2),
            overflowed: false,
            diff_memo: HashMap::new(),
        };
        g.intern(Node::Const(Const::exact(0.0)));
        g.intern(Node::Const(Const::exact(1.0)));
        g
    }

    /// The node `0`.
    pub fn zero(&self) -> NodeId {
        NodeId(0)
    }

    /// The node `1`.
    pub fn one(&self) -> NodeId {
        NodeId(1)
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// Always false: a graph holds at least `0` and `1`.
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// True once a constructor was refused for lack of room; results built since
    /// then are meaningless and the caller must report an error.
    pub fn overflowed(&self) -> bool {
        self.overflowed
    }

    /// The node limit.
    pub fn limit(&self) -> usize {
        self.limit
    }

    /// The node with this id.
    pub fn node(&self, id: NodeId) -> &Node {
        &self.nodes[id.index()]
    }

    /// The id of an existing node, without creating it.
    pub fn find(&self, node: &Node) -> Option<NodeId> {
        self.index.get(node).copied()
    }

    /// The constant, if the node is one.
    pub fn as_const(&self, id: NodeId) -> Option<Const> {
        match self.nodes[id.index()] {
            Node::Const(c) => Some(c),
            _ => None,
        }
    }

    fn exact_value(&self, id: NodeId) -> Option<f64> {
        self.as_const(id).filter(Const::is_exact).map(|c| c.value)
    }

    fn is_value(&self, id: NodeId, v: f64) -> bool {
        self.exact_value(id) == Some(v)
    }

    fn intern(&mut self, node: Node) -> NodeId {
        if let Some(&id) = self.index.get(&node) {
            return id;
        }
        if self.nodes.len() >= self.limit {
            self.overflowed = true;
            return NodeId(0);
        }
        let id = NodeId(self.nodes.len() as u32);
        self.nodes.push(node);
        self.index.insert(node, id);
        id
    }

    /// A constant node.
    pub fn constant(&mut self, c: Const) -> NodeId {
        let c = if c.value == 0.0 && c.is_exact() { Const::exact(0.0) } else { c };
        self.intern(Node::Const(c))
    }

    /// An exact constant.
    pub fn num(&mut self, v: f64) -> NodeId {
        self.constant(Const::exact(v))
    }

    /// A variable.
    pub fn var(&mut self, v: Var) -> NodeId {
        self.intern(Node::Var(v))
    }

    fn ordered(&self, a: NodeId, b: NodeId) -> (NodeId, NodeId) {
        let ca = self.as_const(a).is_some();
        let cb = self.as_const(b).is_some();
        if (cb && !ca) || (ca == cb && b < a) {
            (b, a)
        } else {
            (a, b)
        }
    }

    /// `a + b`, simplified.
    pub fn add(&mut self, a: NodeId, b: NodeId) -> NodeId {
        if let (Some(x), Some(y)) = (self.as_const(a), self.as_const(b)) {
            if let Some(c) = fold(BinOp::Add, x, y) {
                return self.constant(c);
            }
        }
        if self.is_value(a, 0.0) {
            return b;
        }
        if self.is_value(b, 0.0) {
            return a;
        }
        if a == b {
            let two = self.num(2.0);
            return self.mul(two, a);
        }
        if let Node::Neg(y) = *self.node(b) {
            return self.sub(a, y);
        }
        if let Node::Neg(x) = *self.node(a) {
            return self.sub(b, x);
        }
        // a + (-c)·x = a − c·x, so that sums read without `+ -`.
        if let Some(y) = self.negated_product(b) {
            return self.sub(a, y);
        }
        if let Some(x) = self.negated_product(a) {
            return self.sub(b, x);
        }
        let (a, b) = self.ordered(a, b);
        // c1 + (c2 + x) = (c1 + c2) + x
        if let (Some(c1), Node::Add(p, q)) = (self.as_const(a), *self.node(b)) {
            if let Some(c2) = self.as_const(p) {
                if let Some(c) = fold(BinOp::Add, c1, c2) {
                    let c = self.constant(c);
                    return self.add(c, q);
                }
            }
        }
        self.intern(Node::Add(a, b))
    }

    /// `a - b`, simplified.
    pub fn sub(&mut self, a: NodeId, b: NodeId) -> NodeId {
        if let (Some(x), Some(y)) = (self.as_const(a), self.as_const(b)) {
            if let Some(c) = fold(BinOp::Sub, x, y) {
                return self.constant(c);
            }
        }
        if self.is_value(b, 0.0) {
            return a;
        }
        if self.is_value(a, 0.0) {
            return self.neg(b);
        }
        if a == b {
            return self.zero();
        }
        if let Node::Neg(y) = *self.node(b) {
            return self.add(a, y);
        }
        if let Some(y) = self.negated_product(b) {
            return self.add(a, y);
        }
        self.intern(Node::Sub(a, b))
    }

    /// `a * b`, simplified.
    pub fn mul(&mut self, a: NodeId, b: NodeId) -> NodeId {
        let (a, b) = self.ordered(a, b);
        if let (Some(x), Some(y)) = (self.as_const(a), self.as_const(b)) {
            if let Some(c) = fold(BinOp::Mul, x, y) {
                return self.constant(c);
            }
        }
        if self.is_value(a, 0.0) || self.is_value(b, 0.0) {
            return self.zero();
        }
        if self.is_value(a, 1.0) {
            return b;
        }
        if self.is_value(a, -1.0) {
            return self.neg(b);
        }
        if let Node::Neg(x) = *self.node(a) {
            let m = self.mul(x, b);
            return self.neg(m);
        }
        if let Node::Neg(y) = *self.node(b) {
            let m = self.mul(a, y);
            return self.neg(m);
        }
        if a == b {
            return self.powi(a, 2);
        }
        // c1 * (c2 * x) = (c1 c2) * x
        if let (Some(c1), Node::Mul(p, q)) = (self.as_const(a), *self.node(b)) {
            if let Some(c2) = self.as_const(p) {
                if let Some(c) = fold(BinOp::Mul, c1, c2) {
                    let c = self.constant(c);
                    return self.mul(c, q);
                }
            }
        }
        // Powers of one base merge: x^m * x^n = x^(m+n).
        let base_exp = |g: &Graph, id: NodeId| match *g.node(id) {
            Node::Powi(x, n) => (x, n),
            _ => (id, 1),
        };
        let (xa, ma) = base_exp(self, a);
        let (xb, mb) = base_exp(self, b);
        if xa == xb && self.as_const(xa).is_none() {
            if let Some(n) = ma.checked_add(mb) {
                return self.powi(xa, n);
            }
        }
        self.intern(Node::Mul(a, b))
    }

    /// `a / b`, simplified.
    pub fn div(&mut self, a: NodeId, b: NodeId) -> NodeId {
        if let (Some(x), Some(y)) = (self.as_const(a), self.as_const(b)) {
            if let Some(c) = fold(BinOp::Div, x, y) {
                return self.constant(c);
            }
        }
        if self.is_value(a, 0.0) && !self.is_value(b, 0.0) {
            return self.zero();
        }
        if self.is_value(b, 1.0) {
            return a;
        }
        if self.is_value(b, -1.0) {
            return self.neg(a);
        }
        if a == b && self.as_const(a).is_none() {
            return self.one();
        }
        if let Node::Neg(x) = *self.node(a) {
            let d = self.div(x, b);
            return self.neg(d);
        }
        if let Node::Neg(y) = *self.node(b) {
            let d = self.div(a, y);
            return self.neg(d);
        }
        self.intern(Node::Div(a, b))
    }

    /// `-a`, simplified.
    pub fn neg(&mut self, a: NodeId) -> NodeId {
        if let Some(c) = self.as_const(a) {
            return self.constant(c.neg());
        }
        match *self.node(a) {
            Node::Neg(x) => x,
            Node::Sub(x, y) => self.sub(y, x),
            // −(c·x) = (−c)·x: negation of a constant is exact.
            Node::Mul(c, x) if self.as_const(c).is_some() => {
                let c = self.as_const(c).expect("constant").neg();
                let c = self.constant(c);
                self.mul(c, x)
            }
            _ => self.intern(Node::Neg(a)),
        }
    }

    /// For `(−c)·x` with a negative constant, the node `c·x`.
    fn negated_product(&mut self, id: NodeId) -> Option<NodeId> {
        let Node::Mul(c, x) = *self.node(id) else {
            return None;
        };
        let c = self.as_const(c)?;
        if c.value >= 0.0 {
            return None;
        }
        let c = self.constant(c.neg());
        Some(self.mul(c, x))
    }

    /// `a ^ n` for an integer n, simplified.
    pub fn powi(&mut self, a: NodeId, n: i32) -> NodeId {
        if n == 0 {
            return self.one();
        }
        if n == 1 {
            return a;
        }
        if let Some(c) = self.as_const(a) {
            if n == 2 {
                if let Some(sq) = fold(BinOp::Mul, c, c) {
                    // A square is never negative, even if c's enclosure straddles 0.
                    let lo = sq.lo.max(0.0);
                    return self.constant(Const { lo, ..sq });
                }
            }
            if c.value == 1.0 && c.is_exact() {
                return a;
            }
        }
        match *self.node(a) {
            Node::Powi(x, m) => {
                if let Some(k) = m.checked_mul(n) {
                    return self.powi(x, k);
                }
            }
            Node::Neg(x) => {
                let p = self.powi(x, n);
                return if n % 2 == 0 { p } else { self.neg(p) };
            }
            _ => {}
        }
        self.intern(Node::Powi(a, n))
    }

    /// `a ^ b`, simplified; an integer constant exponent becomes [`Graph::powi`].
    pub fn pow(&mut self, a: NodeId, b: NodeId) -> NodeId {
        if let Some(v) = self.exact_value(b) {
            if v.fract() == 0.0 && v.abs() <= i32::MAX as f64 {
                return self.powi(a, v as i32);
            }
        }
        if self.is_value(a, 1.0) {
            return self.one();
        }
        self.intern(Node::Pow(a, b))
    }

    /// `f(a)`, with the exact values at 0 and 1 folded.
    pub fn call(&mut self, f: Func, a: NodeId) -> NodeId {
        if let Some(v) = self.exact_value(a) {
            let folded = match (f, v) {
                (Func::Sin | Func::Tan | Func::Asin | Func::Atan, 0.0) => Some(0.0),
                (Func::Sinh | Func::Tanh | Func::Sqrt, 0.0) => Some(0.0),
                (Func::Cos | Func::Cosh | Func::Exp, 0.0) => Some(1.0),
                (Func::Ln | Func::Acos, 1.0) => Some(0.0),
                (Func::Sqrt, 1.0) => Some(1.0),
                _ => None,
            };
            if let Some(r) = folded {
                return self.num(r);
            }
        }
        if let (Func::Ln, Node::Call(Func::Exp, x)) = (f, *self.node(a)) {
            return x;
        }
        self.intern(Node::Call(f, a))
    }

    /// `atan2(y, x)`.
    pub fn atan2(&mut self, y: NodeId, x: NodeId) -> NodeId {
        if self.is_value(y, 0.0) && self.exact_value(x).is_some_and(|v| v > 0.0) {
            return self.zero();
        }
        self.intern(Node::Atan2(y, x))
    }

    /// The nodes reachable from `roots`, in increasing id (topological) order.
    pub fn reachable(&self, roots: &[NodeId]) -> Vec<NodeId> {
        let mut seen = vec![false; self.nodes.len()];
        let mut stack: Vec<NodeId> = roots.to_vec();
        let mut out = Vec::new();
        while let Some(id) = stack.pop() {
            if std::mem::replace(&mut seen[id.index()], true) {
                continue;
            }
            out.push(id);
            stack.extend(self.nodes[id.index()].children());
        }
        out.sort_unstable();
        out
    }

    /// Does the expression use this variable?
    pub fn uses(&self, root: NodeId, var: Var) -> bool {
        self.reachable(&[root]).iter().any(|&id| *self.node(id) == Node::Var(var))
    }

    /// Rebuilds `root` (whose reachable nodes are `order`, topologically sorted)
    /// with each node of `map` replaced; used to inline `fn` calls.
    pub fn substitute(&mut self, order: &[NodeId], root: NodeId, map: &HashMap<NodeId, NodeId>) -> NodeId {
        let mut new: HashMap<NodeId, NodeId> = HashMap::with_capacity(order.len());
        for &id in order {
            if let Some(&to) = map.get(&id) {
                new.insert(id, to);
                continue;
            }
            let m = |x: NodeId| new.get(&x).copied().unwrap_or(x);
            let r = match *self.node(id) {
                Node::Const(_) | Node::Var(_) => id,
                Node::Add(a, b) => self.add(m(a), m(b)),
                Node::Sub(a, b) => self.sub(m(a), m(b)),
                Node::Mul(a, b) => self.mul(m(a), m(b)),
                Node::Div(a, b) => self.div(m(a), m(b)),
                Node::Neg(a) => self.neg(m(a)),
                Node::Powi(a, n) => self.powi(m(a), n),
                Node::Pow(a, b) => self.pow(m(a), m(b)),
                Node::Call(f, a) => self.call(f, m(a)),
                Node::Atan2(a, b) => self.atan2(m(a), m(b)),
            };
            new.insert(id, r);
        }
        new.get(&root).copied().unwrap_or(root)
    }

    /// The symbolic derivative d(root)/d(var), simplified. Computed without
    /// recursion, in topological order, memoised across calls.
    pub fn derivative(&mut self, root: NodeId, var: Var) -> NodeId {
        if let Some(&d) = self.diff_memo.get(&(root, var)) {
            return d;
        }
        let todo: Vec<NodeId> = {
            let mut seen = std::collections::HashSet::new();
            let mut stack = vec![root];
            let mut out = Vec::new();
            while let Some(id) = stack.pop() {
                if self.diff_memo.contains_key(&(id, var)) || !seen.insert(id) {
                    continue;
                }
                out.push(id);
                stack.extend(self.nodes[id.index()].children());
            }
            out.sort_unstable();
            out
        };
        for id in todo {
            let d = self.derivative_step(id, var);
            self.diff_memo.insert((id, var), d);
        }
        self.diff_memo[&(root, var)]
    }

    fn derivative_step(&mut self, id: NodeId, var: Var) -> NodeId {
        let d = |g: &Graph, x: NodeId| g.diff_memo[&(x, var)];
        let zero = self.zero();
        let one = self.one();
        match *self.node(id) {
            Node::Const(_) => zero,
            Node::Var(v) => {
                if v == var {
                    one
                } else {
                    zero
                }
            }
            Node::Add(a, b) => {
                let (da, db) = (d(self, a), d(self, b));
                self.add(da, db)
            }
            Node::Sub(a, b) => {
                let (da, db) = (d(self, a), d(self, b));
                self.sub(da, db)
            }
            Node::Neg(a) => {
                let da = d(self, a);
                self.neg(da)
            }
            Node::Mul(a, b) => {
                let (da, db) = (d(self, a), d(self, b));
                let l = self.mul(da, b);
                let r = self.mul(a, db);
                self.add(l, r)
            }
            Node::Div(a, b) => {
                // (a/b)' = (a' - (a/b) b') / b, reusing the quotient node.
                let (da, db) = (d(self, a), d(self, b));
                if self.is_value(db, 0.0) {
                    return self.div(da, b);
                }
                let q = self.mul(id, db);
                let n = self.sub(da, q);
                self.div(n, b)
            }
            Node::Powi(a, n) => {
                let da = d(self, a);
                let c = self.num(n as f64);
                let p = self.powi(a, n - 1);
                let cp = self.mul(c, p);
                self.mul(cp, da)
            }
            Node::Pow(a, b) => {
                let (da, db) = (d(self, a), d(self, b));
                if self.is_value(db, 0.0) {
                    // a^c with constant c: c a^(c-1) a'
                    let one = self.one();
                    let cm1 = self.sub(b, one);
                    let p = self.pow(a, cm1);
                    let cp = self.mul(b, p);
                    return self.mul(cp, da);
                }
                // (a^b)' = a^b (b' ln a + b a'/a)
                let ln = self.call(Func::Ln, a);
                let t1 = self.mul(db, ln);
                let ba = self.mul(b, da);
                let t2 = self.div(ba, a);
                let s = self.add(t1, t2);
                self.mul(id, s)
            }
            Node::Atan2(y, x) => {
                let (dy, dx) = (d(self, y), d(self, x));
                // Constant arguments: exactly 0 (not x·0 − y·0, whose sign of zero the
                // f64 hot path and the generic interpreter may round differently).
                if self.is_value(dy, 0.0) && self.is_value(dx, 0.0) {
                    return zero;
                }
                let a = self.mul(x, dy);
                let b = self.mul(y, dx);
                let n = self.sub(a, b);
                let x2 = self.powi(x, 2);
                let y2 = self.powi(y, 2);
                let r2 = self.add(x2, y2);
                self.div(n, r2)
            }
            Node::Call(f, a) => {
                let da = d(self, a);
                if self.is_value(da, 0.0) {
                    return zero;
                }
                let outer = match f {
                    Func::Sin => self.call(Func::Cos, a),
                    Func::Cos => {
                        let s = self.call(Func::Sin, a);
                        self.neg(s)
                    }
                    Func::Tan => {
                        let t2 = self.powi(id, 2);
                        self.add(one, t2)
                    }
                    Func::Asin | Func::Acos => {
                        let a2 = self.powi(a, 2);
                        let r = self.sub(one, a2);
                        let sq = self.call(Func::Sqrt, r);
                        let inv = self.div(one, sq);
                        if f == Func::Acos {
                            self.neg(inv)
                        } else {
                            inv
                        }
                    }
                    Func::Atan => {
                        let a2 = self.powi(a, 2);
                        let r = self.add(one, a2);
                        self.div(one, r)
                    }
                    Func::Sinh => self.call(Func::Cosh, a),
                    Func::Cosh => self.call(Func::Sinh, a),
                    Func::Tanh => {
                        let t2 = self.powi(id, 2);
                        self.sub(one, t2)
                    }
                    Func::Exp => id,
                    Func::Ln => return self.div(da, a),
                    Func::Sqrt => {
                        let two = self.num(2.0);
                        let den = self.mul(two, id);
                        return self.div(da, den);
                    }
                };
                self.mul(outer, da)
            }
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum BinOp {
    Add,
    Sub,
    Mul,
    Div,
}

fn apply(op: BinOp, a: f64, b: f64) -> f64 {
    match op {
        BinOp::Add => a + b,
        BinOp::Sub => a - b,
        BinOp::Mul => a * b,
        BinOp::Div => a / b,
    }
}

/// Was `r = a op b` computed without rounding?
fn exact_result(op: BinOp, a: f64, b: f64, r: f64) -> bool {
    match op {
        BinOp::Add | BinOp::Sub => {
            let b = if op == BinOp::Sub { -b } else { b };
            // Knuth's TwoSum: the rounding error of a + b.
            let bb = r - a;
            let err = (a - (r - bb)) + (b - bb);
            err == 0.0
        }
        BinOp::Mul => a.mul_add(b, -r) == 0.0,
        BinOp::Div => r.mul_add(b, -a) == 0.0,
    }
}

/// Folds two constants, keeping a rigorous enclosure: exact when the operands are
/// exact and the f64 operation did not round, otherwise outward-widened by one ulp.
fn fold(op: BinOp, a: Const, b: Const) -> Option<Const> {
    let v = apply(op, a.value, b.value);
    if !v.is_finite() {
        return None;
    }
    if a.is_exact() && b.is_exact() && exact_result(op, a.value, b.value, v) {
        return Some(Const::exact(v));
    }
    if op == BinOp::Div && b.lo <= 0.0 && b.hi >= 0.0 {
        return None;
    }
    let c = [apply(op, a.lo, b.lo), apply(op, a.lo, b.hi), apply(op, a.hi, b.lo), apply(op, a.hi, b.hi)];
    let lo = c.iter().copied().fold(f64::INFINITY, f64::min).next_down();
    let hi = c.iter().copied().fold(f64::NEG_INFINITY, f64::max).next_up();
    if !lo.is_finite() || !hi.is_finite() || c.iter().any(|x| x.is_nan()) {
        return None;
    }
    Some(Const { value: v, lo, hi })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn literals_know_whether_they_are_exact() {
        assert!(Const::literal("0.5", 0.5).is_exact());
        assert!(Const::literal("150", 150.0).is_exact());
        assert!(Const::literal("1e3", 1e3).is_exact());
        assert!(Const::literal("2.50", 2.5).is_exact());
        assert!(Const::literal("0.125e1", 1.25).is_exact());
        let c = Const::literal("0.1", 0.1);
        assert!(!c.is_exact());
        assert!(c.lo < 0.1 && c.hi > 0.1);
        assert!(!Const::literal("1e-3", 1e-3).is_exact());
    }

    #[test]
    fn hash_consing_shares_equal_subexpressions() {
        let mut g = Graph::default();
        let s = g.var(Var::S);
        let a = g.call(Func::Sin, s);
        let b = g.call(Func::Sin, s);
        assert_eq!(a, b);
        let x = g.add(a, s);
        let y = g.add(s, b);
        assert_eq!(x, y, "commutative operands are normalised");
        let n = g.len();
        let _ = g.mul(x, a);
        let _ = g.mul(b, y);
        assert_eq!(g.len(), n + 1);
    }

    #[test]
    fn neutral_and_absorbing_elements() {
        let mut g = Graph::default();
        let s = g.var(Var::S);
        let zero = g.zero();
        let one = g.one();
        assert_eq!(g.add(s, zero), s);
        assert_eq!(g.mul(one, s), s);
        assert_eq!(g.mul(s, zero), zero);
        assert_eq!(g.powi(s, 1), s);
        assert_eq!(g.powi(s, 0), one);
        let n = g.neg(s);
        assert_eq!(g.neg(n), s);
        assert_eq!(g.div(zero, s), zero);
        assert_eq!(g.sub(s, s), zero);
        let two = g.num(2.0);
        let three = g.num(3.0);
        let five = g.add(two, three);
        assert_eq!(g.as_const(five).unwrap().value, 5.0);
    }

    #[test]
    fn graph_limit_sets_overflow_instead_of_growing() {
        let mut g = Graph::new(10);
        let mut x = g.var(Var::S);
        for _ in 0..20 {
            x = g.call(Func::Sin, x);
        }
        assert!(g.overflowed());
        assert!(g.len() <= 10);
    }
}
