//! The two viscous time discretisations of the projection step, measured on divergence-free
//! shear modes `u_x(y)` of a periodic box under Stokes flow (no advection, no pressure):
//!
//! * one step multiplies the grid-scale mode `(−1)^j` (eigenvalue `−4/h²` of the discrete
//!   Laplacian) by `(1 − a)/(1 + a)`, `a = 2νΔt/h²`, with Crank–Nicolson and by
//!   `1/(1 + 2a)` with backward Euler: at `νΔt/h² = 1000` that is −0.9995 (an undamped
//!   sign flip) against 2.5e-4;
//! * on the smooth mode `sin(2πy/L)` the error at `t = 0.05` against the exact decay of the
//!   discrete mode, `exp(−ν k_h² t)` with `k_h² = (4/h²) sin²(πh/L)`, falls with order 2
//!   (CN) and 1 (BE) in Δt: every pair of 10, 20, 40, 80 steps.

use cellflow_core::fluid::bc::FluidBoundaries;
use cellflow_core::fluid::stepper::{
    AdvectionScheme, FluidParams, FluidSolver, FluidState, ViscousScheme,
};
use cellflow_core::grid::{Grid, Topology};

const N: usize = 16;

fn solver(viscous: ViscousScheme) -> (FluidSolver, Grid) {
    let g = Grid::new([4, N, 4], [1.0; 3], [0.0; 3], [Topology::Periodic; 3]).unwrap();
    let params = FluidParams {
        reynolds: 1.0,
        advection: AdvectionScheme::Stokes,
        viscous,
        ..Default::default()
    };
    let s = FluidSolver::new(g.clone(), FluidBoundaries::no_slip(&g), params).unwrap();
    (s, g)
}

/// `u_x` at face (0, j, 0).
fn ux(state: &FluidState, j: usize) -> f64 {
    state.u.x.get(0, j, 0)
}

#[test]
fn grid_mode_amplification_is_minus_one_with_cn_and_zero_with_backward_euler() {
    let h = 1.0 / N as f64;
    let dt = 1000.0 * h * h; // ν = 1
    let a = 2.0 * dt / (h * h);
    for (scheme, expect) in [
        (ViscousScheme::CrankNicolson, (1.0 - a) / (1.0 + a)),
        (ViscousScheme::BackwardEuler, 1.0 / (1.0 + 2.0 * a)),
    ] {
        let (mut s, g) = solver(scheme);
        let mut st = FluidState::at_rest(&g);
        st.u.x.fill_with(&g, |p| {
            if ((p.y / h) as usize) % 2 == 0 {
                1.0
            } else {
                -1.0
            }
        });
        s.prepare(&mut st);
        let before = ux(&st, 0);
        s.step(&mut st, None, dt).unwrap();
        let ratio = ux(&st, 0) / before;
        assert!(
            (ratio - expect).abs() < 1e-10,
            "{scheme:?}: amplification {ratio:.6e}, expected {expect:.6e}"
        );
        // Every row of the mode, and no other component, is touched alike.
        for j in 0..N {
            let sign = if j % 2 == 0 { 1.0 } else { -1.0 };
            assert!(
                (ux(&st, j) - sign * expect).abs() < 1e-10,
                "{scheme:?} row {j}"
            );
        }
        assert!(st.u.y.max_abs() < 1e-12 && st.u.z.max_abs() < 1e-12);
    }
}

#[test]
fn smooth_mode_decay_is_second_order_with_cn_and_first_order_with_backward_euler() {
    let h = 1.0 / N as f64;
    let kh2 = 4.0 / (h * h) * (std::f64::consts::PI * h).sin().powi(2);
    let t_end = 0.05;
    let exact = (-kh2 * t_end).exp();
    for (scheme, min_order, max_order) in [
        (ViscousScheme::CrankNicolson, 1.9, 2.1),
        (ViscousScheme::BackwardEuler, 0.95, 1.1),
    ] {
        let mut rows = vec![];
        for steps in [10usize, 20, 40, 80] {
            let (mut s, g) = solver(scheme);
            let mut st = FluidState::at_rest(&g);
            st.u.x
                .fill_with(&g, |p| (2.0 * std::f64::consts::PI * p.y).sin());
            s.prepare(&mut st);
            // Amplitude from the row where sin is largest.
            let j = (0..N)
                .max_by(|&a, &b| ux(&st, a).abs().total_cmp(&ux(&st, b).abs()))
                .unwrap();
            let a0 = ux(&st, j);
            let dt = t_end / steps as f64;
            for _ in 0..steps {
                s.step(&mut st, None, dt).unwrap();
            }
            rows.push((dt, (ux(&st, j) / a0 - exact).abs()));
        }
        let table: String = rows
            .iter()
            .map(|(dt, e)| format!("dt = {dt:.4e}: error {e:.4e}\n"))
            .collect();
        for w in rows.windows(2) {
            let order = (w[0].1 / w[1].1).ln() / (w[0].0 / w[1].0).ln();
            assert!(
                order >= min_order && order <= max_order,
                "{scheme:?}: order {order:.3} outside [{min_order}, {max_order}]\n{table}"
            );
        }
    }
}
