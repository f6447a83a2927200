//! The model as data: the RK4 graph and its Jacobian graph lowered to instruction tapes, for the
//! interpreted baseline (`windmpc::reference::interpreted`), which evaluates them with a small
//! virtual machine at run time instead of running generated code: what a CasADi user without
//! code generation gets (an SX function is a flat list of such instructions).
//!
//! The instruction set is not defined here: [`Op`], [`Instr`] and the tape layout are
//! `windmpc_model::tape`'s, shared with the runtime's machine. A [`LoweredTape`] works on one
//! array of slots: the inputs first (`x` 9, `u` 4, `wind`, `mass`, `drag_area`, `air_density`,
//! `disturbance_n/e/d`, `rotor_drag_x/y/z`, the graph's variable order), then the constants the tape reads, then the work slots. Lowering
//! keeps the graph's operations as they are, with one rewrite the emitted code makes too
//! (`a + (-b)` is `a - b`, so a negation read only there is not computed), drops what the outputs
//! do not need, and reuses a work slot once its value has been read for the last time (as
//! CasADi's work vector does). The outputs are slots; an output that is a constant or an input is
//! that slot.
//!
//! [`emit`] writes both tapes (`DYNAMICS`: `F(x, u, w)`; `DYNAMICS_JAC`: `F`, then `A = dF/dx`
//! row by row, then `B = dF/du` row by row) and their input names as a Rust file of `static`
//! data naming `windmpc_model::tape::{Instr, Op, Tape}`: `mpc-generated/build.rs` writes it to
//! `OUT_DIR/model_tape.rs` and `mpc_generated::tape` includes it, so the runtime reads the tapes
//! without linking the generator. [`LoweredTape::eval`] is the reference evaluation the tests
//! hold the data against.

use crate::diff::jacobian;
use crate::expr::{Func, Graph, Id, Node};
use crate::model::{Model, NU, NX};
use crate::quadrotor::DiscreteModel;
use proc_macro2::{Literal, TokenStream};
use quote::quote;
use windmpc_model::tape::{Instr, Op, Tape};

/// A lowered expression, owned: the data of a [`Tape`] ([`LoweredTape::tape`] is the view).
#[derive(Debug, Clone, PartialEq)]
pub struct LoweredTape {
    /// Slots `0..inputs` hold the graph's variables, in declaration order.
    pub inputs: usize,
    /// Slots `inputs..inputs + constants.len()` hold these values.
    pub constants: Vec<f64>,
    /// Total slots (inputs, constants, work).
    pub slots: usize,
    /// The instructions, in evaluation order.
    pub code: Vec<Instr>,
    /// Slot of each output.
    pub outputs: Vec<u32>,
}

/// A node as the tape computes it: the operation and its operand nodes.
fn lowered(g: &Graph, node: Node) -> Option<(Op, Id, Option<Id>)> {
    Some(match node {
        Node::Const(_) | Node::Var(_) => return None,
        Node::Add(a, b) => match (g.node(a), g.node(b)) {
            (_, Node::Neg(nb)) => (Op::Sub, a, Some(nb)),
            (Node::Neg(na), _) => (Op::Sub, b, Some(na)),
            _ => (Op::Add, a, Some(b)),
        },
        Node::Mul(a, b) => (Op::Mul, a, Some(b)),
        Node::Div(a, b) => (Op::Div, a, Some(b)),
        Node::Neg(a) => (Op::Neg, a, None),
        Node::Powi(a, n) => (Op::Powi(n), a, None),
        Node::Call(f, a) => {
            let op = match f {
                Func::Sin => Op::Sin,
                Func::Cos => Op::Cos,
                Func::Tan => Op::Tan,
                Func::Sqrt => Op::Sqrt,
            };
            (op, a, None)
        }
    })
}

impl LoweredTape {
    /// Lowers the nodes `outputs` need to a tape.
    pub fn lower(g: &Graph, outputs: &[Id]) -> LoweredTape {
        let n = g.len();
        // Live nodes: reachable from the outputs through the lowered operands.
        let mut live = vec![false; n];
        let mut stack: Vec<Id> = outputs.to_vec();
        while let Some(id) = stack.pop() {
            if std::mem::replace(&mut live[id.0 as usize], true) {
                continue;
            }
            if let Some((_, a, b)) = lowered(g, g.node(id)) {
                stack.push(a);
                stack.extend(b);
            }
        }
        let inputs = g.var_count();
        let mut slot: Vec<Option<u32>> = vec![None; n];
        let mut constants = Vec::new();
        for (i, node) in g.nodes().iter().enumerate() {
            match *node {
                Node::Var(v) => slot[i] = Some(v),
                Node::Const(bits) if live[i] => {
                    slot[i] = Some((inputs + constants.len()) as u32);
                    constants.push(f64::from_bits(bits));
                }
                _ => {}
            }
        }
        // Last reader of each work value (outputs are read at the end).
        let order: Vec<usize> = (0..n).filter(|&i| live[i] && lowered(g, g.nodes()[i]).is_some()).collect();
        let mut last_use = vec![0usize; n];
        for (pos, &i) in order.iter().enumerate() {
            let (_, a, b) = lowered(g, g.nodes()[i]).expect("work node");
            for operand in std::iter::once(a).chain(b) {
                last_use[operand.0 as usize] = pos;
            }
        }
        for o in outputs {
            last_use[o.0 as usize] = usize::MAX;
        }
        let first_work = inputs + constants.len();
        let mut free: Vec<u32> = Vec::new();
        let mut slots = first_work;
        let mut code = Vec::with_capacity(order.len());
        for (pos, &i) in order.iter().enumerate() {
            let (op, a, b) = lowered(g, g.nodes()[i]).expect("work node");
            let slot_of = |id: Id| slot[id.0 as usize].expect("operands precede their users");
            let (sa, sb) = (slot_of(a), b.map_or(0, slot_of));
            // Operands read here for the last time give their work slots back first, so the
            // result may take one of them (the machine reads before it writes).
            for operand in std::iter::once(a).chain(b) {
                let s = slot_of(operand);
                if last_use[operand.0 as usize] == pos && s as usize >= first_work && !free.contains(&s) {
                    free.push(s);
                }
            }
            let dst = free.pop().unwrap_or_else(|| {
                slots += 1;
                (slots - 1) as u32
            });
            slot[i] = Some(dst);
            code.push(Instr(op, dst, sa, sb));
        }
        let outputs = outputs.iter().map(|o| slot[o.0 as usize].expect("outputs are lowered")).collect();
        LoweredTape { inputs, constants, slots, code, outputs }
    }

    /// The tape as the interpreters see it.
    pub fn tape(&self) -> Tape<'_> {
        Tape {
            inputs: self.inputs,
            slots: self.slots,
            constants: &self.constants,
            code: &self.code,
            outputs: &self.outputs,
        }
    }

    /// Evaluates the tape for `inputs` (the reference the emitted data is checked against).
    pub fn eval(&self, inputs: &[f64]) -> Vec<f64> {
        self.tape().eval(inputs)
    }

    fn tokens(&self) -> TokenStream {
        let lit = |v: usize| Literal::usize_unsuffixed(v);
        let (inputs, slots) = (lit(self.inputs), lit(self.slots));
        let constants = self.constants.iter().map(|&c| crate::emit::f64_literal(c));
        let code = self.code.iter().map(|&Instr(op, dst, a, b)| {
            let op = match op {
                Op::Add => quote!(Op::Add),
                Op::Sub => quote!(Op::Sub),
                Op::Mul => quote!(Op::Mul),
                Op::Div => quote!(Op::Div),
                Op::Neg => quote!(Op::Neg),
                Op::Powi(n) => {
                    let n = Literal::i32_unsuffixed(n);
                    quote!(Op::Powi(#n))
                }
                Op::Sin => quote!(Op::Sin),
                Op::Cos => quote!(Op::Cos),
                Op::Tan => quote!(Op::Tan),
                Op::Sqrt => quote!(Op::Sqrt),
            };
            let (d, a, b) = (Literal::u32_unsuffixed(dst), Literal::u32_unsuffixed(a), Literal::u32_unsuffixed(b));
            quote!(Instr(#op, #d, #a, #b))
        });
        let outputs = self.outputs.iter().map(|&o| Literal::u32_unsuffixed(o));
        quote! {
            Tape {
                inputs: #inputs,
                slots: #slots,
                constants: &[#(#constants),*],
                code: &[#(#code),*],
                outputs: &[#(#outputs),*],
            }
        }
    }
}

/// The two tapes of a model: `F` alone, and `F` with its Jacobians.
#[derive(Debug, Clone)]
pub struct ModelTapes {
    /// Outputs: `F` (NX).
    pub dynamics: LoweredTape,
    /// Outputs: `F` (NX), `A` row-major (NX x NX), `B` row-major (NX x NU).
    pub dynamics_jac: LoweredTape,
    /// The graph's variable names, in slot order.
    pub input_names: Vec<String>,
}

/// Lowers `model`'s RK4 step and its symbolic Jacobians (the graphs the generated code is
/// emitted from).
pub fn model_tapes(model: &Model) -> ModelTapes {
    let mut dm = DiscreteModel::build(model);
    let wrt: Vec<Id> = dm.sym.x.iter().chain(dm.sym.u.iter()).copied().collect();
    let jac = jacobian(&mut dm.graph, &dm.next, &wrt);
    let mut outputs: Vec<Id> = dm.next.to_vec();
    outputs.extend(jac.iter().flat_map(|row| row[..NX].iter().copied()));
    outputs.extend(jac.iter().flat_map(|row| row[NX..NX + NU].iter().copied()));
    let input_names = (0..dm.graph.var_count() as u32).map(|v| dm.graph.var_name(v).to_string()).collect();
    ModelTapes {
        dynamics: LoweredTape::lower(&dm.graph, &dm.next),
        dynamics_jac: LoweredTape::lower(&dm.graph, &outputs),
        input_names,
    }
}

/// The Rust file of `static` tape data for `mpc_generated::tape`: the input names and both
/// tapes, over the instruction set of `windmpc_model::tape`.
pub fn emit(tapes: &ModelTapes, model_label: &str) -> String {
    let (dynamics, dynamics_jac) = (tapes.dynamics.tokens(), tapes.dynamics_jac.tokens());
    let names = &tapes.input_names;
    let n_inputs = Literal::usize_unsuffixed(names.len());
    let doc_f = format!(" `F(x, u, w)`, the next state: {} outputs.", tapes.dynamics.outputs.len());
    let doc_jac =
        format!(" `F`, then `A = dF/dx` and `B = dF/du` row-major: {} outputs.", tapes.dynamics_jac.outputs.len());
    let file = quote! {
        use windmpc_model::tape::{Instr, Op, Tape};
        /// The tapes' inputs, in slot order.
        pub const INPUTS: [&str; #n_inputs] = [#(#names),*];
        #[doc = #doc_f]
        pub static DYNAMICS: Tape<'static> = #dynamics;
        #[doc = #doc_jac]
        pub static DYNAMICS_JAC: Tape<'static> = #dynamics_jac;
    };
    let file: syn::File = syn::parse2(file).expect("the tape emitter emits valid Rust");
    format!(
        "// @generated by mpc-codegen {} (tape) from {model_label}. Do not edit.\n\n{}",
        crate::generate::GENERATOR_VERSION,
        prettyplease::unparse(&file)
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::quadrotor::DiscreteModel;
    use std::path::Path;

    fn default_model() -> Model {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../models/s500.toml")).unwrap();
        Model::parse(&text, Path::new("models/s500.toml")).unwrap()
    }

    const P: windmpc_model::Params = windmpc_model::Params {
        mass: 2.1,
        drag_area: 0.05,
        air_density: 1.2,
        disturbance: [0.3, -0.2, 0.5],
        rotor_drag: [0.25, 0.3, 0.9],
    };

    #[test]
    fn tape_equals_the_graph_interpreter_bit_for_bit() {
        let model = default_model();
        let mut dm = DiscreteModel::build(&model);
        let wrt: Vec<Id> = dm.sym.x.iter().chain(dm.sym.u.iter()).copied().collect();
        let jac = jacobian(&mut dm.graph, &dm.next, &wrt);
        let mut outputs: Vec<Id> = dm.next.to_vec();
        outputs.extend(jac.iter().flat_map(|row| row.iter().copied()));
        let tape = LoweredTape::lower(&dm.graph, &outputs);
        for k in 0..20 {
            let t = k as f64 * 0.37;
            let x = std::array::from_fn(|i| (t + i as f64).sin() * 0.5);
            let u = [20.0 + t.cos(), 0.3 * t.sin(), -0.2, 0.1 * t];
            let vars = DiscreteModel::var_values(&x, &u, 5.0 + t, &P);
            let want = dm.graph.eval(&vars, &outputs);
            let got = tape.eval(&vars);
            for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                assert_eq!(g.to_bits(), w.to_bits(), "output {i}: {g} vs {w}");
            }
        }
    }

    #[test]
    fn lowering_absorbs_negations_and_reuses_work_slots() {
        let mut g = Graph::new();
        let (x, y) = (g.var("x"), g.var("y"));
        let ny = g.neg(y);
        let d = g.add(x, ny);
        let s = g.sin(d);
        let c = g.cos(d);
        let out = g.mul(s, c);
        let tape = LoweredTape::lower(&g, &[out]);
        let ops: Vec<Op> = tape.code.iter().map(|&Instr(op, ..)| op).collect();
        assert_eq!(ops, [Op::Sub, Op::Sin, Op::Cos, Op::Mul], "no Neg computed");
        // d dies at cos, sin and cos die at the product: 3 work slots at most, 2 needed.
        assert_eq!(tape.slots, 2 + 2);
        let v = tape.eval(&[0.9, 0.2]);
        let d = 0.9f64 - 0.2;
        assert_eq!(v[0], d.sin() * d.cos());
    }

    #[test]
    fn emitted_file_parses_and_names_both_tapes() {
        let tapes = model_tapes(&default_model());
        assert_eq!(tapes.dynamics.outputs.len(), NX);
        assert_eq!(tapes.dynamics_jac.outputs.len(), NX + NX * NX + NX * NU);
        assert!(tapes.dynamics.code.len() < tapes.dynamics_jac.code.len());
        let text = emit(&tapes, "models/s500.toml");
        assert!(text.starts_with("// @generated by mpc-codegen "));
        assert!(
            text.contains("pub static DYNAMICS: Tape<'static>")
                && text.contains("pub static DYNAMICS_JAC: Tape<'static>")
        );
        assert!(!text.contains("enum Op") && !text.contains("struct"), "the emitted file holds data only");
    }
}
