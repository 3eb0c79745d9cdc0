//! The scalar the network passes are generic over: `f64` for values, [`Dual`] for one
//! forward-mode derivative pass (the Jacobian of a velocity field that itself contains grad V_L).

use std::ops::{Add, Div, Mul, Neg, Sub};

/// A real number with the few operations the network passes need.
pub trait Real:
    Copy
    + std::fmt::Debug
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + Mul<f64, Output = Self>
    + Add<f64, Output = Self>
{
    /// A constant (zero derivative).
    fn constant(value: f64) -> Self;
    /// The real part.
    fn value(&self) -> f64;
    /// g(self) given g(value) and g'(value) (the chain rule).
    fn chain(self, g: f64, dg: f64) -> Self;
}

impl Real for f64 {
    #[inline(always)]
    fn constant(value: f64) -> Self {
        value
    }
    #[inline(always)]
    fn value(&self) -> f64 {
        *self
    }
    #[inline(always)]
    fn chain(self, g: f64, _dg: f64) -> Self {
        g
    }
}

/// A forward-mode dual number: a value and its derivatives along N input directions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dual<const N: usize> {
    /// The value.
    pub value: f64,
    /// d value / d x_k, k = 0..N.
    pub tangent: [f64; N],
}

impl<const N: usize> Dual<N> {
    /// The k-th input variable (tangent e_k); `None` when k >= N (there is no such direction).
    pub fn variable(value: f64, k: usize) -> Option<Self> {
        let mut tangent = [0.0; N];
        *tangent.get_mut(k)? = 1.0;
        Some(Self { value, tangent })
    }

    /// The N input variables x_0..x_{N-1}, each with its unit tangent.
    pub fn variables(values: &[f64; N]) -> [Self; N] {
        std::array::from_fn(|k| {
            let mut tangent = [0.0; N];
            tangent[k] = 1.0;
            Self {
                value: values[k],
                tangent,
            }
        })
    }
}

impl<const N: usize> Real for Dual<N> {
    #[inline(always)]
    fn constant(value: f64) -> Self {
        Self {
            value,
            tangent: [0.0; N],
        }
    }
    #[inline(always)]
    fn value(&self) -> f64 {
        self.value
    }
    #[inline(always)]
    fn chain(self, g: f64, dg: f64) -> Self {
        Self {
            value: g,
            tangent: self.tangent.map(|t| dg * t),
        }
    }
}

impl<const N: usize> Add for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        let mut tangent = self.tangent;
        for (t, u) in tangent.iter_mut().zip(o.tangent) {
            *t += u;
        }
        Self {
            value: self.value + o.value,
            tangent,
        }
    }
}

impl<const N: usize> Sub for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        self + (-o)
    }
}

impl<const N: usize> Neg for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Self {
            value: -self.value,
            tangent: self.tangent.map(|t| -t),
        }
    }
}

impl<const N: usize> Mul for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        let mut tangent = [0.0; N];
        for (k, t) in tangent.iter_mut().enumerate() {
            *t = self.tangent[k] * o.value + self.value * o.tangent[k];
        }
        Self {
            value: self.value * o.value,
            tangent,
        }
    }
}

impl<const N: usize> Div for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        let inv = 1.0 / o.value;
        let value = self.value * inv;
        let mut tangent = [0.0; N];
        for (k, t) in tangent.iter_mut().enumerate() {
            *t = (self.tangent[k] - value * o.tangent[k]) * inv;
        }
        Self { value, tangent }
    }
}

impl<const N: usize> Mul<f64> for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, c: f64) -> Self {
        Self {
            value: self.value * c,
            tangent: self.tangent.map(|t| t * c),
        }
    }
}

impl<const N: usize> Add<f64> for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn add(self, c: f64) -> Self {
        Self {
            value: self.value + c,
            tangent: self.tangent,
        }
    }
}
