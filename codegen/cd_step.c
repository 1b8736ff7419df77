/* The CD-MPC's solve at a key frame switch in C only, as hmpc's controller makes it: see cd_step.h. Part of the
   deployment tree of a robot (hmpc.deploy.tree), over its generated cd_* functions and cd_data.c. */

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "cd_step.h"
#include "hmpc_models.h"

enum { NP_AL = HMPC_CD_NP + HMPC_CD_NC + 1 }; /* a stage's inner parameters: p, lambda, rho */

int hmpc_cd_solver_init(hmpc_cd_solver *s, long long n) {
    memset(s, 0, sizeof *s);
    s->n = n;
    s->model = (hmpc_ddp_model){(hmpc_casadi_fn)cd_linearization, (hmpc_casadi_fn)cd_rollout,
                                cd_linearization_sparsity_out(1), cd_linearization_sparsity_out(3)};
    s->stage_model = malloc(sizeof(int) * (size_t)n);
    s->stage_c = malloc(sizeof(hmpc_ddp_constraint) * (size_t)n);
    s->p_offset = malloc(sizeof(hmpc_int) * (size_t)(n + 2));
    s->y_offset = malloc(sizeof(hmpc_int) * (size_t)(n + 2));
    const long long np = n * NP_AL + HMPC_CD_NP_N, ny = n * HMPC_CD_NY_AL + HMPC_CD_NY_N;
    s->params = malloc(sizeof(double) * (size_t)(np + 1));
    s->refs = calloc((size_t)ny, sizeof(double));
    s->weights = malloc(sizeof(double) * (size_t)ny);
    s->lower = malloc(sizeof(double) * (size_t)(n * HMPC_CD_NC));
    s->upper = malloc(sizeof(double) * (size_t)(n * HMPC_CD_NC));
    s->max_iter = hmpc_cd_first_iterations > hmpc_cd_ddp_options.max_iter ? hmpc_cd_first_iterations
                                                                          : hmpc_cd_ddp_options.max_iter;
    s->alphas = malloc(sizeof(double) * (size_t)(s->max_iter + 1) * (size_t)(hmpc_cd_al_options.max_outer + 1));
    if (!s->stage_model || !s->stage_c || !s->p_offset || !s->y_offset || !s->params || !s->refs || !s->weights ||
        !s->lower || !s->upper || !s->alphas)
        return -1;
    hmpc_ddp_uniform_layout(n, NP_AL, HMPC_CD_NP_N, HMPC_CD_NY_AL, HMPC_CD_NY_N, hmpc_cd_weights, hmpc_cd_weights_N,
                            s->p_offset, s->y_offset, s->weights);
    for (long long k = 0; k < n; ++k) { /* one model of the same functions per stage, each with its bounds */
        s->stage_model[k] = (int)k;
        s->stage_c[k] = (hmpc_ddp_constraint){HMPC_CD_NC, (hmpc_casadi_fn)cd_constraint, s->lower + k * HMPC_CD_NC,
                                              s->upper + k * HMPC_CD_NC};
    }
    hmpc_int sz[4] = {0, 0, 0, 0}, sz_h[4] = {0, 0, 0, 0};
    hmpc_max_work(cd_linearization_work, sz), hmpc_max_work(cd_rollout_work, sz);
    hmpc_max_work(cd_terminal_linearization_work, sz), hmpc_max_work(cd_terminal_cost_work, sz);
    hmpc_max_work(cd_constraint_work, sz_h);
    /* n models that share the functions: the solver keeps n copies of their patterns (a few kB) */
    hmpc_ddp_model *models = malloc(sizeof(hmpc_ddp_model) * (size_t)n);
    if (!models) return -1;
    for (long long k = 0; k < n; ++k) models[k] = s->model;
    s->pb = (hmpc_ddp_problem){(int)n, HMPC_CD_NX, HMPC_CD_NU, HMPC_CD_NY_AL > HMPC_CD_NY_N ? HMPC_CD_NY_AL : HMPC_CD_NY_N,
                               (int)n, models, s->stage_model, (hmpc_casadi_fn)cd_terminal_linearization,
                               cd_terminal_linearization_sparsity_out(1), (hmpc_casadi_fn)cd_terminal_cost,
                               s->p_offset, s->y_offset, sz[0], sz[1], sz[2], sz[3]};
    s->ap = (hmpc_ddp_al_problem){&s->pb, s->stage_c, {0, NULL, NULL, NULL}, sz_h[0], sz_h[1], sz_h[2], sz_h[3]};
    s->work = malloc(hmpc_ddp_al_work_size(&s->ap));
    return s->work ? 0 : -1;
}

void hmpc_cd_solver_free(hmpc_cd_solver *s) {
    free((void *)s->pb.models), free(s->stage_model), free(s->stage_c), free(s->p_offset), free(s->y_offset);
    free(s->params), free(s->refs), free(s->weights), free(s->lower), free(s->upper), free(s->alphas), free(s->work);
    memset(s, 0, sizeof *s);
}

int hmpc_cd_start(long long n, long long shift, const double *x_ref, const double *u_ref, const int *stance0,
                  const double *feet, const double *xs_prev, const double *us_prev, const double *lam_prev,
                  double rho_prev, double *x0, double *xs, double *us, double *lam, double *rho) {
    const size_t nx = HMPC_CD_NX, nu = HMPC_CD_NU, nc = HMPC_CD_NC, D = sizeof(double);
    if (!xs_prev) { /* a cold start: the reference */
        memcpy(xs, x_ref, D * (size_t)(n + 1) * nx);
        memcpy(us, u_ref, D * (size_t)n * nu);
        memset(lam, 0, D * (size_t)n * nc);
        *rho = hmpc_cd_rho0;
    } else {
        if (shift < 1 || shift > n) return -1;
        const size_t keep = (size_t)(n - shift); /* intervals the previous plan covers */
        memcpy(xs, xs_prev + shift * nx, D * (keep + 1) * nx);
        memcpy(xs + (keep + 1) * nx, x_ref + (keep + 1) * nx, D * (size_t)shift * nx);
        memcpy(us, us_prev + shift * nu, D * keep * nu);
        memcpy(us + keep * nu, u_ref + keep * nu, D * (size_t)shift * nu);
        memcpy(lam, lam_prev + shift * nc, D * keep * nc);
        memset(lam + keep * nc, 0, D * (size_t)shift * nc);
        *rho = rho_prev;
    }
    if (feet) {
        const int at[2] = {HMPC_CD_X_LEFT_POS, HMPC_CD_X_RIGHT_POS};
        for (int i = 0; i < 2; ++i)
            if (stance0[i]) memcpy(xs + at[i], feet + 3 * i, 3 * D);
    }
    memcpy(x0, xs, D * nx);
    return 0;
}

int hmpc_cd_solve(hmpc_cd_solver *s, int max_iter, const double *x0, const double *params, const double *refs,
                  const double *lower, const double *upper, double *xs, double *us, double *lam, double *rho,
                  double previous, double *gains, hmpc_ddp_result *res, hmpc_ddp_al_result *ares) {
    const long long n = s->n;
    if (max_iter < 0 || max_iter > s->max_iter) return HMPC_DDP_EVAL_FAILED;
    hmpc_ddp_al_inner_data(&s->pb, HMPC_CD_NP, HMPC_CD_NC, HMPC_CD_NY, HMPC_CD_NP_N, HMPC_CD_NY_N, params, lam, *rho,
                           refs, s->params, s->refs); /* the inner problem: (p, lambda, rho), references (r, 0) */
    memcpy(s->lower, lower, sizeof(double) * (size_t)(n * HMPC_CD_NC));
    memcpy(s->upper, upper, sizeof(double) * (size_t)(n * HMPC_CD_NC));
    hmpc_ddp_options opt = hmpc_cd_ddp_options;
    opt.max_iter = max_iter;
    memset(res, 0, sizeof *res);
    res->alphas = s->alphas;
    int status = hmpc_ddp_solve_al(&s->ap, &opt, &hmpc_cd_al_options, x0, s->params, s->refs, s->weights, rho,
                                   previous, xs, us, gains, res, ares, s->work);
    hmpc_ddp_al_multipliers(&s->pb, HMPC_CD_NP, HMPC_CD_NC, s->params, lam);
    return status;
}
