/* hmpc_wb_problem: a WB-MPC problem from a CD-MPC plan and a measured state, in C only (wb_problem.c). */
#ifndef HMPC_WB_PROBLEM_H
#define HMPC_WB_PROBLEM_H

#include "gather.h"

#ifdef __cplusplus
extern "C" {
#endif

/* The problem of the WB-MPC solve starting at t0 [s] over n stages of dt [s] (stage times t0 + i dt, i <= n), as
   hmpc.mpc.wb.WholeBodyMPC.problem builds it: the stage columns gathered from the plan and the reference table
   (`g`, hmpc_wb_gather) with R̄ = r_bar (3 x 3 row-major: the measured base rotation), then per stage time
   wb_stage_problem (its targets, parameters p and normalized references y_ref), and the initial state
   x0 = wb_pack_state(state, r_bar) from the measured state (RobotState.vector: p, quaternion (w, x, y, z), θ,
   v, ω, θ̇). Outputs, row-major: columns (n + 1) x g->width, targets (n + 1) x HMPC_WB_TARGETS_OUT, params
   (n + 1) x HMPC_WB_NP (the last the terminal's), refs n x HMPC_WB_NY then HMPC_WB_NY_N (the terminal's), x0
   HMPC_WB_NX. Returns 0, -1 if a work array could not be allocated or a function failed. Thread safe. */
int hmpc_wb_problem(const hmpc_gather *g, double t0, double dt, long long n, const double *state,
                    const double *r_bar, double *columns, double *targets, double *params, double *refs,
                    double *x0);

/* The initial guess of a solve warm-started from the previous solution, as hmpc.mpc.wb.WholeBodyMPC.initial_guess
   and its multipliers' start: that solution (xs_prev (n + 1) x HMPC_WB_NX, us_prev n x HMPC_WB_NU, lam_prev
   n x HMPC_WB_NC, started at t0_prev, with steps of dt, its base rotation r_bar_prev) resampled at the new stage
   times t0 + i dt: stage k = floor(s) and fraction a = s - k of s = (t - t0_prev) / dt, both clamped to the
   horizon; x = (1 - a) x_k + a x_(k+1), u = u_k, lambda = lambda_k; the base rotations re-expressed for the new
   R-bar r_bar (wb_rebase with M = R-bar_prev R-bar'), and x_0 = x0 (the problem's, hmpc_wb_problem). Outputs
   xs (n + 1) x HMPC_WB_NX, us n x HMPC_WB_NU, lam n x HMPC_WB_NC, row-major. Returns 0, -1 on a failure. */
int hmpc_wb_warm_start(double t0, double dt, long long n, const double *x0, const double *r_bar, double t0_prev,
                       const double *xs_prev, const double *us_prev, const double *lam_prev,
                       const double *r_bar_prev, double *xs, double *us, double *lam);

#ifdef __cplusplus
} /* extern "C" */
#endif

#endif /* HMPC_WB_PROBLEM_H */
