//! The instruction set in which the generator hands the model's equations to interpreters: the
//! one definition of [`Op`], [`Instr`] and [`Tape`], and of what each operation computes
//! ([`Op::apply`]).
//!
//! `mpc_codegen::tape` lowers the model's RK4 step and its Jacobians to tapes of these
//! instructions and emits them as `static` data (`mpc_generated::tape`: `DYNAMICS`,
//! `DYNAMICS_JAC`, `INPUTS`); the runtime's virtual machine (`windmpc::reference::interpreted::Vm`)
//! evaluates that data. Both name the types here, so the generator and the interpreter cannot
//! disagree about an instruction, and the generated module holds data only.
//!
//! A tape works on one array of slots: slots `0..inputs` hold the inputs (the graph's variables
//! in declaration order), the next `constants.len()` slots the constants, the rest up to `slots`
//! are work slots. Each instruction reads one or two slots and writes one; an instruction may
//! write a slot it reads (it reads before it writes). The outputs are slots.

// (The tests link std, whose inherent methods win: the import is for the no_std build alone.)
#[cfg(not(any(feature = "std", test)))]
use crate::float::Float;

/// One operation of the virtual machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Op {
    /// `a + b`.
    Add,
    /// `a - b`.
    Sub,
    /// `a * b`.
    Mul,
    /// `a / b`.
    Div,
    /// `-a`.
    Neg,
    /// `a^n`; `n = 2, 3` are evaluated as products (as the generated code does).
    Powi(i32),
    /// `sin(a)`.
    Sin,
    /// `cos(a)`.
    Cos,
    /// `tan(a)`.
    Tan,
    /// `sqrt(a)`.
    Sqrt,
}

impl Op {
    /// The value of the operation on the operands `a` and `b` (`b` ignored by unary
    /// operations): the same floating-point operations as the generated code, so a tape and the
    /// code generated from the same graph agree bit for bit.
    #[inline]
    pub fn apply(self, a: f64, b: f64) -> f64 {
        match self {
            Op::Add => a + b,
            Op::Sub => a - b,
            Op::Mul => a * b,
            Op::Div => a / b,
            Op::Neg => -a,
            Op::Powi(2) => a * a,
            Op::Powi(3) => a * a * a,
            Op::Powi(n) => a.powi(n),
            Op::Sin => a.sin(),
            Op::Cos => a.cos(),
            Op::Tan => a.tan(),
            Op::Sqrt => a.sqrt(),
        }
    }
}

/// `Instr(op, dst, a, b)`: `slots[dst] = op(slots[a], slots[b])` (`b` is 0 and unused for
/// unary operations). A tuple struct, so that an emitted tape of thousands of instructions reads
/// one instruction a line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Instr(pub Op, pub u32, pub u32, pub u32);

/// An instruction tape over one slot array (the layout in the module doc). The generated tapes
/// are `Tape<'static>`; the generator builds the same view over the tapes it has just lowered.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tape<'a> {
    /// Number of input slots.
    pub inputs: usize,
    /// Number of slots in all (inputs, constants, work).
    pub slots: usize,
    /// The values of slots `inputs..inputs + constants.len()`.
    pub constants: &'a [f64],
    /// The instructions, in evaluation order.
    pub code: &'a [Instr],
    /// The slot of each output.
    pub outputs: &'a [u32],
}

impl Tape<'_> {
    /// Evaluates the tape at `inputs` into a fresh slot array and returns the outputs: the
    /// reference evaluation for tests and tools (the runtime's machine reuses one slot array).
    /// Allocates, so it needs `std`.
    #[cfg(feature = "std")]
    pub fn eval(&self, inputs: &[f64]) -> Vec<f64> {
        assert_eq!(inputs.len(), self.inputs, "one value per input");
        let mut w = vec![0.0; self.slots];
        w[..self.inputs].copy_from_slice(inputs);
        w[self.inputs..self.inputs + self.constants.len()].copy_from_slice(self.constants);
        for &Instr(op, dst, a, b) in self.code {
            w[dst as usize] = op.apply(w[a as usize], w[b as usize]);
        }
        self.outputs.iter().map(|&o| w[o as usize]).collect()
    }
}

#[cfg(all(test, feature = "std"))]
mod tests {
    use super::*;

    /// `(x - y) * x^3` and a constant over 2 inputs, 1 constant, 2 work slots; the product
    /// writes a slot it reads.
    #[test]
    fn eval_reads_before_it_writes() {
        let code = [Instr(Op::Sub, 3, 0, 1), Instr(Op::Powi(3), 4, 0, 0), Instr(Op::Mul, 3, 3, 4)];
        let tape = Tape { inputs: 2, slots: 5, constants: &[7.0], code: &code, outputs: &[3, 2] };
        let (x, y) = (1.5f64, 0.25f64);
        assert_eq!(tape.eval(&[x, y]), [(x - y) * (x * x * x), 7.0]);
    }
}
