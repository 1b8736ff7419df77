/* A WB-MPC problem from a CD-MPC plan and a measured state, in C only: see wb_problem.h. Part of the deployment
   tree of a robot with the WB-MPC (hmpc.deploy.tree), over its generated wb_stage_problem and wb_pack_state. */

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "hmpc_models.h"
#include "wb_problem.h"

/* f's work arrays, allocated at once: the pointer arrays, then iw, then w. */
typedef struct {
    const casadi_real **arg;
    casadi_real **res;
    casadi_int *iw;
    casadi_real *w;
    void *block;
} fn_work;

static int work_alloc(int (*work)(casadi_int *, casadi_int *, casadi_int *, casadi_int *), fn_work *wk) {
    casadi_int n_arg, n_res, n_iw, n_w;
    if (work(&n_arg, &n_res, &n_iw, &n_w)) return -1;
    const size_t pointers = sizeof(void *) * (size_t)(n_arg + n_res);
    const size_t ints = sizeof(casadi_int) * (size_t)(n_iw > 0 ? n_iw : 1);
    wk->block = malloc(pointers + ints + sizeof(casadi_real) * (size_t)(n_w > 0 ? n_w : 1));
    if (!wk->block) return -1;
    wk->arg = (const casadi_real **)wk->block;
    wk->res = (casadi_real **)((char *)wk->block + sizeof(void *) * (size_t)n_arg);
    wk->iw = (casadi_int *)((char *)wk->block + pointers);
    wk->w = (casadi_real *)((char *)wk->block + pointers + ints);
    return 0;
}

int hmpc_wb_problem(const hmpc_gather *g, double t0, double dt, long long n, const double *state,
                    const double *r_bar, double *columns, double *targets, double *params, double *refs,
                    double *x0) {
    fn_work stage, pack;
    double *y = malloc(sizeof(double) * HMPC_WB_NY);
    int status = -1;
    stage.block = pack.block = NULL;
    if (!y || work_alloc(wb_stage_problem_work, &stage) || work_alloc(wb_pack_state_work, &pack)) goto done;
    hmpc_wb_gather(g, t0, dt, n + 1, r_bar, columns);
    for (long long i = 0; i <= n; ++i) {
        stage.arg[0] = columns + i * g->width;
        stage.res[0] = targets + i * HMPC_WB_TARGETS_OUT;
        stage.res[1] = params + i * HMPC_WB_NP;
        stage.res[2] = i < n ? refs + i * HMPC_WB_NY : y; /* the terminal's: the first HMPC_WB_NY_N of the last */
        if (wb_stage_problem(stage.arg, stage.res, stage.iw, stage.w, 0)) goto done;
    }
    memcpy(refs + n * HMPC_WB_NY, y, sizeof(double) * HMPC_WB_NY_N);
    pack.arg[0] = state;
    pack.arg[1] = r_bar; /* row-major R̄ read column-major: R̄', as wb_pack_state takes it */
    pack.res[0] = x0;
    status = wb_pack_state(pack.arg, pack.res, pack.iw, pack.w, 0) ? -1 : 0;
done:
    free(y);
    free(stage.block);
    free(pack.block);
    return status;
}

int hmpc_wb_warm_start(double t0, double dt, long long n, const double *x0, const double *r_bar, double t0_prev,
                       const double *xs_prev, const double *us_prev, const double *lam_prev,
                       const double *r_bar_prev, double *xs, double *us, double *lam) {
    fn_work rebase;
    if (work_alloc(wb_rebase_work, &rebase)) return -1;
    double turn[9], q[3]; /* M = R-bar_prev R-bar' (column-major, as CasADi reads it) */
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c)
            turn[r + 3 * c] = r_bar_prev[3 * r] * r_bar[3 * c] + r_bar_prev[3 * r + 1] * r_bar[3 * c + 1] +
                              r_bar_prev[3 * r + 2] * r_bar[3 * c + 2];
    int status = 0;
    for (long long i = 0; i <= n && !status; ++i) {
        const double s = (t0 + dt * (double)i - t0_prev) / dt;
        double k = floor(s);
        k = k < 0.0 ? 0.0 : k > (double)(n - 1) ? (double)(n - 1) : k;
        double a = s - k;
        a = a < 0.0 ? 0.0 : a > 1.0 ? 1.0 : a;
        const long long j = (long long)k;
        double *x = xs + i * HMPC_WB_NX;
        const double *x_j = xs_prev + j * HMPC_WB_NX, *x_next = x_j + HMPC_WB_NX;
        for (int e = 0; e < HMPC_WB_NX; ++e) x[e] = (1.0 - a) * x_j[e] + a * x_next[e];
        if (i < n) {
            memcpy(us + i * HMPC_WB_NU, us_prev + j * HMPC_WB_NU, sizeof(double) * HMPC_WB_NU);
            memcpy(lam + i * HMPC_WB_NC, lam_prev + j * HMPC_WB_NC, sizeof(double) * HMPC_WB_NC);
        }
        memcpy(q, x + HMPC_WB_X_Q, sizeof q);
        rebase.arg[0] = q, rebase.arg[1] = turn, rebase.res[0] = x + HMPC_WB_X_Q;
        status = wb_rebase(rebase.arg, rebase.res, rebase.iw, rebase.w, 0) ? -1 : 0;
    }
    memcpy(xs, x0, sizeof(double) * HMPC_WB_NX);
    free(rebase.block);
    return status;
}
