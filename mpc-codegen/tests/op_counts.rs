//! The operation counts the generator reports are the operations in the code it emits: the
//! emitted text of every model file in `models/` is tokenized and its operators counted, function
//! by function, against `Stats` and the `OPS_*` constants of the same file.
use mpc_codegen::emit::OpCount;
use mpc_codegen::generate::generate;
use mpc_codegen::model::Model;
use proc_macro2::{Delimiter, TokenStream, TokenTree};
use std::path::Path;

/// Floating-point operations in a token stream: binary `+ - * /`, unary `-` on anything but a
/// literal (a negative literal is a constant), and calls of `sin cos tan sqrt powi`.
fn count(tokens: TokenStream) -> OpCount {
    let mut ops = OpCount::default();
    let tokens: Vec<TokenTree> = tokens.into_iter().collect();
    for (i, t) in tokens.iter().enumerate() {
        let prev = i.checked_sub(1).map(|p| &tokens[p]);
        match t {
            TokenTree::Group(g) => ops = ops + count(g.stream()),
            TokenTree::Punct(p) if matches!(p.as_char(), '+' | '*' | '/') => {
                assert!(!matches!(tokens.get(i + 1), Some(TokenTree::Punct(q)) if q.as_char() == '='));
                ops.arithmetic += 1;
            }
            TokenTree::Punct(p) if p.as_char() == '-' => {
                let unary = matches!(prev, None | Some(TokenTree::Punct(_)));
                let literal = matches!(tokens.get(i + 1), Some(TokenTree::Literal(_)));
                if !(unary && literal) {
                    ops.arithmetic += 1;
                }
            }
            TokenTree::Ident(id)
                if matches!(prev, Some(TokenTree::Punct(p)) if p.as_char() == '.')
                    && ["sin", "cos", "tan", "sqrt", "powi"].contains(&id.to_string().as_str()) =>
            {
                ops.calls += 1;
            }
            _ => {}
        }
    }
    ops
}

/// The body of `fn name` in the file, and for a `for` loop body the loop's block (one column).
fn body(file: &TokenStream, name: &str) -> TokenStream {
    let tokens: Vec<TokenTree> = file.clone().into_iter().collect();
    let at = tokens
        .windows(2)
        .position(|w| matches!((&w[0], &w[1]), (TokenTree::Ident(f), TokenTree::Ident(n)) if f == "fn" && n == name))
        .unwrap_or_else(|| panic!("no `fn {name}` in the generated file"));
    let block = tokens[at..]
        .iter()
        .find_map(|t| match t {
            TokenTree::Group(g) if g.delimiter() == Delimiter::Brace => Some(g.stream()),
            _ => None,
        })
        .expect("a function body");
    // `for k in 0..K { ... }`: the loop block holds the per-column operations.
    let inner: Vec<TokenTree> = block.clone().into_iter().collect();
    match inner.first() {
        Some(TokenTree::Ident(f)) if f == "for" => match inner.last() {
            Some(TokenTree::Group(g)) => g.stream(),
            _ => panic!("`fn {name}`: a for loop without a block"),
        },
        _ => block,
    }
}

/// The value of `pub const NAME: usize = V;` in the generated source.
fn constant(source: &str, name: &str) -> usize {
    let key = format!("pub const {name}: usize = ");
    let start = source.find(&key).unwrap_or_else(|| panic!("no {name}")) + key.len();
    source[start..].split(';').next().unwrap().parse().unwrap()
}

#[test]
fn reported_operation_counts_are_the_operators_in_the_emitted_code() {
    let dir = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../models"));
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml") && !p.ends_with("Cargo.toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 2, "models/ holds s500.toml and hexa.toml: {files:?}");
    for path in files {
        let model = Model::load(&path).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let generated = generate(&model, "models/model.toml", &text);
        let source = &generated.source;
        let file: TokenStream = source.parse().unwrap();
        let name = path.display();
        let stats = generated.stats;

        let dynamics = count(body(&file, "dynamics"));
        assert_eq!(dynamics, stats.ops_dynamics, "{name}: dynamics");
        assert_eq!(dynamics.total(), constant(source, "OPS_DYNAMICS"), "{name}: OPS_DYNAMICS");
        let jac = count(body(&file, "dynamics_jac"));
        assert_eq!(jac, stats.ops_jacobian, "{name}: dynamics_jac");
        assert_eq!(jac.total(), constant(source, "OPS_DYNAMICS_JAC"), "{name}: OPS_DYNAMICS_JAC");
        assert!(jac.calls > 0 && jac.arithmetic > dynamics.arithmetic, "{name}: {jac:?} vs {dynamics:?}");

        for (functions, constant_name) in [
            (&["jac_x_mul", "jac_x_mul_vec"][..], "OPS_JAC_X_MUL_VEC"),
            (&["jac_x_t_mul", "jac_x_t_mul_vec"][..], "OPS_JAC_X_T_MUL_VEC"),
            (&["jac_u_mul_vec"][..], "OPS_JAC_U_MUL_VEC"),
            (&["jac_u_t_mul", "jac_u_t_mul_vec"][..], "OPS_JAC_U_T_MUL_VEC"),
        ] {
            let want = constant(source, constant_name);
            assert!(want > 0, "{name}: {constant_name} = 0");
            for f in functions {
                let got = count(body(&file, f));
                assert_eq!((got.total(), got.calls), (want, 0), "{name}: {f} against {constant_name}");
            }
        }
    }
}

/// The counter itself: unary minus on a literal is a constant, on a value an operation.
#[test]
fn the_counter_tells_negative_literals_from_negations() {
    let ops = count("let a = (-0.5) * x - y; let b = -a; let c = b.sqrt() + 2.0; [-c, a / b]".parse().unwrap());
    assert_eq!(ops, OpCount { arithmetic: 6, calls: 1 });
}
