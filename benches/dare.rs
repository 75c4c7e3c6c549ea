//! Timing of the Riccati solver on this project's problems: the tool plant's LQR at 10 kHz
//! (2 states, badly scaled) and a 7-state plant + cutting-force model + disturbance state.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use lathe_design::linalg::{solve_dare, zoh};
use nalgebra::DMatrix;

/// Loop period (s): 10 kHz.
const TS_S: f64 = 1e-4;

/// Tool-actuator plant (m = 0.53 kg, k = 14.6e6 N/m, b = 10 kg/s), state [x (m), v (m/s)],
/// input force (N), discretized by ZOH at 10 kHz.
fn plant() -> (DMatrix<f64>, DMatrix<f64>) {
    let (m, k, b) = (0.53, 14.6e6, 10.0);
    let a_c = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -k / m, -b / m]);
    let b_c = DMatrix::from_row_slice(2, 1, &[0.0, 1.0 / m]);
    zoh(&a_c, &b_c, TS_S).expect("plant discretizes")
}

/// 7 states: the plant, the published radial force model (eq. 28, output row without the
/// factor 1500, read at 10 kHz) driven by the tool displacement and acting back on the tool
/// as a force, and a slow random-force state (pole 0.99) acting on the tool too.
fn seven_state() -> (DMatrix<f64>, DMatrix<f64>) {
    let (a_p, b_p) = plant();
    let a_r = DMatrix::from_row_slice(
        4,
        4,
        &[
            1.145, -0.7, 0.5651, -0.4435, 2.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.5,
            0.0,
        ],
    );
    let b_r = DMatrix::from_row_slice(4, 1, &[1024.0, 0.0, 0.0, 0.0]);
    let c_r = DMatrix::from_row_slice(1, 4, &[-266.2, 153.9, -213.8, 460.7]);
    let mut a = DMatrix::<f64>::zeros(7, 7);
    a.view_mut((0, 0), (2, 2)).copy_from(&a_p);
    a.view_mut((0, 2), (2, 4)).copy_from(&(&b_p * &c_r));
    a.view_mut((0, 6), (2, 1)).copy_from(&b_p);
    a.view_mut((2, 0), (4, 1)).copy_from(&b_r);
    a.view_mut((2, 2), (4, 4)).copy_from(&a_r);
    a[(6, 6)] = 0.99;
    let mut b = DMatrix::<f64>::zeros(7, 1);
    b.view_mut((0, 0), (2, 1)).copy_from(&b_p);
    (a, b)
}

fn bench(c: &mut Criterion) {
    let (a, b) = plant();
    let q = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![1e12, 1e4]));
    let r = DMatrix::from_element(1, 1, 1e-4);
    solve_dare(&a, &b, &q, &r, None).expect("plant DARE solves");
    c.bench_function("dare plant 2 states 10 kHz", |bench| {
        bench.iter(|| solve_dare(black_box(&a), black_box(&b), &q, &r, None))
    });

    let (a7, b7) = seven_state();
    let mut q7 = DMatrix::<f64>::identity(7, 7);
    q7[(0, 0)] = 1e12;
    q7[(1, 1)] = 1e4;
    solve_dare(&a7, &b7, &q7, &r, None).expect("7-state DARE solves");
    c.bench_function(
        "dare 7 states (plant + force model + disturbance)",
        |bench| bench.iter(|| solve_dare(black_box(&a7), black_box(&b7), &q7, &r, None)),
    );

    let (m, k, damping) = (0.53, 14.6e6, 10.0);
    let a_c = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -k / m, -damping / m]);
    let b_c = DMatrix::from_row_slice(2, 1, &[0.0, 1.0 / m]);
    c.bench_function("zoh plant 10 kHz", |bench| {
        bench.iter(|| zoh(black_box(&a_c), black_box(&b_c), TS_S))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
