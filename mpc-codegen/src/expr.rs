//! The expression graph: scalar symbolic math with sharing by construction.
//!
//! Nodes live in one flat `Vec`; a node's operands always have lower ids, so the list order is an
//! evaluation order. Every constructor goes through `Graph::intern`, a hash map from node to id,
//! so an expression built twice is the same node (common subexpressions are shared for free).
//! Commutative operands are stored in a fixed order and constants are keyed by their bit pattern.
//!
//! Simplification is conservative and exact: constant folding and the identities `x*0 = 0`,
//! `x*1 = x`, `x*(-1) = -x`, `x+0 = x`, `-(-x) = x`, `x/1 = x`, `0/x = 0`, `x^0 = 1`, `x^1 = x`.
//! (`x*0 = 0` ignores IEEE's `inf*0 = NaN`; the model's inputs are finite by contract.)

use std::collections::HashMap;

/// Index of a node in its [`Graph`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Id(pub u32);

/// Unary functions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Func {
    /// The sine.
    Sin,
    /// The cosine.
    Cos,
    /// The tangent.
    Tan,
    /// The square root.
    Sqrt,
}

/// One node of the graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Node {
    /// A constant, by its `f64` bit pattern.
    Const(u64),
    /// Input variable number `n` (see [`Graph::var_name`]).
    Var(u32),
    /// `a + b`.
    Add(Id, Id),
    /// `a * b`.
    Mul(Id, Id),
    /// `-a`.
    Neg(Id),
    /// `a / b`.
    Div(Id, Id),
    /// `a^n` for an integer `n`.
    Powi(Id, i32),
    /// A call of a unary function.
    Call(Func, Id),
}

impl Node {
    /// The operands of this node.
    pub fn operands(&self) -> impl Iterator<Item = Id> {
        let (a, b) = match *self {
            Node::Const(_) | Node::Var(_) => (None, None),
            Node::Add(a, b) | Node::Mul(a, b) | Node::Div(a, b) => (Some(a), Some(b)),
            Node::Neg(a) | Node::Powi(a, _) | Node::Call(_, a) => (Some(a), None),
        };
        a.into_iter().chain(b)
    }
}

/// A hash-consed expression graph.
#[derive(Debug, Default, Clone)]
pub struct Graph {
    nodes: Vec<Node>,
    dedup: HashMap<Node, Id>,
    vars: Vec<String>,
}

impl Graph {
    /// An empty graph.
    pub fn new() -> Graph {
        Graph::default()
    }

    /// All nodes; operands precede their users.
    pub fn nodes(&self) -> &[Node] {
        &self.nodes
    }

    /// The node `id`.
    pub fn node(&self, id: Id) -> Node {
        self.nodes[id.0 as usize]
    }

    /// The number of nodes.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// Whether the graph has no node.
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// The name of variable `n`.
    pub fn var_name(&self, n: u32) -> &str {
        &self.vars[n as usize]
    }

    /// The number of variables.
    pub fn var_count(&self) -> usize {
        self.vars.len()
    }

    /// The value of a constant node.
    pub fn as_const(&self, id: Id) -> Option<f64> {
        match self.node(id) {
            Node::Const(bits) => Some(f64::from_bits(bits)),
            _ => None,
        }
    }

    fn intern(&mut self, node: Node) -> Id {
        if let Some(&id) = self.dedup.get(&node) {
            return id;
        }
        let id = Id(u32::try_from(self.nodes.len()).expect("expression graph exceeds u32 nodes"));
        self.nodes.push(node);
        self.dedup.insert(node, id);
        id
    }

    /// A new input variable (names must be unique; they become identifiers in emitted code).
    pub fn var(&mut self, name: &str) -> Id {
        assert!(!self.vars.iter().any(|v| v == name), "variable `{name}` declared twice");
        let n = self.vars.len() as u32;
        self.vars.push(name.to_string());
        self.intern(Node::Var(n))
    }

    /// The constant `v` (shared by its bit pattern).
    pub fn constant(&mut self, v: f64) -> Id {
        // -0.0 and 0.0 are the same constant for our purposes.
        let v = if v == 0.0 { 0.0 } else { v };
        self.intern(Node::Const(v.to_bits()))
    }

    /// `a + b`, folded and shared.
    pub fn add(&mut self, a: Id, b: Id) -> Id {
        match (self.as_const(a), self.as_const(b)) {
            (Some(x), Some(y)) => return self.constant(x + y),
            (Some(0.0), _) => return b,
            (_, Some(0.0)) => return a,
            _ => {}
        }
        let (a, b) = if a <= b { (a, b) } else { (b, a) };
        self.intern(Node::Add(a, b))
    }

    /// `a - b`, as `a + (-b)`.
    pub fn sub(&mut self, a: Id, b: Id) -> Id {
        if a == b {
            return self.constant(0.0);
        }
        let nb = self.neg(b);
        self.add(a, nb)
    }

    /// `a * b`, folded and shared.
    pub fn mul(&mut self, a: Id, b: Id) -> Id {
        match (self.as_const(a), self.as_const(b)) {
            (Some(x), Some(y)) => return self.constant(x * y),
            (Some(0.0), _) | (_, Some(0.0)) => return self.constant(0.0),
            (Some(1.0), _) => return b,
            (_, Some(1.0)) => return a,
            (Some(-1.0), _) => return self.neg(b),
            (_, Some(-1.0)) => return self.neg(a),
            _ => {}
        }
        let (a, b) = if a <= b { (a, b) } else { (b, a) };
        self.intern(Node::Mul(a, b))
    }

    /// `-a`, folded and shared.
    pub fn neg(&mut self, a: Id) -> Id {
        match self.node(a) {
            Node::Const(bits) => self.constant(-f64::from_bits(bits)),
            Node::Neg(inner) => inner,
            _ => self.intern(Node::Neg(a)),
        }
    }

    /// `a / b`, folded and shared.
    pub fn div(&mut self, a: Id, b: Id) -> Id {
        match (self.as_const(a), self.as_const(b)) {
            (Some(x), Some(y)) if y != 0.0 => return self.constant(x / y),
            (Some(0.0), _) => return self.constant(0.0),
            (_, Some(1.0)) => return a,
            (_, Some(-1.0)) => return self.neg(a),
            _ => {}
        }
        if a == b {
            return self.constant(1.0);
        }
        self.intern(Node::Div(a, b))
    }

    /// `a^n`, folded and shared.
    pub fn powi(&mut self, a: Id, n: i32) -> Id {
        match n {
            0 => return self.constant(1.0),
            1 => return a,
            _ => {}
        }
        if let Some(x) = self.as_const(a) {
            return self.constant(x.powi(n));
        }
        self.intern(Node::Powi(a, n))
    }

    /// `f(a)`, folded and shared.
    pub fn call(&mut self, f: Func, a: Id) -> Id {
        if let Some(x) = self.as_const(a) {
            return self.constant(eval_func(f, x));
        }
        self.intern(Node::Call(f, a))
    }

    /// `sin(a)`.
    pub fn sin(&mut self, a: Id) -> Id {
        self.call(Func::Sin, a)
    }
    /// `cos(a)`.
    pub fn cos(&mut self, a: Id) -> Id {
        self.call(Func::Cos, a)
    }
    /// `tan(a)`.
    pub fn tan(&mut self, a: Id) -> Id {
        self.call(Func::Tan, a)
    }
    /// `sqrt(a)`.
    pub fn sqrt(&mut self, a: Id) -> Id {
        self.call(Func::Sqrt, a)
    }

    /// Sum of many terms (left fold; zeros vanish).
    pub fn sum(&mut self, terms: &[Id]) -> Id {
        let zero = self.constant(0.0);
        terms.iter().fold(zero, |acc, &t| self.add(acc, t))
    }

    /// Evaluates `outputs` for the variable values `vars` (an interpreter: the reference the
    /// emitted code is checked against).
    pub fn eval(&self, vars: &[f64], outputs: &[Id]) -> Vec<f64> {
        assert_eq!(vars.len(), self.vars.len(), "one value per variable");
        let mut values = vec![0.0; self.nodes.len()];
        let last = outputs.iter().map(|o| o.0 as usize + 1).max().unwrap_or(0);
        for (i, node) in self.nodes[..last].iter().enumerate() {
            let v = |id: Id| values[id.0 as usize];
            values[i] = match *node {
                Node::Const(bits) => f64::from_bits(bits),
                Node::Var(n) => vars[n as usize],
                Node::Add(a, b) => v(a) + v(b),
                Node::Mul(a, b) => v(a) * v(b),
                Node::Neg(a) => -v(a),
                Node::Div(a, b) => v(a) / v(b),
                Node::Powi(a, n) => v(a).powi(n),
                Node::Call(f, a) => eval_func(f, v(a)),
            };
        }
        outputs.iter().map(|o| values[o.0 as usize]).collect()
    }

    /// The nodes reachable from `outputs`, in evaluation order (what emission walks).
    pub fn reachable(&self, outputs: &[Id]) -> Vec<Id> {
        let mut mark = vec![false; self.nodes.len()];
        let mut stack: Vec<Id> = outputs.to_vec();
        while let Some(id) = stack.pop() {
            if std::mem::replace(&mut mark[id.0 as usize], true) {
                continue;
            }
            stack.extend(self.node(id).operands());
        }
        (0..self.nodes.len() as u32).filter(|&i| mark[i as usize]).map(Id).collect()
    }
}

/// The numeric meaning of a [`Func`].
pub fn eval_func(f: Func, x: f64) -> f64 {
    match f {
        Func::Sin => x.sin(),
        Func::Cos => x.cos(),
        Func::Tan => x.tan(),
        Func::Sqrt => x.sqrt(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn common_subexpressions_are_shared_by_construction() {
        let mut g = Graph::new();
        let (x, y) = (g.var("x"), g.var("y"));
        let a = g.mul(x, y);
        let b = g.mul(y, x);
        assert_eq!(a, b, "commutative operands in a fixed order");
        let s1 = g.sin(a);
        let s2 = g.sin(b);
        assert_eq!(s1, s2);
        let n = g.len();
        let _ = g.add(s1, x);
        let _ = g.add(x, s2);
        assert_eq!(g.len(), n + 1);
    }

    #[test]
    fn identities_and_folding() {
        let mut g = Graph::new();
        let x = g.var("x");
        let (zero, one, two) = (g.constant(0.0), g.constant(1.0), g.constant(2.0));
        assert_eq!(g.mul(x, zero), zero);
        assert_eq!(g.mul(one, x), x);
        assert_eq!(g.add(zero, x), x);
        let nx = g.neg(x);
        assert_eq!(g.neg(nx), x);
        assert_eq!(g.div(x, one), x);
        assert_eq!(g.div(zero, x), zero);
        assert_eq!(g.powi(x, 1), x);
        assert_eq!(g.powi(x, 0), one);
        let three = g.add(one, two);
        assert_eq!(g.as_const(three), Some(3.0));
        let s = g.sqrt(three);
        assert_eq!(g.as_const(s), Some(3f64.sqrt()));
        let m1 = g.constant(-1.0);
        assert_eq!(g.mul(x, m1), nx);
        assert_eq!(g.sub(x, x), zero);
        assert_eq!(g.constant(-0.0), zero);
    }

    #[test]
    fn interpreter_evaluates_in_order() {
        let mut g = Graph::new();
        let (x, y) = (g.var("x"), g.var("y"));
        let c = g.cos(x);
        let t = g.tan(y);
        let q = g.div(c, t);
        let p = g.powi(q, 3);
        let e = g.sub(p, x);
        let out = g.eval(&[0.3, 0.7], &[e]);
        let want = (0.3f64.cos() / 0.7f64.tan()).powi(3) - 0.3;
        assert!((out[0] - want).abs() < 1e-15);
        let r = g.reachable(&[q]);
        assert!(r.windows(2).all(|w| w[0] < w[1]));
        assert!(!r.contains(&p));
    }
}
