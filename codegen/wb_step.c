/* A WB-MPC solve in C only, as hmpc's controller solves it: see wb_step.h. Part of the deployment tree of a robot
   with the WB-MPC (hmpc.deploy.tree), over its generated wb_* functions and wb_data.c. */

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "hmpc_models.h"
#include "wb_step.h"

enum { NP_AL = HMPC_WB_NP + HMPC_WB_NC + 1 }; /* a stage's inner parameters: p, lambda, rho */

int hmpc_wb_solver_init(hmpc_wb_solver *s, long long n) {
    memset(s, 0, sizeof *s);
    s->n = n;
    s->model = (hmpc_ddp_model){(hmpc_casadi_fn)wb_linearization, (hmpc_casadi_fn)wb_rollout,
                                wb_linearization_sparsity_out(1), wb_linearization_sparsity_out(3)};
    s->stage_model = calloc((size_t)n, sizeof(int));
    s->p_offset = malloc(sizeof(hmpc_int) * (size_t)(n + 2));
    s->y_offset = malloc(sizeof(hmpc_int) * (size_t)(n + 2));
    const long long np = n * NP_AL + HMPC_WB_NP_N, ny = n * HMPC_WB_NY_AL + HMPC_WB_NY_N;
    s->params = malloc(sizeof(double) * (size_t)np);
    s->refs = calloc((size_t)ny, sizeof(double));
    s->weights = malloc(sizeof(double) * (size_t)ny);
    s->alphas = malloc(sizeof(double) * (size_t)(hmpc_wb_ddp_options.max_iter + 1) *
                       (size_t)(hmpc_wb_al_options.max_outer + 1));
    if (!s->stage_model || !s->p_offset || !s->y_offset || !s->params || !s->refs || !s->weights || !s->alphas)
        return -1;
    hmpc_ddp_uniform_layout(n, NP_AL, HMPC_WB_NP_N, HMPC_WB_NY_AL, HMPC_WB_NY_N, hmpc_wb_weights, hmpc_wb_weights_N,
                            s->p_offset, s->y_offset, s->weights);
    hmpc_int sz[4] = {0, 0, 0, 0}, sz_h[4] = {0, 0, 0, 0};
    hmpc_max_work(wb_linearization_work, sz), hmpc_max_work(wb_rollout_work, sz);
    hmpc_max_work(wb_terminal_linearization_work, sz), hmpc_max_work(wb_terminal_cost_work, sz);
    hmpc_max_work(wb_constraint_work, sz_h);
    s->pb = (hmpc_ddp_problem){(int)n, HMPC_WB_NX, HMPC_WB_NU, HMPC_WB_NY_AL > HMPC_WB_NY_N ? HMPC_WB_NY_AL : HMPC_WB_NY_N,
                               1, &s->model, s->stage_model, (hmpc_casadi_fn)wb_terminal_linearization,
                               wb_terminal_linearization_sparsity_out(1), (hmpc_casadi_fn)wb_terminal_cost,
                               s->p_offset, s->y_offset, sz[0], sz[1], sz[2], sz[3]};
    s->stage_c = (hmpc_ddp_constraint){HMPC_WB_NC, (hmpc_casadi_fn)wb_constraint, hmpc_wb_lower, hmpc_wb_upper};
    s->ap = (hmpc_ddp_al_problem){&s->pb, &s->stage_c, {0, NULL, NULL, NULL}, sz_h[0], sz_h[1], sz_h[2], sz_h[3]};
    s->work = malloc(hmpc_ddp_al_work_size(&s->ap));
    return s->work ? 0 : -1;
}

void hmpc_wb_solver_free(hmpc_wb_solver *s) {
    free(s->stage_model), free(s->p_offset), free(s->y_offset), free(s->params), free(s->refs);
    free(s->weights), free(s->alphas), free(s->work);
    memset(s, 0, sizeof *s);
}

void hmpc_wb_cold_start(long long n, const double *x0, const double *targets, double *xs, double *us, double *lam,
                        double *rho) {
    for (long long i = 0; i <= n; ++i) memcpy(xs + i * HMPC_WB_NX, x0, sizeof(double) * HMPC_WB_NX);
    memset(us, 0, sizeof(double) * (size_t)(n * HMPC_WB_NU));
    for (long long k = 0; k < n; ++k)
        for (int i = 0; i < 12; ++i)
            us[k * HMPC_WB_NU + hmpc_wb_wrench_inputs[i]] = targets[k * HMPC_WB_TARGETS_OUT + hmpc_wb_wrench_targets[i]];
    memset(lam, 0, sizeof(double) * (size_t)(n * HMPC_WB_NC));
    *rho = hmpc_wb_rho0;
}

int hmpc_wb_solve(hmpc_wb_solver *s, const double *x0, const double *params, const double *refs, double *xs,
                  double *us, double *lam, double *rho, double previous, double *gains, hmpc_ddp_result *res,
                  hmpc_ddp_al_result *ares) {
    hmpc_ddp_al_inner_data(&s->pb, HMPC_WB_NP, HMPC_WB_NC, HMPC_WB_NY, HMPC_WB_NP_N, HMPC_WB_NY_N, params, lam, *rho,
                           refs, s->params, s->refs); /* the inner problem: (p, lambda, rho), references (r, 0) */
    memset(res, 0, sizeof *res);
    res->alphas = s->alphas;
    int status = hmpc_ddp_solve_al(&s->ap, &hmpc_wb_ddp_options, &hmpc_wb_al_options, x0, s->params, s->refs,
                                   s->weights, rho, previous, xs, us, gains, res, ares, s->work);
    hmpc_ddp_al_multipliers(&s->pb, HMPC_WB_NP, HMPC_WB_NC, s->params, lam);
    return status;
}
