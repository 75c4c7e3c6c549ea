//! Eigenvalues of an upper Hessenberg matrix by the double-shift QR iteration with LAPACK's
//! safeguards (`dlahqr`, eigenvalues only): the Ahues-Tisseur deflation test and an
//! exceptional shift every ten iterations without a deflation.
//!
//! nalgebra's Francis QR has neither safeguard and can stall for ever: on the cyclic
//! permutation of order 6, on Day's matrices, and on a closed loop with a cluster of equal
//! eigenvalues whose Hessenberg form has subdiagonals just above its deflation threshold (the
//! regulator of a force model with eight identical uncontrollable modes). With an exceptional
//! shift the iteration leaves such a fixed point; [`super::eig`] calls this when nalgebra's
//! gives up.
//!
//! Reference: LAPACK 3.12 `dlahqr` (Byers, Mathias, Braman); D. Day, "How the shifted QR
//! algorithm fails to converge and how to fix it", Sandia report 96-0913.

use nalgebra::{Complex, DMatrix};

use super::LinalgError;

/// Iterations allowed per eigenvalue still to be found (LAPACK's ITMAX is 30 x max(10, n)
/// for the whole matrix).
const ITERATIONS_PER_ORDER: usize = 30;
/// An exceptional shift every this many iterations without a deflation (LAPACK's KEXSH).
const EXCEPTIONAL_EVERY: usize = 10;
/// The exceptional shift's factors (LAPACK's DAT1, DAT2).
const EXCEPTIONAL_DIAGONAL: f64 = 0.75;
const EXCEPTIONAL_OFF_DIAGONAL: f64 = -0.4375;

/// The eigenvalues of the upper Hessenberg matrix `h` (entries below the subdiagonal are
/// ignored), complex pairs adjacent with the positive imaginary part first.
pub(crate) fn hessenberg_eigenvalues(
    mut h: DMatrix<f64>,
) -> Result<Vec<Complex<f64>>, LinalgError> {
    let n = h.nrows();
    let mut out = vec![Complex::new(0.0, 0.0); n];
    let ulp = f64::EPSILON;
    let small = f64::MIN_POSITIVE * (n as f64 / ulp);
    let max_iterations = ITERATIONS_PER_ORDER * n.max(10);
    let mut since_deflation = 0;
    // The active block is rows and columns l..=i; everything below i is done.
    let mut i = n as isize - 1;
    while i >= 0 {
        let iu = i as usize;
        let mut converged = None;
        for _ in 0..=max_iterations {
            let l = deflation_point(&h, iu, small, ulp);
            if l > 0 {
                h[(l, l - 1)] = 0.0;
            }
            if l + 1 >= iu {
                converged = Some(l);
                break;
            }
            since_deflation += 1;
            let shifts = shifts(&h, l, iu, since_deflation);
            let m = bulge_start(&h, l, iu, &shifts, ulp);
            double_shift_sweep(&mut h, l, m, iu, &shifts);
        }
        let Some(l) = converged else {
            return Err(LinalgError::NotConverged {
                algorithm: "Hessenberg QR with exceptional shifts",
                iterations: max_iterations,
                residual: f64::NAN,
            });
        };
        if l == iu {
            out[iu] = Complex::new(h[(iu, iu)], 0.0);
        } else {
            let (a, b) = super::eig::block_2x2(h[(l, l)], h[(l, iu)], h[(iu, l)], h[(iu, iu)]);
            // Conjugate pairs as the rest of the module orders them: + then -.
            let (first, second) = if a.im < b.im { (b, a) } else { (a, b) };
            out[l] = first;
            out[iu] = second;
        }
        since_deflation = 0;
        i = l as isize - 1;
    }
    Ok(out)
}

/// The row l of the active block ending at `i`: the last subdiagonal entry h(l, l-1) small
/// enough to set to zero (0 when there is none). The test is LAPACK's: the classic
/// |h(k, k-1)| <= ulp (|h(k-1, k-1)| + |h(k, k)|), confirmed by Ahues and Tisseur's, which
/// compares the product of the off-diagonal pair against the diagonal's separation.
fn deflation_point(h: &DMatrix<f64>, i: usize, small: f64, ulp: f64) -> usize {
    let n = h.nrows();
    let mut k = i;
    while k > 0 {
        let sub = h[(k, k - 1)].abs();
        if sub <= small {
            break;
        }
        let mut tst = h[(k - 1, k - 1)].abs() + h[(k, k)].abs();
        if tst == 0.0 {
            if k >= 2 {
                tst += h[(k - 1, k - 2)].abs();
            }
            if k + 1 < n {
                tst += h[(k + 1, k)].abs();
            }
        }
        if sub <= ulp * tst {
            let up = h[(k - 1, k)].abs();
            let (ab, ba) = (sub.max(up), sub.min(up));
            let gap = (h[(k - 1, k - 1)] - h[(k, k)]).abs();
            let (aa, bb) = (h[(k, k)].abs().max(gap), h[(k, k)].abs().min(gap));
            let s = aa + ab;
            if ba * (ab / s) <= small.max(ulp * (bb * (aa / s))) {
                break;
            }
        }
        k -= 1;
    }
    k
}

/// The two shifts of a sweep, (re, im) each: the eigenvalues of the trailing 2 x 2 block (a
/// real pair is replaced by the one nearer h(i, i), twice), or every tenth sweep without a
/// deflation an exceptional pair built from the subdiagonal, which breaks the cycles the
/// standard shifts can fall into.
fn shifts(h: &DMatrix<f64>, l: usize, i: usize, since_deflation: usize) -> [(f64, f64); 2] {
    let (h11, h12, h21, h22) = if since_deflation.is_multiple_of(2 * EXCEPTIONAL_EVERY) {
        let s = h[(i, i - 1)].abs() + h[(i - 1, i - 2)].abs();
        let d = EXCEPTIONAL_DIAGONAL * s + h[(i, i)];
        (d, EXCEPTIONAL_OFF_DIAGONAL * s, s, d)
    } else if since_deflation.is_multiple_of(EXCEPTIONAL_EVERY) {
        let s = h[(l + 1, l)].abs() + h[(l + 2, l + 1)].abs();
        let d = EXCEPTIONAL_DIAGONAL * s + h[(l, l)];
        (d, EXCEPTIONAL_OFF_DIAGONAL * s, s, d)
    } else {
        (h[(i - 1, i - 1)], h[(i - 1, i)], h[(i, i - 1)], h[(i, i)])
    };
    let s = h11.abs() + h12.abs() + h21.abs() + h22.abs();
    if s == 0.0 {
        return [(0.0, 0.0), (0.0, 0.0)];
    }
    let (h11, h12, h21, h22) = (h11 / s, h12 / s, h21 / s, h22 / s);
    let tr = 0.5 * (h11 + h22);
    let det = (h11 - tr) * (h22 - tr) - h12 * h21;
    let rtdisc = det.abs().sqrt();
    if det >= 0.0 {
        [(tr * s, rtdisc * s), (tr * s, -rtdisc * s)]
    } else {
        let (r1, r2) = (tr + rtdisc, tr - rtdisc);
        let nearer = if (r1 - h22).abs() <= (r2 - h22).abs() {
            r1
        } else {
            r2
        };
        [(nearer * s, 0.0), (nearer * s, 0.0)]
    }
}

/// The first column of (H - s1 I)(H - s2 I) at row m, scaled to unit 1-norm.
fn shift_column(h: &DMatrix<f64>, m: usize, [(r1, i1), (r2, i2)]: &[(f64, f64); 2]) -> [f64; 3] {
    let s = (h[(m, m)] - r2).abs() + i2.abs() + h[(m + 1, m)].abs();
    let h21s = h[(m + 1, m)] / s;
    let v1 = h21s * h[(m, m + 1)] + (h[(m, m)] - r1) * ((h[(m, m)] - r2) / s) - i1 * (i2 / s);
    let v2 = h21s * (h[(m, m)] + h[(m + 1, m + 1)] - r1 - r2);
    let v3 = h21s * h[(m + 2, m + 1)];
    let norm = v1.abs() + v2.abs() + v3.abs();
    [v1 / norm, v2 / norm, v3 / norm]
}

/// Where the sweep starts: the lowest row m >= l whose two subdiagonals are small enough that
/// the bulge can start there without disturbing the block above.
fn bulge_start(h: &DMatrix<f64>, l: usize, i: usize, shifts: &[(f64, f64); 2], ulp: f64) -> usize {
    let mut m = i - 2;
    loop {
        if m == l {
            return m;
        }
        let [v1, v2, v3] = shift_column(h, m, shifts);
        let h00 = h[(m, m - 1)].abs() * (v2.abs() + v3.abs());
        let h01 = v1.abs() * (h[(m - 1, m - 1)].abs() + h[(m, m)].abs() + h[(m + 1, m + 1)].abs());
        if h00 <= ulp * h01 {
            return m;
        }
        m -= 1;
    }
}

/// One implicit double-shift sweep over the active block l..=i from row m: a 3 x 3 (at the end
/// 2 x 2) Householder reflection chases the bulge down the subdiagonal.
fn double_shift_sweep(
    h: &mut DMatrix<f64>,
    l: usize,
    m: usize,
    i: usize,
    shifts: &[(f64, f64); 2],
) {
    let first = shift_column(h, m, shifts);
    for k in m..i {
        let nr = 3.min(i - k + 1);
        let mut v = if k > m {
            [
                h[(k, k - 1)],
                h[(k + 1, k - 1)],
                if nr == 3 { h[(k + 2, k - 1)] } else { 0.0 },
            ]
        } else {
            first
        };
        let tau = householder(&mut v, nr);
        if k > m {
            h[(k, k - 1)] = v[0];
            h[(k + 1, k - 1)] = 0.0;
            if k + 2 < i + 1 && nr == 3 {
                h[(k + 2, k - 1)] = 0.0;
            }
        } else if m > l {
            // LAPACK's form of h(k, k-1) = -h(k, k-1), safe when v2 and v3 underflow.
            h[(k, k - 1)] *= 1.0 - tau;
        }
        let (t1, v2, v3) = (tau, v[1], v[2]);
        let (t2, t3) = (t1 * v2, t1 * v3);
        for j in k..=i {
            let mut sum = h[(k, j)] + v2 * h[(k + 1, j)];
            if nr == 3 {
                sum += v3 * h[(k + 2, j)];
                h[(k + 2, j)] -= sum * t3;
            }
            h[(k, j)] -= sum * t1;
            h[(k + 1, j)] -= sum * t2;
        }
        let last = if nr == 3 { (k + 3).min(i) } else { i };
        for j in l..=last {
            let mut sum = h[(j, k)] + v2 * h[(j, k + 1)];
            if nr == 3 {
                sum += v3 * h[(j, k + 2)];
                h[(j, k + 2)] -= sum * t3;
            }
            h[(j, k)] -= sum * t1;
            h[(j, k + 1)] -= sum * t2;
        }
    }
}

/// LAPACK `dlarfg` on the first `nr` entries of `v`: afterwards v[0] is beta, v[1..nr] the
/// reflector's tail (its head is 1), and the return value tau, so that
/// (I - tau [1; v'] [1; v']') x = [beta; 0] for the x given in `v`.
fn householder(v: &mut [f64; 3], nr: usize) -> f64 {
    let alpha = v[0];
    let tail = if nr == 3 {
        v[1].hypot(v[2])
    } else {
        v[1].abs()
    };
    if tail == 0.0 {
        v[1] = 0.0;
        v[2] = 0.0;
        return 0.0;
    }
    let beta = -alpha.signum() * alpha.hypot(tail);
    let tau = (beta - alpha) / beta;
    let scale = 1.0 / (alpha - beta);
    v[1] *= scale;
    v[2] = if nr == 3 { v[2] * scale } else { 0.0 };
    v[0] = beta;
    tau
}
