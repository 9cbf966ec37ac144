mod common;
use common::*;

fn q_of(g: [f64; 4], h: f64) -> f64 {
    let params = with(
        uncertain_bounds(),
        vec![
            P::B("learning", false),
            P::R("K1_nominal", g[0]),
            P::R("K2_nominal", g[1]),
            P::R("K3_nominal", g[2]),
            P::R("k_nominal", g[3]),
        ],
    );
    let mut l = Loop::new(h, UNCERTAIN_PLANT, &params);
    match l.cycle(0) {
        Ok(_) => l.controller_real(fmu_controller::vr::Q),
        Err(_) => f64::NAN,
    }
}

#[test]
#[ignore]
fn landscape() {
    let n = [-500.0, -125.0, -26.0, 1.0];
    let t = std::time::Instant::now();
    println!("nominal {}", q_of(n, 1e-4));
    println!("time {:?}", t.elapsed());
    for s in [0.0f64, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0] {
        // scale poles by e^s: K1*e^{3s}, K2*e^{2s}, K3*e^s
        let g = [
            n[0] * (3.0 * s).exp(),
            n[1] * (2.0 * s).exp(),
            n[2] * s.exp(),
            1.0,
        ];
        println!("pole scale e^{s}: {:?} Q = {}", g, q_of(g, 1e-4));
    }
    for lk in [0.0f64, 3.0, 6.0, 9.0, 12.0, 14.0, 16.0] {
        let g = [n[0], n[1], n[2], lk.exp()];
        println!("k = e^{lk}: Q = {}", q_of(g, 1e-4));
    }
    for j in 0..3 {
        for s in [-1.0f64, 1.0, 2.0, 3.0] {
            let mut g = n;
            g[j] *= s.exp();
            println!("K{} * e^{s}: {:?} Q = {}", j + 1, g, q_of(g, 1e-4));
        }
    }
}
