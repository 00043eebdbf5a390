//! The three products of a linear layer's training step on row-major buffers, with PyTorch's
//! (out, in) weight read in place by stride: the forward `x W^T`, the input gradient `dy W` and
//! the weight gradient `dy^T x`, plus the strided product attention needs. Every product runs
//! on the calling thread: the step splits its batch across threads instead (see
//! [`super::step`]), which keeps each core on its own data without a barrier per layer.

use gemm::{gemm, Parallelism};

/// A read-only matrix operand: `rows x cols`, element (i, j) at `i * rs + j * cs`.
#[derive(Clone, Copy)]
pub struct Operand<'a> {
    data: &'a [f32],
    rs: usize,
    cs: usize,
}

impl<'a> Operand<'a> {
    /// Row-major with `ld` elements between rows.
    pub fn rows(data: &'a [f32], ld: usize) -> Self {
        Operand {
            data,
            rs: ld,
            cs: 1,
        }
    }

    /// The transpose of a row-major matrix with `ld` elements between its rows.
    pub fn transposed(data: &'a [f32], ld: usize) -> Self {
        Operand {
            data,
            rs: 1,
            cs: ld,
        }
    }

    /// The last element (i, j) of a `rows x cols` view must lie inside the slice.
    fn check(&self, rows: usize, cols: usize, what: &str) {
        if rows > 0 && cols > 0 {
            let last = (rows - 1) * self.rs + (cols - 1) * self.cs;
            assert!(
                last < self.data.len(),
                "{what}: a {rows}x{cols} view overruns {}",
                self.data.len()
            );
        }
    }
}

/// `dst (m x n, row stride ld) = alpha * a (m x k) b (k x n)`, or `+=` with `acc`.
#[allow(clippy::too_many_arguments)]
pub fn product(
    dst: &mut [f32],
    ld: usize,
    (m, n, k): (usize, usize, usize),
    a: Operand,
    b: Operand,
    alpha: f32,
    acc: bool,
) {
    if m == 0 || n == 0 {
        return;
    }
    assert!(
        n <= ld && (m - 1) * ld + n <= dst.len(),
        "product: destination too small"
    );
    if k == 0 {
        if !acc {
            for r in 0..m {
                dst[r * ld..r * ld + n].fill(0.0);
            }
        }
        return;
    }
    a.check(m, k, "product lhs");
    b.check(k, n, "product rhs");
    // SAFETY: all three views lie inside their slices (checked above); dst is borrowed mutably
    // and so aliases neither operand.
    unsafe {
        gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            ld as isize,
            acc,
            a.data.as_ptr(),
            a.cs as isize,
            a.rs as isize,
            b.data.as_ptr(),
            b.cs as isize,
            b.rs as isize,
            1.0,
            alpha,
            false,
            false,
            false,
            Parallelism::None,
        )
    }
}

/// `y (n, out) = x (n, in) W^T` (or `+=` with `acc`), W in PyTorch's (out, in) layout.
pub fn forward(
    y: &mut [f32],
    x: &[f32],
    w: &[f32],
    (n, inp, out): (usize, usize, usize),
    acc: bool,
) {
    product(
        y,
        out,
        (n, out, inp),
        Operand::rows(x, inp),
        Operand::transposed(w, inp),
        1.0,
        acc,
    );
}

/// `dx (n, in) (+)= dy (n, out) W`.
pub fn input_grad(
    dx: &mut [f32],
    dy: &[f32],
    w: &[f32],
    (n, inp, out): (usize, usize, usize),
    acc: bool,
) {
    product(
        dx,
        inp,
        (n, inp, out),
        Operand::rows(dy, out),
        Operand::rows(w, inp),
        1.0,
        acc,
    );
}

/// `dw (out, in) += dy^T (out, n) x (n, in)`.
pub fn weight_grad(dw: &mut [f32], dy: &[f32], x: &[f32], (n, inp, out): (usize, usize, usize)) {
    product(
        dw,
        inp,
        (out, inp, n),
        Operand::transposed(dy, out),
        Operand::rows(x, inp),
        1.0,
        true,
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_three_products_match_the_naive_ones() {
        let (n, inp, out) = (7, 5, 3);
        let x: Vec<f32> = (0..n * inp).map(|i| (i as f32 * 0.37).sin()).collect();
        let w: Vec<f32> = (0..out * inp).map(|i| (i as f32 * 0.11).cos()).collect();
        let dy: Vec<f32> = (0..n * out).map(|i| (i as f32 * 0.53).sin()).collect();
        let mut y = vec![9f32; n * out];
        forward(&mut y, &x, &w, (n, inp, out), false);
        for r in 0..n {
            for o in 0..out {
                let want: f32 = (0..inp).map(|c| x[r * inp + c] * w[o * inp + c]).sum();
                assert!((y[r * out + o] - want).abs() < 1e-5);
            }
        }
        let mut dx = vec![1f32; n * inp];
        input_grad(&mut dx, &dy, &w, (n, inp, out), true);
        for r in 0..n {
            for c in 0..inp {
                let want: f32 = 1.0
                    + (0..out)
                        .map(|o| dy[r * out + o] * w[o * inp + c])
                        .sum::<f32>();
                assert!((dx[r * inp + c] - want).abs() < 1e-5);
            }
        }
        let mut dw = vec![0.5f32; out * inp];
        weight_grad(&mut dw, &dy, &x, (n, inp, out));
        for o in 0..out {
            for c in 0..inp {
                let want: f32 = 0.5
                    + (0..n)
                        .map(|r| dy[r * out + o] * x[r * inp + c])
                        .sum::<f32>();
                assert!((dw[o * inp + c] - want).abs() < 1e-5);
            }
        }
    }
}
