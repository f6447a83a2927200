//! Emission: straight-line Rust for graph expressions, as typed syntax (`quote`), never text.
//!
//! [`block`] turns the nodes that some outputs need into statements, in three steps:
//!
//! 1. **Lowering**: each node becomes the operation it is emitted as ([`Op`]), with negations
//!    absorbed into their users: `a + (-b)` is `a - b`, `a + c` with a negative constant is
//!    `a - |c|`, `c * (-x)` is `(-c) * x`, `(-x) * (-y)` is `x * y` and `-(c * x)` is `(-c) * x`.
//!    Each rewrite is exact in IEEE arithmetic (negation is exact and rounding is symmetric), so
//!    the emitted code computes bit for bit what the graph interpreter ([`Graph::eval`]) does.
//! 2. **Scheduling**: the nodes reachable from the outputs through the *lowered* operands, in
//!    graph order (operands first). A negation that every user absorbed is not reachable, so no
//!    statement computes a value nobody reads.
//! 3. **Register assignment**: values live in a small set of locals `r0, r1, ...`, reused once a
//!    value's last reader has run (linear scan, lowest free register first, never the register of
//!    an operand of the same statement). The first write to a register is its `let` (`let mut`
//!    when it is written again). One `let` per node would nest one lexical scope per node, and
//!    rustc 1.95 overflows its stack in LLVM's debug-info scope walk on a few thousand of them
//!    (the hexacopter model's Jacobian has about 5,500 nodes); the number of `let`s is now the
//!    largest number of values alive at once.
//!
//! Constants are inlined as exactly round-tripping literals, variables are named after the
//! model's symbols. [`OpCount`] counts what the statements do, operation by operation (the
//! `mpc-codegen` tests count the operators in the emitted text and compare).

use crate::expr::{Func, Graph, Id, Node};
use proc_macro2::{Ident, Literal, Span, TokenStream};
use quote::{format_ident, quote};
use std::collections::BTreeSet;

/// Counts of the floating-point operations one emitted block performs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct OpCount {
    /// Additions, subtractions, multiplications, divisions, negations (powi counted as its
    /// multiplications).
    pub arithmetic: usize,
    /// Calls of sin, cos, tan and sqrt.
    pub calls: usize,
}

impl OpCount {
    /// All operations counted.
    pub fn total(&self) -> usize {
        self.arithmetic + self.calls
    }
}

impl std::ops::Add for OpCount {
    type Output = OpCount;
    fn add(self, o: OpCount) -> OpCount {
        OpCount { arithmetic: self.arithmetic + o.arithmetic, calls: self.calls + o.calls }
    }
}

/// An `f64` literal that parses back to exactly `v` (finite values only; the model emits no
/// infinities inside expressions).
pub fn f64_literal(v: f64) -> TokenStream {
    if v.is_nan() {
        return quote!(f64::NAN);
    }
    if v.is_infinite() {
        return if v > 0.0 { quote!(f64::INFINITY) } else { quote!(f64::NEG_INFINITY) };
    }
    let lit = Literal::f64_unsuffixed(v.abs());
    if v.is_sign_negative() && v != 0.0 { quote!((-#lit)) } else { quote!(#lit) }
}

/// What one node is emitted as, after negations are absorbed (operands may be constants or
/// variables; a constant operand of `SubConst` and `MulConst` is folded into the literal).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Op {
    /// `a + b`.
    Add(Id, Id),
    /// `a - b` (a negation absorbed).
    Sub(Id, Id),
    /// `a - c` with `c > 0`.
    SubConst(Id, f64),
    /// `a * b`.
    Mul(Id, Id),
    /// `c * a`.
    MulConst(f64, Id),
    /// `-a`.
    Neg(Id),
    /// `a / b`.
    Div(Id, Id),
    /// `a * a`.
    Square(Id),
    /// `a * a * a`.
    Cube(Id),
    /// `a^n` for an integer `n`.
    Powi(Id, i32),
    /// A call of a unary function.
    Call(Func, Id),
}

impl Op {
    /// The operands the emitted statement reads (constants and variables included).
    pub fn operands(&self) -> impl Iterator<Item = Id> {
        let (a, b) = match *self {
            Op::Add(a, b) | Op::Sub(a, b) | Op::Mul(a, b) | Op::Div(a, b) => (a, Some(b)),
            Op::SubConst(a, _)
            | Op::MulConst(_, a)
            | Op::Neg(a)
            | Op::Square(a)
            | Op::Cube(a)
            | Op::Powi(a, _)
            | Op::Call(_, a) => (a, None),
        };
        std::iter::once(a).chain(b)
    }

    /// The operations the emitted statement performs.
    pub fn ops(&self) -> OpCount {
        match self {
            Op::Cube(_) => OpCount { arithmetic: 2, calls: 0 },
            Op::Powi(..) | Op::Call(..) => OpCount { arithmetic: 0, calls: 1 },
            _ => OpCount { arithmetic: 1, calls: 0 },
        }
    }
}

/// The operation node `id` is emitted as (`None` for constants and variables, which are
/// operands, not statements).
pub fn lower(g: &Graph, id: Id) -> Option<Op> {
    let negated = |x: Id| match g.node(x) {
        Node::Neg(inner) => Some(inner),
        _ => None,
    };
    let negative_const = |x: Id| g.as_const(x).filter(|c| *c < 0.0);
    Some(match g.node(id) {
        Node::Const(_) | Node::Var(_) => return None,
        Node::Add(a, b) => match (negative_const(a), negative_const(b), negated(a), negated(b)) {
            (Some(c), ..) => Op::SubConst(b, -c),
            (_, Some(c), ..) => Op::SubConst(a, -c),
            (_, _, _, Some(nb)) => Op::Sub(a, nb),
            (_, _, Some(na), None) => Op::Sub(b, na),
            _ => Op::Add(a, b),
        },
        Node::Mul(a, b) => match (g.as_const(a), g.as_const(b), negated(a), negated(b)) {
            (Some(c), None, _, Some(nb)) => Op::MulConst(-c, nb),
            (None, Some(c), Some(na), _) => Op::MulConst(-c, na),
            (Some(c), None, ..) => Op::MulConst(c, b),
            (None, Some(c), ..) => Op::MulConst(c, a),
            (_, _, Some(na), Some(nb)) => Op::Mul(na, nb),
            _ => Op::Mul(a, b),
        },
        Node::Neg(a) => match lower(g, a) {
            Some(Op::MulConst(c, x)) => Op::MulConst(-c, x),
            _ => Op::Neg(a),
        },
        Node::Div(a, b) => Op::Div(a, b),
        Node::Powi(a, 2) => Op::Square(a),
        Node::Powi(a, 3) => Op::Cube(a),
        Node::Powi(a, n) => Op::Powi(a, n),
        Node::Call(f, a) => Op::Call(f, a),
    })
}

/// The nodes that `outputs` need through lowered operands, in evaluation order, each with its
/// lowered operation.
pub fn schedule(g: &Graph, outputs: &[Id]) -> Vec<(Id, Op)> {
    let mut mark = vec![false; g.len()];
    let mut stack: Vec<Id> = outputs.to_vec();
    while let Some(id) = stack.pop() {
        if std::mem::replace(&mut mark[id.0 as usize], true) {
            continue;
        }
        if let Some(op) = lower(g, id) {
            stack.extend(op.operands());
        }
    }
    (0..g.len() as u32).map(Id).filter(|id| mark[id.0 as usize]).filter_map(|id| Some((id, lower(g, id)?))).collect()
}

/// A straight-line block over a graph: the statements that compute `outputs`.
pub struct Block {
    /// The emitted statements.
    pub statements: TokenStream,
    /// What they cost, by operation.
    pub ops: OpCount,
    /// Variables the block reads (bind them before the statements), in declaration order.
    pub used_vars: Vec<u32>,
    /// Locals the block declares (`r0 .. r{registers - 1}`).
    pub registers: usize,
    /// The register holding each scheduled node, by node id.
    register_of: Vec<Option<u32>>,
}

impl Block {
    /// The token for `id` after the statements: a literal, a variable name, or its register.
    /// Only the block's outputs (and leaves) are valid here.
    pub fn operand(&self, g: &Graph, id: Id) -> TokenStream {
        render(g, &self.register_of, id)
    }
}

fn register_ident(r: u32) -> Ident {
    format_ident!("r{}", r)
}

fn render(g: &Graph, register_of: &[Option<u32>], id: Id) -> TokenStream {
    match g.node(id) {
        Node::Const(bits) => f64_literal(f64::from_bits(bits)),
        Node::Var(n) => {
            let name = Ident::new(g.var_name(n), Span::call_site());
            quote!(#name)
        }
        _ => {
            let r = register_ident(register_of[id.0 as usize].expect("operand scheduled before its reader"));
            quote!(#r)
        }
    }
}

/// Emits the statements that compute `outputs` (see the module doc for the three steps).
pub fn block(g: &Graph, outputs: &[Id]) -> Block {
    let order = schedule(g, outputs);
    // Last reader of each scheduled node (outputs are read after the block: never freed).
    let mut last_use = vec![usize::MAX; g.len()];
    let mut is_output = vec![false; g.len()];
    for &o in outputs {
        is_output[o.0 as usize] = true;
    }
    let mut used = BTreeSet::new();
    for (i, (_, op)) in order.iter().enumerate() {
        for a in op.operands() {
            match g.node(a) {
                Node::Var(n) => {
                    used.insert(n);
                }
                Node::Const(_) => {}
                _ => last_use[a.0 as usize] = i,
            }
        }
    }
    // Linear scan: the destination is taken before the operands are released, so a statement
    // never writes a register it reads (no `r = r * s`, which would read as a compound assignment).
    let mut register_of: Vec<Option<u32>> = vec![None; g.len()];
    let mut free = BTreeSet::new();
    let mut registers = 0u32;
    let mut writes: Vec<u32> = Vec::new();
    let mut assigned = Vec::with_capacity(order.len());
    for (i, &(id, op)) in order.iter().enumerate() {
        let r = free.pop_first().unwrap_or_else(|| {
            registers += 1;
            writes.push(0);
            registers - 1
        });
        writes[r as usize] += 1;
        register_of[id.0 as usize] = Some(r);
        assigned.push(r);
        for a in op.operands() {
            if last_use[a.0 as usize] == i
                && !is_output[a.0 as usize]
                && let Some(ra) = register_of[a.0 as usize]
            {
                free.insert(ra);
            }
        }
    }
    let mut statements = TokenStream::new();
    let mut ops = OpCount::default();
    let mut declared = vec![false; registers as usize];
    for (&(_, op), &r) in order.iter().zip(&assigned) {
        ops = ops + op.ops();
        let v = |a: Id| render(g, &register_of, a);
        let expr = match op {
            Op::Add(a, b) => {
                let (a, b) = (v(a), v(b));
                quote!(#a + #b)
            }
            Op::Sub(a, b) => {
                let (a, b) = (v(a), v(b));
                quote!(#a - #b)
            }
            Op::SubConst(a, c) => {
                let (a, c) = (v(a), f64_literal(c));
                quote!(#a - #c)
            }
            Op::Mul(a, b) => {
                let (a, b) = (v(a), v(b));
                quote!(#a * #b)
            }
            Op::MulConst(c, a) => {
                let (c, a) = (f64_literal(c), v(a));
                quote!(#c * #a)
            }
            Op::Neg(a) => {
                let a = v(a);
                quote!(-#a)
            }
            Op::Div(a, b) => {
                let (a, b) = (v(a), v(b));
                quote!(#a / #b)
            }
            Op::Square(a) => {
                let a = v(a);
                quote!(#a * #a)
            }
            Op::Cube(a) => {
                let a = v(a);
                quote!(#a * #a * #a)
            }
            Op::Powi(a, n) => {
                let (a, n) = (v(a), Literal::i32_unsuffixed(n));
                quote!(#a.powi(#n))
            }
            Op::Call(f, a) => {
                let a = v(a);
                match f {
                    Func::Sin => quote!(#a.sin()),
                    Func::Cos => quote!(#a.cos()),
                    Func::Tan => quote!(#a.tan()),
                    Func::Sqrt => quote!(#a.sqrt()),
                }
            }
        };
        let name = register_ident(r);
        let first = !std::mem::replace(&mut declared[r as usize], true);
        statements.extend(match (first, writes[r as usize] > 1) {
            (true, true) => quote!(let mut #name = #expr;),
            (true, false) => quote!(let #name = #expr;),
            (false, _) => quote!(#name = #expr;),
        });
    }
    Block { statements, ops, used_vars: used.into_iter().collect(), registers: registers as usize, register_of }
}

/// A free function `fn name(v0: f64, v1: f64, ...) -> [f64; K]` returning `outputs`, with one
/// argument per variable the outputs read, in declaration order: the emitter on its own (the
/// golden-file test renders a toy model with it).
pub fn scalar_function(g: &Graph, name: &str, outputs: &[Id]) -> (TokenStream, OpCount) {
    let blk = block(g, outputs);
    let args = blk.used_vars.iter().map(|&n| Ident::new(g.var_name(n), Span::call_site()));
    let name = Ident::new(name, Span::call_site());
    let stmts = &blk.statements;
    let outs = outputs.iter().map(|&o| blk.operand(g, o));
    let k = Literal::usize_unsuffixed(outputs.len());
    let tokens = quote! {
        pub fn #name(#(#args: f64),*) -> [f64; #k] {
            #stmts
            [#(#outs),*]
        }
    };
    (tokens, blk.ops)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn literals_round_trip_exactly() {
        for v in [0.1, 1.0 / 30.0, 2.106 * 9.81, 1e-6, 123456.789e10, 5e-324, f64::MAX, -0.5, 0.0] {
            let text = f64_literal(v).to_string();
            let parsed: f64 = text.replace(['(', ')', ' '], "").parse().unwrap();
            assert_eq!(parsed.to_bits(), v.to_bits(), "{v} emitted as {text}");
        }
        assert_eq!(f64_literal(f64::INFINITY).to_string(), "f64 :: INFINITY");
    }

    #[test]
    fn block_emits_shared_nodes_once() {
        let mut g = Graph::new();
        let x = g.var("x");
        let s = g.sin(x);
        let a = g.mul(s, s);
        let b = g.add(a, s);
        let blk = block(&g, &[a, b]);
        let text = blk.statements.to_string();
        assert_eq!(text.matches(". sin ()").count(), 1, "{text}");
        assert_eq!(blk.ops, OpCount { arithmetic: 2, calls: 1 });
        assert_eq!(blk.used_vars, vec![0]);
    }

    #[test]
    fn absorbed_negations_are_not_emitted() {
        let mut g = Graph::new();
        let (x, y) = (g.var("x"), g.var("y"));
        let d = g.sub(x, y); // x + (-y)
        let c = g.constant(3.0);
        let ny = g.neg(y);
        let m = g.mul(c, ny); // 3 * (-y)
        let blk = block(&g, &[d, m]);
        let text = blk.statements.to_string();
        assert_eq!(text, "let r0 = x - y ; let r1 = (- 3.0) * y ;", "{text}");
        assert_eq!(blk.ops, OpCount { arithmetic: 2, calls: 0 });
        // A negation that an output needs is emitted.
        let blk = block(&g, &[ny, d]);
        assert_eq!(blk.statements.to_string(), "let r0 = - y ; let r1 = x - y ;");
    }
}
