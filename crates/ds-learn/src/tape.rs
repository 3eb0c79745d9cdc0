//! A small reverse-mode automatic differentiation tape over nalgebra matrices, for training the
//! Neural ODE and value networks (issue "Neural ODE", ARCHITECTURE.md "Training stack").
//!
//! A batch is a matrix with one sample per column. The tape is first-order only: where a loss
//! needs an input gradient (grad V_L in the stable Neural ODE), the caller writes that gradient as
//! explicit forward operations (the ICNN's reverse pass, with sigma' as an activation), and the
//! tape differentiates through it. Every op's backward rule is checked against central finite
//! differences in this crate's tests.

use nalgebra::DMatrix;

/// A handle to a value on the tape.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Var(usize);

impl Var {
    /// Its position on the tape (the index into [`Tape::gradients`]).
    pub fn index(self) -> usize {
        self.0
    }
}

/// Element-wise functions with their derivative.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Map {
    /// tanh(z).
    Tanh,
    /// 1 - tanh(z)^2.
    TanhSlope,
    /// ln(1 + e^z).
    Softplus,
    /// 1 / (1 + e^-z), the slope of softplus.
    Sigmoid,
    /// max(z, 0).
    Relu,
    /// The smoothed ReLU of width d (`ds_models::neural::smooth_relu`).
    SmoothRelu(f64),
    /// Its slope.
    SmoothReluSlope(f64),
    /// cos(z) (random-Fourier features of the latent DS's coupling layers).
    Cos,
    /// sin(z).
    Sin,
    /// e^z.
    Exp,
    /// sqrt(z), for z > 0.
    Sqrt,
}

impl Map {
    /// (m(z), m'(z)).
    fn eval(self, z: f64) -> (f64, f64) {
        use ds_models::neural::{smooth_relu, Activation};
        match self {
            Map::Tanh => {
                let (v, d, _) = Activation::Tanh.eval(z);
                (v, d)
            }
            Map::TanhSlope => {
                let (_, d, dd) = Activation::Tanh.eval(z);
                (d, dd)
            }
            Map::Softplus => {
                let (v, d, _) = Activation::Softplus.eval(z);
                (v, d)
            }
            Map::Sigmoid => {
                let (_, d, dd) = Activation::Softplus.eval(z);
                (d, dd)
            }
            Map::Relu => {
                if z > 0.0 {
                    (z, 1.0)
                } else {
                    (0.0, 0.0)
                }
            }
            Map::SmoothRelu(d) => {
                let (v, s, _) = smooth_relu(z, d);
                (v, s)
            }
            Map::SmoothReluSlope(d) => {
                let (_, s, ss) = smooth_relu(z, d);
                (s, ss)
            }
            Map::Cos => (z.cos(), -z.sin()),
            Map::Sin => (z.sin(), z.cos()),
            Map::Exp => {
                let e = z.exp();
                (e, e)
            }
            Map::Sqrt => {
                let r = z.sqrt();
                (r, 0.5 / r)
            }
        }
    }
}

#[derive(Clone, Debug)]
enum Op {
    Leaf,
    /// a b.
    MatMul(Var, Var),
    /// a^T b.
    MatMulTransposed(Var, Var),
    Add(Var, Var),
    Sub(Var, Var),
    /// Element-wise product.
    Mul(Var, Var),
    /// Element-wise quotient.
    Div(Var, Var),
    /// a + b with b a column broadcast over a's columns.
    AddColumn(Var, Var),
    /// a with each row multiplied element-wise by the row vector b (1 x n).
    MulRow(Var, Var),
    Scale(Var, f64),
    Offset(Var),
    Map(Var, Map),
    /// Column sums: 1 x n.
    SumRows(Var),
    /// Sum of all entries: 1 x 1.
    Sum(Var),
}

/// The tape: values in creation order, each with the op that made it.
#[derive(Debug, Default)]
pub struct Tape {
    values: Vec<DMatrix<f64>>,
    ops: Vec<Op>,
}

impl Tape {
    /// An empty tape.
    pub fn new() -> Self {
        Self::default()
    }

    fn push(&mut self, value: DMatrix<f64>, op: Op) -> Var {
        self.values.push(value);
        self.ops.push(op);
        Var(self.values.len() - 1)
    }

    /// A leaf: a parameter or an input.
    pub fn leaf(&mut self, value: DMatrix<f64>) -> Var {
        self.push(value, Op::Leaf)
    }

    /// The value of a variable.
    pub fn value(&self, v: Var) -> &DMatrix<f64> {
        &self.values[v.0]
    }

    /// a b.
    pub fn matmul(&mut self, a: Var, b: Var) -> Var {
        let v = &self.values[a.0] * &self.values[b.0];
        self.push(v, Op::MatMul(a, b))
    }

    /// a^T b.
    pub fn matmul_transposed(&mut self, a: Var, b: Var) -> Var {
        let v = self.values[a.0].tr_mul(&self.values[b.0]);
        self.push(v, Op::MatMulTransposed(a, b))
    }

    /// a + b.
    pub fn add(&mut self, a: Var, b: Var) -> Var {
        let v = &self.values[a.0] + &self.values[b.0];
        self.push(v, Op::Add(a, b))
    }

    /// a - b.
    pub fn sub(&mut self, a: Var, b: Var) -> Var {
        let v = &self.values[a.0] - &self.values[b.0];
        self.push(v, Op::Sub(a, b))
    }

    /// a .* b.
    pub fn mul(&mut self, a: Var, b: Var) -> Var {
        let v = self.values[a.0].component_mul(&self.values[b.0]);
        self.push(v, Op::Mul(a, b))
    }

    /// a ./ b.
    pub fn div(&mut self, a: Var, b: Var) -> Var {
        let v = self.values[a.0].component_div(&self.values[b.0]);
        self.push(v, Op::Div(a, b))
    }

    /// a + b 1^T: the column b added to every column of a.
    pub fn add_column(&mut self, a: Var, b: Var) -> Var {
        let mut v = self.values[a.0].clone();
        let col = &self.values[b.0];
        for mut c in v.column_iter_mut() {
            c += col;
        }
        self.push(v, Op::AddColumn(a, b))
    }

    /// Each row of a multiplied element-wise by the row b.
    pub fn mul_row(&mut self, a: Var, b: Var) -> Var {
        let mut v = self.values[a.0].clone();
        let row = &self.values[b.0];
        for mut r in v.row_iter_mut() {
            r.component_mul_assign(row);
        }
        self.push(v, Op::MulRow(a, b))
    }

    /// c a.
    pub fn scale(&mut self, a: Var, c: f64) -> Var {
        let v = &self.values[a.0] * c;
        self.push(v, Op::Scale(a, c))
    }

    /// a + c (every entry).
    pub fn offset(&mut self, a: Var, c: f64) -> Var {
        let v = self.values[a.0].add_scalar(c);
        self.push(v, Op::Offset(a))
    }

    /// m(a) element-wise.
    pub fn map(&mut self, a: Var, m: Map) -> Var {
        let v = self.values[a.0].map(|z| m.eval(z).0);
        self.push(v, Op::Map(a, m))
    }

    /// The column sums (1 x n).
    pub fn sum_rows(&mut self, a: Var) -> Var {
        let v = self.values[a.0].row_sum();
        let v = DMatrix::from_row_slice(1, v.len(), v.as_slice());
        self.push(v, Op::SumRows(a))
    }

    /// The sum of all entries (1 x 1).
    pub fn sum(&mut self, a: Var) -> Var {
        let v = DMatrix::from_element(1, 1, self.values[a.0].sum());
        self.push(v, Op::Sum(a))
    }

    /// d output / d v for every variable, output a 1 x 1 variable. Entries of variables that the
    /// output does not depend on are zero.
    pub fn gradients(&self, output: Var) -> Vec<DMatrix<f64>> {
        let mut adj: Vec<Option<DMatrix<f64>>> = vec![None; self.values.len()];
        adj[output.0] = Some(DMatrix::from_element(1, 1, 1.0));
        fn acc(adj: &mut [Option<DMatrix<f64>>], v: Var, g: DMatrix<f64>) {
            match &mut adj[v.0] {
                Some(a) => *a += g,
                slot => *slot = Some(g),
            }
        }
        for i in (0..=output.0).rev() {
            let Some(g) = adj[i].take() else { continue };
            let val = |v: Var| &self.values[v.0];
            match &self.ops[i] {
                Op::Leaf => {
                    adj[i] = Some(g);
                    continue;
                }
                Op::MatMul(a, b) => {
                    acc(&mut adj, *a, &g * val(*b).transpose());
                    acc(&mut adj, *b, val(*a).tr_mul(&g));
                }
                Op::MatMulTransposed(a, b) => {
                    // c = a^T b: da = b g^T, db = a g.
                    acc(&mut adj, *a, val(*b) * g.transpose());
                    acc(&mut adj, *b, val(*a) * &g);
                }
                Op::Add(a, b) => {
                    acc(&mut adj, *a, g.clone());
                    acc(&mut adj, *b, g);
                }
                Op::Sub(a, b) => {
                    acc(&mut adj, *a, g.clone());
                    acc(&mut adj, *b, -g);
                }
                Op::Mul(a, b) => {
                    acc(&mut adj, *a, g.component_mul(val(*b)));
                    acc(&mut adj, *b, g.component_mul(val(*a)));
                }
                Op::Div(a, b) => {
                    let q = &self.values[i];
                    let gb = -g.component_mul(q).component_div(val(*b));
                    acc(&mut adj, *a, g.component_div(val(*b)));
                    acc(&mut adj, *b, gb);
                }
                Op::AddColumn(a, b) => {
                    let col = g.column_sum();
                    acc(&mut adj, *a, g);
                    acc(
                        &mut adj,
                        *b,
                        DMatrix::from_column_slice(col.len(), 1, col.as_slice()),
                    );
                }
                Op::MulRow(a, b) => {
                    let mut ga = g.clone();
                    for mut r in ga.row_iter_mut() {
                        r.component_mul_assign(val(*b));
                    }
                    let gb = g.component_mul(val(*a)).row_sum();
                    acc(&mut adj, *a, ga);
                    acc(
                        &mut adj,
                        *b,
                        DMatrix::from_row_slice(1, gb.len(), gb.as_slice()),
                    );
                }
                Op::Scale(a, c) => acc(&mut adj, *a, g * *c),
                Op::Offset(a) => acc(&mut adj, *a, g),
                Op::Map(a, m) => {
                    let d = val(*a).map(|z| m.eval(z).1);
                    acc(&mut adj, *a, g.component_mul(&d));
                }
                Op::SumRows(a) => {
                    let (r, c) = val(*a).shape();
                    acc(&mut adj, *a, DMatrix::from_fn(r, c, |_, j| g[(0, j)]));
                }
                Op::Sum(a) => {
                    let (r, c) = val(*a).shape();
                    acc(&mut adj, *a, DMatrix::from_element(r, c, g[(0, 0)]));
                }
            }
        }
        adj.into_iter()
            .zip(&self.values)
            .map(|(a, v)| a.unwrap_or_else(|| DMatrix::zeros(v.nrows(), v.ncols())))
            .collect()
    }
}
