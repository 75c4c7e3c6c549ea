//! Eigenvalues of real matrices, spectral radius, and a scale-free positive-semidefinite test.

use nalgebra::{Complex, DMatrix, DVector, Hessenberg, Schur, SymmetricEigen};

use super::{LinalgError, balance, check, hqr};

/// QR sweeps allowed per unit of matrix order before giving up (LAPACK allows 30 per
/// eigenvalue; nalgebra counts total sweeps).
const SWEEPS_PER_ORDER: usize = 60;

/// Eigenvalues of a real square matrix (complex pairs adjacent, conjugate order +, -).
///
/// The matrix is first balanced by a power-of-two diagonal similarity (as LAPACK `dgeev`
/// does), then reduced to real Schur form by nalgebra's Francis QR. Balancing matters here:
/// a badly scaled closed loop such as the tool plant's A - BK (entries from 1e-4 to 1e3)
/// would otherwise lose digits of its small eigenvalues to the large entries. When that QR
/// stalls (it has no exceptional shifts), the Hessenberg QR of `super::hqr`, which has
/// them, finishes the job.
pub fn eigenvalues(a: &DMatrix<f64>) -> Result<Vec<Complex<f64>>, LinalgError> {
    eigenvalues_of(a, "A")
}

/// [`eigenvalues`] with the caller's name for the matrix in errors.
pub(crate) fn eigenvalues_of(
    a: &DMatrix<f64>,
    matrix: &'static str,
) -> Result<Vec<Complex<f64>>, LinalgError> {
    let n = check::square(a, matrix)?;
    let balanced = balance::similarity(a, &balance::balance(a));
    let max_sweeps = SWEEPS_PER_ORDER * n.max(2);
    match Schur::try_new(balanced.clone(), f64::EPSILON, max_sweeps) {
        Some(schur) => Ok(quasi_triangular_eigenvalues(&schur.unpack().1)),
        None => hqr::hessenberg_eigenvalues(Hessenberg::new(balanced).unpack_h()),
    }
}

/// Eigenvalues read off the 1x1 and 2x2 diagonal blocks of a real quasi-triangular matrix.
fn quasi_triangular_eigenvalues(t: &DMatrix<f64>) -> Vec<Complex<f64>> {
    let n = t.nrows();
    let mut out = Vec::with_capacity(n);
    let mut i = 0;
    while i < n {
        if i + 1 < n && t[(i + 1, i)] != 0.0 {
            let (l1, l2) = block_2x2(t[(i, i)], t[(i, i + 1)], t[(i + 1, i)], t[(i + 1, i + 1)]);
            out.push(l1);
            out.push(l2);
            i += 2;
        } else {
            out.push(Complex::new(t[(i, i)], 0.0));
            i += 1;
        }
    }
    out
}

/// Eigenvalues of [[a, b], [c, d]], real or a conjugate pair, without cancellation in the
/// real case (the smaller root comes from the determinant).
pub(crate) fn block_2x2(a: f64, b: f64, c: f64, d: f64) -> (Complex<f64>, Complex<f64>) {
    let half_trace = 0.5 * (a + d);
    let half_gap = 0.5 * (a - d);
    let disc = half_gap * half_gap + b * c;
    if disc >= 0.0 {
        let root = disc.sqrt();
        let big = if half_trace >= 0.0 {
            half_trace + root
        } else {
            half_trace - root
        };
        let det = a * d - b * c;
        let small = if big != 0.0 { det / big } else { 0.0 };
        (Complex::new(big, 0.0), Complex::new(small, 0.0))
    } else {
        let im = (-disc).sqrt();
        (Complex::new(half_trace, im), Complex::new(half_trace, -im))
    }
}

/// Largest eigenvalue modulus: a discrete-time system x+ = A x is asymptotically stable iff
/// this is < 1.
pub fn spectral_radius(a: &DMatrix<f64>) -> Result<f64, LinalgError> {
    Ok(max_modulus(&eigenvalues(a)?))
}

/// Largest modulus of a list of eigenvalues (0 for an empty list).
pub(crate) fn max_modulus(eigs: &[Complex<f64>]) -> f64 {
    eigs.iter().map(|l| l.norm()).fold(0.0, f64::max)
}

/// Smallest eigenvalue of a symmetric matrix (checked: square, finite, symmetric to
/// rounding).
pub fn min_symmetric_eigenvalue(a: &DMatrix<f64>) -> Result<f64, LinalgError> {
    min_symmetric_eigenvalue_of(a, "A")
}

/// [`min_symmetric_eigenvalue`] with the caller's name for the matrix in errors.
pub(crate) fn min_symmetric_eigenvalue_of(
    a: &DMatrix<f64>,
    matrix: &'static str,
) -> Result<f64, LinalgError> {
    let n = check::square(a, matrix)?;
    check::symmetric(a, matrix)?;
    let max_sweeps = SWEEPS_PER_ORDER * n.max(2);
    let eig = SymmetricEigen::try_new(check::symmetrize(a), f64::EPSILON, max_sweeps).ok_or(
        LinalgError::NotConverged {
            algorithm: "symmetric QR",
            iterations: max_sweeps,
            residual: f64::NAN,
        },
    )?;
    Ok(eig
        .eigenvalues
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min))
}

/// Smallest eigenvalue of the diagonally equilibrated form E M E, E = diag(|m_ii|^-1/2)
/// (1 where m_ii = 0): a scale-free measure of definiteness, 1 for a diagonal PSD matrix,
/// about -1 or less when some m_ii < 0. A state scaling does not change it, so weights in
/// mixed units (Q = diag(1e12, 1e4)) are judged on every state.
pub fn equilibrated_min_eigenvalue(m: &DMatrix<f64>) -> Result<f64, LinalgError> {
    equilibrated_min_eigenvalue_of(m, "M")
}

/// [`equilibrated_min_eigenvalue`] with the caller's name for the matrix in errors.
pub(crate) fn equilibrated_min_eigenvalue_of(
    m: &DMatrix<f64>,
    matrix: &'static str,
) -> Result<f64, LinalgError> {
    check::square(m, matrix)?;
    let e = DVector::from_iterator(
        m.nrows(),
        m.diagonal()
            .iter()
            .map(|&v| if v != 0.0 { 1.0 / v.abs().sqrt() } else { 1.0 }),
    );
    min_symmetric_eigenvalue_of(&balance::scale_rows_cols(m, &e, &e), matrix)
}

/// Require a symmetric matrix to be positive semidefinite up to `rtol`: its equilibrated
/// smallest eigenvalue ([`equilibrated_min_eigenvalue`]) must be >= -rtol.
pub fn ensure_positive_semidefinite(
    m: &DMatrix<f64>,
    matrix: &'static str,
    rtol: f64,
) -> Result<(), LinalgError> {
    let min_eigenvalue = equilibrated_min_eigenvalue_of(m, matrix)?;
    if min_eigenvalue >= -rtol {
        Ok(())
    } else {
        Err(LinalgError::NotPositiveSemidefinite {
            matrix,
            min_eigenvalue,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sorted_by_im(mut v: Vec<Complex<f64>>) -> Vec<Complex<f64>> {
        v.sort_by(|a, b| a.im.total_cmp(&b.im).then(a.re.total_cmp(&b.re)));
        v
    }

    #[test]
    fn force_model_moduli_match_the_paper() {
        let a = DMatrix::from_row_slice(
            4,
            4,
            &[
                1.145, -0.7, 0.5651, -0.4435, 2.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0,
                0.5, 0.0,
            ],
        );
        let mut moduli: Vec<f64> = eigenvalues(&a).unwrap().iter().map(|l| l.norm()).collect();
        moduli.sort_by(f64::total_cmp);
        for (got, want) in moduli.iter().zip([0.67431, 0.67431, 0.98762, 0.98762]) {
            assert!((got - want).abs() < 5e-6, "{moduli:?}");
        }
        assert!(spectral_radius(&a).unwrap() < 1.0);
    }

    #[test]
    fn real_and_complex_blocks() {
        let a = DMatrix::from_row_slice(3, 3, &[0.0, -2.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 3.0]);
        let e = sorted_by_im(eigenvalues(&a).unwrap());
        let want = [
            Complex::new(0.0, -2.0),
            Complex::new(3.0, 0.0),
            Complex::new(0.0, 2.0),
        ];
        for (g, w) in e.iter().zip(want) {
            assert!((g - w).norm() < 1e-14, "{e:?}");
        }
    }

    #[test]
    fn psd_tests_are_scale_free() {
        let q = DMatrix::from_row_slice(2, 2, &[1e12, 0.0, 0.0, 1e4]);
        assert!((equilibrated_min_eigenvalue(&q).unwrap() - 1.0).abs() < 1e-15);
        assert!(ensure_positive_semidefinite(&q, "Q", 1e-12).is_ok());
        let indefinite = DMatrix::from_row_slice(2, 2, &[2.0, 1.0, 1.0, 0.0]);
        assert!(matches!(
            ensure_positive_semidefinite(&indefinite, "Q", 1e-12),
            Err(LinalgError::NotPositiveSemidefinite { matrix: "Q", .. })
        ));
        assert!(
            (min_symmetric_eigenvalue(&indefinite).unwrap() - (1.0 - 2f64.sqrt())).abs() < 1e-15
        );
    }

    #[test]
    fn refuses_bad_input() {
        let nan = DMatrix::from_row_slice(1, 1, &[f64::NAN]);
        assert!(matches!(
            eigenvalues(&nan),
            Err(LinalgError::NotFinite { row: 0, col: 0, .. })
        ));
        let rect = DMatrix::<f64>::zeros(2, 3);
        assert!(matches!(
            eigenvalues(&rect),
            Err(LinalgError::NotSquare { .. })
        ));
        assert!(matches!(
            eigenvalues(&DMatrix::zeros(0, 0)),
            Err(LinalgError::Empty { .. })
        ));
        let asym = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 0.0, 1.0]);
        assert!(matches!(
            min_symmetric_eigenvalue(&asym),
            Err(LinalgError::NotSymmetric { .. })
        ));
    }

    /// The cyclic shift of order n: its eigenvalues are the n-th roots of unity.
    fn cyclic(n: usize) -> DMatrix<f64> {
        DMatrix::from_fn(n, n, |i, j| if (j + 1) % n == i { 1.0 } else { 0.0 })
    }

    /// Day's matrix H(n) + eta E(n) (Sandia 96-0913), on which a QR without exceptional shifts
    /// cycles.
    fn day(n: usize, eta: f64) -> DMatrix<f64> {
        DMatrix::from_fn(2 * n, 2 * n, |i, j| {
            let pair = if i / 2 == j / 2 && i != j { 1.0 } else { 0.0 };
            let link = if (i % 2 == 0 && i > 0 && j == i - 1) || (i == 0 && j == 2 * n - 1) {
                eta
            } else {
                0.0
            };
            pair + link
        })
    }

    /// The smallest singular value of A - lambda I relative to ||A||: each eigenvalue must make
    /// it vanish to rounding (a check that needs no reference spectrum).
    fn backward_error(a: &DMatrix<f64>, lambda: Complex<f64>) -> f64 {
        let n = a.nrows();
        let shifted = DMatrix::from_fn(n, n, |i, j| {
            Complex::new(a[(i, j)], 0.0)
                - if i == j {
                    lambda
                } else {
                    Complex::new(0.0, 0.0)
                }
        });
        let smallest = shifted
            .singular_values()
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        smallest / a.norm()
    }

    #[test]
    fn cyclic_shift_of_order_six_gives_the_roots_of_unity() {
        let a = cyclic(6);
        // nalgebra's QR alone stalls on it; the fallback must finish.
        assert!(Schur::try_new(a.clone(), f64::EPSILON, SWEEPS_PER_ORDER * 6).is_none());
        let want: Vec<Complex<f64>> = (0..6)
            .map(|k| Complex::from_polar(1.0, std::f64::consts::PI * k as f64 / 3.0))
            .collect();
        assert_same_spectrum(&eigenvalues(&a).unwrap(), &want, 1e-13);
    }

    /// Every wanted eigenvalue matched by a distinct computed one within `tol`.
    fn assert_same_spectrum(got: &[Complex<f64>], want: &[Complex<f64>], tol: f64) {
        assert_eq!(got.len(), want.len(), "{got:?}");
        let mut unused: Vec<Complex<f64>> = got.to_vec();
        for w in want {
            let (at, distance) = unused
                .iter()
                .enumerate()
                .map(|(i, g)| (i, (g - w).norm()))
                .min_by(|x, y| x.1.total_cmp(&y.1))
                .unwrap();
            assert!(distance < tol, "{w} not in {got:?}");
            unused.remove(at);
        }
    }

    #[test]
    fn days_matrices_converge_with_a_rounding_level_backward_error() {
        for eta in [1e-3, 1e-9] {
            let a = day(4, eta);
            assert!(Schur::try_new(a.clone(), f64::EPSILON, SWEEPS_PER_ORDER * 8).is_none());
            let eigs = eigenvalues(&a).unwrap();
            assert_eq!(eigs.len(), 8);
            let trace: f64 = eigs.iter().map(|l| l.re).sum();
            assert!(trace.abs() < 1e-14, "trace {trace}");
            for l in &eigs {
                assert!(backward_error(&a, *l) < 1e-14, "eta {eta}: {l}");
            }
        }
    }

    #[test]
    fn the_fallback_agrees_with_nalgebra_where_both_converge() {
        let a = DMatrix::from_fn(7, 7, |i, j| {
            ((3 * i + 5 * j) % 11) as f64 - 5.0 + 0.1 * i as f64
        });
        let want = eigenvalues(&a).unwrap();
        let got = hqr::hessenberg_eigenvalues(Hessenberg::new(a.clone()).unpack_h()).unwrap();
        assert_same_spectrum(&got, &want, 1e-12 * a.norm());
        // Conjugate pairs adjacent, + first.
        let mut i = 0;
        while i < got.len() {
            if got[i].im == 0.0 {
                i += 1;
            } else {
                assert!(got[i].im > 0.0 && got[i + 1] == got[i].conj(), "{got:?}");
                i += 2;
            }
        }
    }
}
