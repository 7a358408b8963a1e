//! Dense factorisations done a block at a time, so that most of the work is
//! matrix products (`matrixmultiply`, vectorised): nalgebra's own Cholesky
//! and triangular solves go column by column. The Gaussian process's fits
//! spend their time here (the likelihood's factorisations and inverses, the
//! leave-one-out errors, the projection).

use nalgebra::{Cholesky, DMatrix, DMatrixViewMut, Dyn};

/// Rows and columns of a block.
const BLOCK: usize = 96;

/// The Cholesky factorisation of the symmetric positive definite `a` (its
/// lower triangle is read); `None` if it is not positive definite.
pub fn cholesky(mut a: DMatrix<f64>) -> Option<Cholesky<f64, Dyn>> {
    let n = a.nrows();
    for k0 in (0..n).step_by(BLOCK) {
        let bs = BLOCK.min(n - k0);
        let d = a.view((k0, k0), (bs, bs)).clone_owned().cholesky()?.l();
        a.view_mut((k0, k0), (bs, bs)).copy_from(&d);
        let rest = n - k0 - bs;
        if rest == 0 {
            break;
        }
        // The panel below: L21 = A21 L11⁻ᵀ, i.e. L11 L21ᵀ = A21ᵀ.
        let mut l21t = a.view((k0 + bs, k0), (rest, bs)).transpose();
        d.solve_lower_triangular_mut(&mut l21t);
        let l21 = l21t.transpose();
        a.view_mut((k0 + bs, k0), (rest, bs)).copy_from(&l21);
        // The trailing matrix: A22 −= L21 L21ᵀ.
        a.view_mut((k0 + bs, k0 + bs), (rest, rest))
            .gemm(-1.0, &l21, &l21t, 1.0);
    }
    Some(Cholesky::pack_dirty(a))
}

/// Solves `L X = V` in place for lower-triangular `l` (its upper triangle is
/// not read).
pub fn forward_solve(l: &DMatrix<f64>, mut v: DMatrixViewMut<'_, f64>) {
    let m = l.nrows();
    for i0 in (0..m).step_by(BLOCK) {
        let bs = BLOCK.min(m - i0);
        let (done, mut todo) = v.rows_range_pair_mut(0..i0, i0..i0 + bs);
        if i0 > 0 {
            todo.gemm(-1.0, &l.view((i0, 0), (bs, i0)), &done, 1.0);
        }
        l.view((i0, i0), (bs, bs))
            .solve_lower_triangular_mut(&mut todo);
    }
}

/// `a += V Vᵀ` on and below the diagonal (the upper triangle, which
/// [`cholesky`] does not read, is left as it was): about half the products
/// of the whole.
pub fn add_lower_gram(a: &mut DMatrix<f64>, v: &DMatrix<f64>) {
    let m = v.nrows();
    let vt = v.transpose();
    for i0 in (0..m).step_by(2 * BLOCK) {
        let (bs, end) = ((2 * BLOCK).min(m - i0), (i0 + 2 * BLOCK).min(m));
        a.view_mut((i0, 0), (bs, end))
            .gemm(1.0, &v.rows(i0, bs), &vt.columns(0, end), 1.0);
    }
}

/// `L⁻¹` of the factor of `chol`.
pub fn inverse_factor(chol: &Cholesky<f64, Dyn>) -> DMatrix<f64> {
    let l = chol.l_dirty();
    let mut inv = DMatrix::identity(l.nrows(), l.nrows());
    forward_solve(l, inv.as_view_mut());
    inv
}

/// The inverse of the factorised matrix, `L⁻ᵀ L⁻¹`.
pub fn inverse(chol: &Cholesky<f64, Dyn>) -> DMatrix<f64> {
    let li = inverse_factor(chol);
    li.transpose() * li
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A symmetric positive definite matrix of `n` rows, not a block multiple.
    fn spd(n: usize) -> DMatrix<f64> {
        let a = DMatrix::from_fn(n, n, |r, c| ((r * 7 + c * 3) % 11) as f64 / 11.0 - 0.4);
        &a * a.transpose() + DMatrix::identity(n, n)
    }

    #[test]
    fn the_blocked_factorisation_matches_the_plain_one() {
        let a = spd(2 * BLOCK + 17);
        let blocked = cholesky(a.clone()).unwrap();
        let plain = a.clone().cholesky().unwrap();
        assert!((blocked.l() - plain.l()).amax() < 1e-10);
        let b = DMatrix::from_fn(a.nrows(), 3, |r, c| (r + c) as f64);
        assert!((blocked.solve(&b) - plain.solve(&b)).amax() < 1e-8);
        assert!((inverse(&blocked) - plain.inverse()).amax() < 1e-10);
        let li = inverse_factor(&blocked);
        let id = DMatrix::<f64>::identity(a.nrows(), a.nrows());
        assert!((&li * plain.l() - id).amax() < 1e-10);
    }

    #[test]
    fn the_lower_gram_matches_the_whole_product_below_the_diagonal() {
        let v = DMatrix::from_fn(3 * BLOCK + 7, 40, |r, c| ((r * 5 + c) % 17) as f64 - 8.0);
        let mut a = DMatrix::from_element(v.nrows(), v.nrows(), 1.0);
        add_lower_gram(&mut a, &v);
        let whole = DMatrix::from_element(v.nrows(), v.nrows(), 1.0) + &v * v.transpose();
        assert!((a.lower_triangle() - whole.lower_triangle()).amax() < 1e-9);
    }

    #[test]
    fn a_matrix_that_is_not_positive_definite_has_no_factorisation() {
        let mut a = spd(BLOCK + 5);
        a[(BLOCK + 2, BLOCK + 2)] = -1.0;
        assert!(cholesky(a).is_none());
    }

    #[test]
    fn the_blocked_solve_matches_the_plain_one() {
        let m = 2 * BLOCK + 17;
        let l = spd(m).cholesky().unwrap().l();
        let v = DMatrix::from_fn(m, 5, |r, c| ((r + 2 * c) % 13) as f64 - 6.0);
        let mut blocked = v.clone();
        forward_solve(&l, blocked.as_view_mut());
        let plain = l.solve_lower_triangular(&v).unwrap();
        assert!((blocked - plain).amax() < 1e-12);
    }
}
