//! Emission: straight-line Rust for graph expressions, as typed syntax (`quote`), never text.
//!
//! One `let` per reachable non-leaf node, in graph order (operands first); constants are inlined
//! as exactly round-tripping literals, variables are named after the model's symbols.

use crate::expr::{Func, Graph, Id, Node};
use proc_macro2::{Ident, Literal, Span, TokenStream};
use quote::{format_ident, quote};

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

/// The identifier of a variable or temporary.
fn temp_ident(id: Id) -> Ident {
    format_ident!("t{}", id.0)
}

/// A straight-line block over a graph: `let` statements for every node that `outputs` needs.
pub struct Block {
    pub statements: TokenStream,
    pub ops: OpCount,
    /// Variables the block reads (bind them before the statements).
    pub used_vars: Vec<u32>,
}

/// The token for an operand: a literal, a variable name, or a temporary.
pub fn operand(g: &Graph, id: Id) -> TokenStream {
    match g.node(id) {
        Node::Const(bits) => f64_literal(f64::from_bits(bits)),
        Node::Var(n) => {
            let name = Ident::new(g.var_name(n), Span::call_site());
            quote!(#name)
        }
        _ => {
            let t = temp_ident(id);
            quote!(#t)
        }
    }
}

/// Emits every non-leaf node reachable from `outputs`, in evaluation order.
pub fn block(g: &Graph, outputs: &[Id]) -> Block {
    let mut statements = TokenStream::new();
    let mut ops = OpCount::default();
    let mut used_vars = Vec::new();
    for id in g.reachable(outputs) {
        let node = g.node(id);
        let op = |a: Id| operand(g, a);
        let expr = match node {
            Node::Const(_) => continue,
            Node::Var(n) => {
                used_vars.push(n);
                continue;
            }
            Node::Add(a, b) => {
                ops.arithmetic += 1;
                // `a + (-b)` reads better, and costs the same, as `a - b`.
                match (g.node(a), g.node(b)) {
                    (_, Node::Neg(nb)) => {
                        let (a, nb) = (op(a), op(nb));
                        quote!(#a - #nb)
                    }
                    (Node::Neg(na), _) => {
                        let (b, na) = (op(b), op(na));
                        quote!(#b - #na)
                    }
                    _ => {
                        let (a, b) = (op(a), op(b));
                        quote!(#a + #b)
                    }
                }
            }
            Node::Mul(a, b) => {
                ops.arithmetic += 1;
                let (a, b) = (op(a), op(b));
                quote!(#a * #b)
            }
            Node::Neg(a) => {
                ops.arithmetic += 1;
                let a = op(a);
                quote!(-#a)
            }
            Node::Div(a, b) => {
                ops.arithmetic += 1;
                let (a, b) = (op(a), op(b));
                quote!(#a / #b)
            }
            Node::Powi(a, n) => {
                let a = op(a);
                match n {
                    2 => {
                        ops.arithmetic += 1;
                        quote!(#a * #a)
                    }
                    3 => {
                        ops.arithmetic += 2;
                        quote!(#a * #a * #a)
                    }
                    _ => {
                        ops.calls += 1;
                        let n = Literal::i32_unsuffixed(n);
                        quote!(#a.powi(#n))
                    }
                }
            }
            Node::Call(f, a) => {
                ops.calls += 1;
                let a = op(a);
                match f {
                    Func::Sin => quote!(#a.sin()),
                    Func::Cos => quote!(#a.cos()),
                    Func::Tan => quote!(#a.tan()),
                    Func::Sqrt => quote!(#a.sqrt()),
                }
            }
        };
        let t = temp_ident(id);
        statements.extend(quote!(let #t = #expr;));
    }
    Block { statements, ops, used_vars }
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
}
