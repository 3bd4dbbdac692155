//! The matrix product of the fused kernels: the `gemm` crate's entry point (the one flex
//! calls for every matmul) behind a safe function that checks every operand's bounds.
//!
//! Why by hand: the crate only offers that raw-pointer entry point, and no safe wrapper
//! writes into a buffer the caller owns. faer's safe `matmul` is slower at this model's
//! shapes (time ratio 0.84-1.97 against the `gemm` crate, the lab notebook, 2026-12-15). This
//! is the workspace's only `unsafe` code.
#![allow(unsafe_code)]

/// A read-only view of a strided `f32` matrix: element `(i, j)` is
/// `data[i * row_stride + j * col_stride]`.
#[derive(Clone, Copy, Debug)]
pub(super) struct Matrix<'a> {
    pub data: &'a [f32],
    pub rows: usize,
    pub cols: usize,
    pub row_stride: usize,
    pub col_stride: usize,
}

impl<'a> Matrix<'a> {
    /// A row-major `rows x cols` matrix.
    pub fn row_major(data: &'a [f32], rows: usize, cols: usize) -> Self {
        Self {
            data,
            rows,
            cols,
            row_stride: cols,
            col_stride: 1,
        }
    }

    /// The transpose, as a view of the same data.
    pub fn transposed(self) -> Self {
        Self {
            rows: self.cols,
            cols: self.rows,
            row_stride: self.col_stride,
            col_stride: self.row_stride,
            ..self
        }
    }

    /// Whether every element lies inside `data`.
    fn in_bounds(&self) -> bool {
        if self.rows == 0 || self.cols == 0 {
            return true;
        }
        let last = (self.rows - 1)
            .checked_mul(self.row_stride)
            .and_then(|r| (self.cols - 1).checked_mul(self.col_stride)?.checked_add(r));
        last.is_some_and(|last| last < self.data.len())
    }
}

/// `out = scale * lhs rhs`, or `out += scale * lhs rhs` with `accumulate`, where `out` is
/// the row-major `lhs.rows x rhs.cols` result.
///
/// # Panics
/// If the shapes disagree or an operand reaches outside its slice (a bug in the caller).
pub(super) fn matmul_into(out: &mut [f32], accumulate: bool, scale: f32, lhs: Matrix, rhs: Matrix) {
    let (m, k, n) = (lhs.rows, lhs.cols, rhs.cols);
    assert_eq!(k, rhs.rows, "matmul_into: inner dimensions differ");
    assert_eq!(out.len(), m * n, "matmul_into: output is not {m} x {n}");
    assert!(
        lhs.in_bounds() && rhs.in_bounds(),
        "matmul_into: an operand reaches outside its slice"
    );
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            out.fill(0.0);
        }
        return;
    }
    // Strides of in-bounds views of slices fit an isize (no allocation exceeds it).
    let stride = |s: usize| s as isize;
    // SAFETY: gemm reads lhs[i * rs + p * cs] for i < m, p < k, rhs likewise for p < k,
    // j < n (in bounds: checked above), and writes out[i * n + j] for i < m, j < n (the
    // length checked above), reading it first only with `accumulate`. `out` is a unique
    // borrow, so it aliases neither operand. With read_dst = false gemm ignores alpha and
    // overwrites every element, so `out`'s previous values never enter the result.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            out.as_mut_ptr(),
            1,
            stride(n),
            accumulate,
            lhs.data.as_ptr(),
            stride(lhs.col_stride),
            stride(lhs.row_stride),
            rhs.data.as_ptr(),
            stride(rhs.col_stride),
            stride(rhs.row_stride),
            1.0f32,
            scale,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::max_abs_difference;

    /// The product computed in f64 by the definition.
    fn reference(lhs: &Matrix, rhs: &Matrix) -> Vec<f32> {
        let at =
            |m: &Matrix, i: usize, j: usize| f64::from(m.data[i * m.row_stride + j * m.col_stride]);
        let mut out = Vec::new();
        for i in 0..lhs.rows {
            for j in 0..rhs.cols {
                out.push(
                    (0..lhs.cols)
                        .map(|p| at(lhs, i, p) * at(rhs, p, j))
                        .sum::<f64>() as f32,
                );
            }
        }
        out
    }

    #[test]
    fn strided_products_match_the_definition() {
        let data: Vec<f32> = (0..600)
            .map(|i| ((i * 37) % 101) as f32 / 50.0 - 1.0)
            .collect();
        let lhs = Matrix::row_major(&data[..35 * 17], 35, 17);
        // The transpose of a row-major 9 x 17 block: a column-major 17 x 9 operand.
        let rhs = Matrix::row_major(&data[100..100 + 9 * 17], 9, 17).transposed();
        let expected = reference(&lhs, &rhs);
        let mut out = vec![f32::NAN; 35 * 9];
        matmul_into(&mut out, false, 1.0, lhs, rhs);
        let error = max_abs_difference(&out, &expected);
        assert!(error < 1e-5, "max |difference| {error}");
        // Accumulating adds the product to what is there.
        let mut twice = out.clone();
        matmul_into(&mut twice, true, 1.0, lhs, rhs);
        let doubled: Vec<f32> = out.iter().map(|v| 2.0 * v).collect();
        let error = max_abs_difference(&twice, &doubled);
        assert!(error < 1e-5, "max |difference| {error}");
    }

    #[test]
    fn an_empty_inner_dimension_gives_zeros() {
        let mut out = vec![f32::NAN; 6];
        matmul_into(
            &mut out,
            false,
            1.0,
            Matrix::row_major(&[], 2, 0),
            Matrix::row_major(&[], 0, 3),
        );
        assert_eq!(out, vec![0.0; 6]);
    }

    #[test]
    #[should_panic(expected = "outside its slice")]
    fn an_operand_outside_its_slice_is_refused() {
        let data = [1.0f32; 10];
        let mut out = vec![0.0; 4];
        let too_long = Matrix::row_major(&data, 2, 6);
        matmul_into(
            &mut out,
            false,
            1.0,
            too_long,
            Matrix::row_major(&[1.0; 12], 6, 2),
        );
    }
}
