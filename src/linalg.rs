//! Sparse symmetric positive-definite solves: one symbolic analysis (AMD
//! ordering, supernodal structure) per sparsity pattern, then as many
//! numeric refactorisations and multi-right-hand-side solves as the
//! registration's iterations need. faer does the work (the library never
//! touches faer's process-wide settings); the numeric factorisation's
//! supernodal blocks run on the library's pool, the triangular solves
//! sequentially, a multi-column solve split over two threads by columns.
//! Matrices stay in sprs.

use dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, LltRef, SymbolicCholesky, SymmetricOrdering, factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};
use sprs::CsMat;

/// Why a solve failed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SolveError {
    #[error(
        "the system matrix is not positive definite (numerically singular); a term that pins every unknown is missing"
    )]
    NotPositiveDefinite,
    #[error("the system matrix's sparsity pattern changed since the analysis")]
    PatternChanged,
    #[error("sparse analysis failed: {0}")]
    Analysis(String),
}

/// A Cholesky factorisation `A = L Lᵀ` that can be refreshed with new values
/// on the same pattern.
pub struct SpdSolver {
    n: usize,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    lower_values: Vec<f64>,
    symbolic: SymbolicCholesky<usize>,
    factor: Vec<f64>,
    factorised: bool,
}

/// The lower triangle of a symmetric CSR matrix as CSC arrays (CSR of a
/// symmetric matrix read as CSC is the same matrix; keep rows ≥ column).
fn lower_triangle(a: &CsMat<f64>) -> (Vec<usize>, Vec<usize>, Vec<f64>) {
    let n = a.rows();
    let mut col_ptr = Vec::with_capacity(n + 1);
    let mut row_idx = Vec::new();
    let mut values = Vec::new();
    col_ptr.push(0);
    for (j, row) in a.outer_iterator().enumerate() {
        for (i, &v) in row.iter() {
            if i >= j {
                row_idx.push(i);
                values.push(v);
            }
        }
        col_ptr.push(row_idx.len());
    }
    (col_ptr, row_idx, values)
}

impl SpdSolver {
    /// Analyses the pattern of the symmetric matrix `a` (CSR, full or
    /// lower; sorted indices) and factorises it.
    pub fn new(a: &CsMat<f64>) -> Result<SpdSolver, SolveError> {
        let mut s = SpdSolver::analyse(a)?;
        s.factorise()?;
        Ok(s)
    }

    /// Analyses the pattern of `a` (the fill-reducing ordering and the
    /// symbolic factor) without factorising: [`refactorise`](Self::refactorise)
    /// with a matrix of the same pattern comes next. The analysis depends
    /// on the pattern alone, so it can run while the values are still
    /// being computed.
    pub fn analyse(a: &CsMat<f64>) -> Result<SpdSolver, SolveError> {
        assert_eq!(a.rows(), a.cols(), "square matrix");
        let n = a.rows();
        let (col_ptr, row_idx, lower_values) = lower_triangle(&a.to_csr());
        let sym = SymbolicSparseColMatRef::new_checked(n, n, &col_ptr, None, &row_idx);
        let symbolic = factorize_symbolic_cholesky(
            sym,
            Side::Lower,
            SymmetricOrdering::Amd,
            CholeskySymbolicParams::default(),
        )
        .map_err(|e| SolveError::Analysis(format!("{e:?}")))?;
        let factor = vec![0.0; symbolic.len_val()];
        Ok(SpdSolver {
            n,
            col_ptr,
            row_idx,
            lower_values,
            symbolic,
            factor,
            factorised: false,
        })
    }

    pub fn dim(&self) -> usize {
        self.n
    }

    /// Refactorises with the values of `a`, whose pattern must be the one analysed.
    pub fn refactorise(&mut self, a: &CsMat<f64>) -> Result<(), SolveError> {
        let (col_ptr, row_idx, values) = lower_triangle(&a.to_csr());
        if col_ptr != self.col_ptr || row_idx != self.row_idx {
            return Err(SolveError::PatternChanged);
        }
        self.lower_values = values;
        self.factorise()
    }

    fn factorise(&mut self) -> Result<(), SolveError> {
        self.factorised = false;
        let sym = SymbolicSparseColMatRef::new_checked(self.n, self.n, &self.col_ptr, None, &self.row_idx);
        let a = SparseColMatRef::new(sym, &self.lower_values);
        // Supernodal blocks on the library's pool (facebench dev: 0.70 -> 0.63 s
        // of factorisation per registration on 2 cores).
        let par = dense_par();
        let req = self
            .symbolic
            .factorize_numeric_llt_scratch::<f64>(par, Default::default());
        let mut buf = MemBuffer::new(req);
        let (symbolic, factor) = (&self.symbolic, &mut self.factor);
        crate::parallel::install(|| {
            symbolic.factorize_numeric_llt(
                factor,
                a,
                Side::Lower,
                LltRegularization::default(),
                par,
                MemStack::new(&mut buf),
                Default::default(),
            )
        })
        .map_err(|_| SolveError::NotPositiveDefinite)?;
        if !self.factor.iter().all(|x| x.is_finite()) {
            return Err(SolveError::NotPositiveDefinite);
        }
        self.factorised = true;
        Ok(())
    }

    /// Solves `A X = B` in place for `k` right-hand sides stored column after
    /// column in `rhs` (length `n k`). With more than one thread the columns
    /// are split between two (each column's solve is independent, and the
    /// supernodal solve itself runs sequentially).
    pub fn solve_in_place(&self, rhs: &mut [f64], k: usize) {
        assert!(self.factorised, "solve after a failed factorisation");
        assert_eq!(rhs.len(), self.n * k, "n × k right-hand sides");
        if k > 1 && crate::parallel::thread_count() > 1 {
            let first = k.div_ceil(2);
            let (left, right) = rhs.split_at_mut(self.n * first);
            crate::parallel::install(|| {
                rayon::join(
                    || self.solve_columns(left, first),
                    || self.solve_columns(right, k - first),
                )
            });
        } else {
            self.solve_columns(rhs, k);
        }
    }

    fn solve_columns(&self, rhs: &mut [f64], k: usize) {
        let llt = LltRef::new(&self.symbolic, &self.factor);
        let req = self.symbolic.solve_in_place_scratch::<f64>(k, Par::Seq);
        let mut buf = MemBuffer::new(req);
        let b = MatMut::from_column_major_slice_mut(rhs, self.n, k);
        llt.solve_in_place_with_conj(Conj::No, b, Par::Seq, MemStack::new(&mut buf));
    }
}

/// Dense products on the library's thread pool: faer with the pool's
/// threads (passed explicitly; faer's global setting is never touched).
fn dense_par() -> faer::Par {
    match crate::parallel::thread_count() {
        0 | 1 => faer::Par::Seq,
        n => faer::Par::rayon(n),
    }
}

/// `aᵀ b` (a: m × k, b: m × l), the Gram-type product of least squares.
pub fn gram_product<T: faer::traits::ComplexField + Copy>(
    a: faer::MatRef<'_, T>,
    b: faer::MatRef<'_, T>,
) -> faer::Mat<T> {
    let mut out = faer::Mat::<T>::zeros(a.ncols(), b.ncols());
    crate::parallel::install(|| {
        faer::linalg::matmul::matmul(
            out.as_mut(),
            faer::Accum::Replace,
            a.transpose(),
            b,
            T::one_impl(),
            dense_par(),
        )
    });
    out
}

/// `aᵀ a`, computing the lower triangle only (half the work of
/// [`gram_product`]) and mirroring it; in `a`'s precision, returned in f64
/// (an f32 `a` is faster where the products feed a regularised solve that
/// f32's 1e-7 relative rounding does not disturb).
pub fn self_gram<T: faer::traits::ComplexField + Copy + Into<f64>>(a: faer::MatRef<'_, T>) -> faer::Mat<f64> {
    use faer::linalg::matmul::triangular::BlockStructure;
    let k = a.ncols();
    let mut lower = faer::Mat::<T>::zeros(k, k);
    crate::parallel::install(|| {
        faer::linalg::matmul::triangular::matmul(
            lower.as_mut(),
            BlockStructure::TriangularLower,
            faer::Accum::Replace,
            a.transpose(),
            BlockStructure::Rectangular,
            a,
            BlockStructure::Rectangular,
            T::one_impl(),
            dense_par(),
        )
    });
    faer::Mat::<f64>::from_fn(k, k, |i, j| lower[(i.max(j), i.min(j))].into())
}

/// `a b` on the library's pool.
pub fn product<T: faer::traits::ComplexField + Copy>(a: faer::MatRef<'_, T>, b: faer::MatRef<'_, T>) -> faer::Mat<T> {
    let mut out = faer::Mat::<T>::zeros(a.nrows(), b.ncols());
    crate::parallel::install(|| {
        faer::linalg::matmul::matmul(out.as_mut(), faer::Accum::Replace, a, b, T::one_impl(), dense_par())
    });
    out
}

/// Column `j` of a column-major matrix as a slice.
pub fn column(m: faer::MatRef<'_, f64>, j: usize) -> &[f64] {
    m.col(j).try_as_col_major().expect("contiguous columns").as_slice()
}

/// Column `j` of a column-major matrix as a mutable slice.
pub fn column_mut(m: faer::MatMut<'_, f64>, j: usize) -> &mut [f64] {
    m.col_mut(j)
        .try_as_col_major_mut()
        .expect("contiguous columns")
        .as_slice_mut()
}

#[cfg(test)]
mod tests {
    use super::*;
    use sprs::TriMat;

    #[test]
    fn self_gram_equals_the_full_product() {
        let a = faer::Mat::<f64>::from_fn(37, 11, |i, j| ((i * 5 + j * 3) as f64 * 0.41).sin());
        let (half, full) = (self_gram(a.as_ref()), gram_product(a.as_ref(), a.as_ref()));
        // In f32 (returned in f64): the same to f32's rounding.
        let single = self_gram(faer::Mat::<f32>::from_fn(37, 11, |i, j| a[(i, j)] as f32).as_ref());
        for i in 0..11 {
            for j in 0..11 {
                assert!((half[(i, j)] - full[(i, j)]).abs() < 1e-12, "({i}, {j})");
                assert!(
                    (single[(i, j)] - full[(i, j)]).abs() < 1e-5 * full[(i, i)].abs().max(1.0),
                    "({i}, {j})"
                );
            }
        }
    }

    #[test]
    fn a_multi_column_solve_equals_one_column_at_a_time() {
        let m = crate::mesh::test_meshes::grid(10, |_, _| 0.0);
        let l = crate::mesh::laplacian::laplacian(&m, crate::mesh::laplacian::LaplacianKind::Uniform).unwrap();
        let n = m.vertex_count();
        let a = &(&l.transpose_view().to_csr() * &l) + &CsMat::<f64>::eye(n);
        let solver = SpdSolver::new(&a).unwrap();
        let b: Vec<f64> = (0..3 * n).map(|i| (i as f64 * 0.53).cos()).collect();
        let mut together = b.clone();
        solver.solve_in_place(&mut together, 3);
        for c in 0..3 {
            let mut alone = b[c * n..(c + 1) * n].to_vec();
            solver.solve_columns(&mut alone, 1);
            let err = alone
                .iter()
                .zip(&together[c * n..(c + 1) * n])
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max);
            assert!(err < 1e-12, "column {c}: {err}");
        }
    }

    #[test]
    fn solves_a_laplacian_system_and_refactorises() {
        // A = L_uniformᵀ L + diag(w) on a grid: the registration's shape.
        let m = crate::mesh::test_meshes::grid(12, |_, _| 0.0);
        let l = crate::mesh::laplacian::laplacian(&m, crate::mesh::laplacian::LaplacianKind::Uniform).unwrap();
        let lt = l.transpose_view().to_csr();
        let n = m.vertex_count();
        let mut d = TriMat::new((n, n));
        for i in 0..n {
            d.add_triplet(i, i, if i % 7 == 0 { 2.0 } else { 0.0 });
        }
        let d: CsMat<f64> = d.to_csr();
        let a = &(&lt * &l) + &d;
        let mut solver = SpdSolver::new(&a).unwrap();
        let x_true: Vec<f64> = (0..2 * n).map(|i| (i as f64 * 0.37).sin()).collect();
        let mut b: Vec<f64> = Vec::new();
        for c in 0..2 {
            let xc = &x_true[c * n..(c + 1) * n];
            b.extend(
                a.outer_iterator()
                    .map(|row| row.iter().map(|(j, v)| v * xc[j]).sum::<f64>()),
            );
        }
        solver.solve_in_place(&mut b, 2);
        let err = b.iter().zip(&x_true).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(err < 1e-8, "{err}");
        // Same pattern, new values (zero-weight diagonal entries stay present).
        let a2 = &a + &a;
        solver.refactorise(&a2).unwrap();
        let rhs2: Vec<f64> = a2
            .outer_iterator()
            .map(|row| row.iter().map(|(j, v)| v * x_true[j]).sum::<f64>())
            .collect();
        let mut b2 = rhs2.clone();
        solver.solve_in_place(&mut b2, 1);
        assert!(b2.iter().zip(&x_true).all(|(a, b)| (a - b).abs() < 1e-8));
        // Analysed beforehand from the pattern alone (values of another
        // matrix), then factorised with these: the same solution.
        let mut analysed = SpdSolver::analyse(&(&lt * &l).map(|_| 1.0)).unwrap_or_else(|e| panic!("{e}"));
        analysed.refactorise(&a2).unwrap();
        let mut b3 = rhs2;
        analysed.solve_in_place(&mut b3, 1);
        assert!(b3.iter().zip(&x_true).all(|(a, b)| (a - b).abs() < 1e-8));
        // A matrix of another pattern is refused, not factorised on the wrong analysis.
        assert!(matches!(
            analysed.refactorise(&CsMat::<f64>::eye(n)),
            Err(SolveError::PatternChanged)
        ));
        // Without the diagonal the Laplacian system is singular.
        assert!(matches!(
            SpdSolver::new(&(&lt * &l)),
            Err(SolveError::NotPositiveDefinite)
        ));
    }
}
