//! Symbolic differentiation over the [`Graph`] (forward mode, one sweep per variable).
//!
//! Derivatives are built with the graph's own constructors, so they are simplified and shared
//! like any other expression; a derivative that is structurally zero stays the constant 0: the
//! emitter computes nothing for it and writes the literal `0.0` into the Jacobian.

use crate::expr::{Func, Graph, Id, Node};

/// `d outputs[i] / d wrt[j]` for every pair: a `outputs.len() x wrt.len()` table of nodes.
///
/// `wrt` must be variable nodes.
pub fn jacobian(g: &mut Graph, outputs: &[Id], wrt: &[Id]) -> Vec<Vec<Id>> {
    let order = g.reachable(outputs);
    let mut table = vec![Vec::with_capacity(wrt.len()); outputs.len()];
    for &v in wrt {
        assert!(matches!(g.node(v), Node::Var(_)), "differentiate with respect to variables only");
        let d = derivative_sweep(g, &order, v);
        for (row, &o) in table.iter_mut().zip(outputs) {
            row.push(d[o.0 as usize].expect("output reached by the sweep"));
        }
    }
    table
}

/// One forward sweep: the derivative of every node in `order` with respect to `v`.
fn derivative_sweep(g: &mut Graph, order: &[Id], v: Id) -> Vec<Option<Id>> {
    let mut d: Vec<Option<Id>> = vec![None; g.len()];
    let zero = g.constant(0.0);
    let one = g.constant(1.0);
    for &id in order {
        let dv = |d: &Vec<Option<Id>>, a: Id| d[a.0 as usize].expect("operands precede users");
        let out = match g.node(id) {
            Node::Const(_) => zero,
            Node::Var(_) => {
                if id == v {
                    one
                } else {
                    zero
                }
            }
            Node::Add(a, b) => {
                let (da, db) = (dv(&d, a), dv(&d, b));
                g.add(da, db)
            }
            Node::Mul(a, b) => {
                let (da, db) = (dv(&d, a), dv(&d, b));
                let t1 = g.mul(da, b);
                let t2 = g.mul(a, db);
                g.add(t1, t2)
            }
            Node::Neg(a) => {
                let da = dv(&d, a);
                g.neg(da)
            }
            Node::Div(a, b) => {
                // (a/b)' = (a' - (a/b) b') / b
                let (da, db) = (dv(&d, a), dv(&d, b));
                let t = g.mul(id, db);
                let num = g.sub(da, t);
                g.div(num, b)
            }
            Node::Powi(a, n) => {
                let da = dv(&d, a);
                let p = g.powi(a, n - 1);
                let c = g.constant(n as f64);
                let cp = g.mul(c, p);
                g.mul(cp, da)
            }
            Node::Call(f, a) => {
                let da = dv(&d, a);
                let local = match f {
                    Func::Sin => g.cos(a),
                    Func::Cos => {
                        let s = g.sin(a);
                        g.neg(s)
                    }
                    Func::Tan => {
                        // 1 + tan^2
                        let t2 = g.powi(id, 2);
                        g.add(one, t2)
                    }
                    Func::Sqrt => {
                        // 1 / (2 sqrt(a))
                        let two = g.constant(2.0);
                        let den = g.mul(two, id);
                        g.div(one, den)
                    }
                };
                g.mul(local, da)
            }
        };
        if d.len() <= id.0 as usize {
            d.resize(id.0 as usize + 1, None);
        }
        d[id.0 as usize] = Some(out);
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_match_finite_differences() {
        let mut g = Graph::new();
        let (x, y) = (g.var("x"), g.var("y"));
        let s = g.sin(x);
        let xy = g.mul(x, y);
        let r = g.sqrt(xy);
        let t = g.tan(y);
        let q = g.div(s, t);
        let p = g.powi(r, 3);
        let c = g.cos(p);
        let f = g.add(q, c);
        let jac = jacobian(&mut g, &[f], &[x, y]);
        let at = [0.7, 0.4];
        let grad = g.eval(&at, &jac[0]);
        for j in 0..2 {
            let h = 1e-6;
            let (mut lo, mut hi) = (at, at);
            lo[j] -= h;
            hi[j] += h;
            let fd = (g.eval(&hi, &[f])[0] - g.eval(&lo, &[f])[0]) / (2.0 * h);
            assert!((fd - grad[j]).abs() < 1e-8, "d/d{j}: {fd} vs {}", grad[j]);
        }
    }

    #[test]
    fn structural_zeros_stay_zero() {
        let mut g = Graph::new();
        let (x, y) = (g.var("x"), g.var("y"));
        let f = g.sin(x);
        let two = g.constant(2.0);
        let lin = g.mul(two, y);
        let jac = jacobian(&mut g, &[f, lin], &[x, y]);
        assert_eq!(g.as_const(jac[0][1]), Some(0.0));
        assert_eq!(g.as_const(jac[1][0]), Some(0.0));
        assert_eq!(g.as_const(jac[1][1]), Some(2.0));
        assert_eq!(g.as_const(jac[0][0]), None);
    }
}
