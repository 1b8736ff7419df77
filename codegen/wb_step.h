/* hmpc_wb_solve: a WB-MPC solve in C only, as the controller solves it (wb_step.c); with hmpc_wb_problem and
   hmpc_wb_warm_start (wb_problem.h), a WB-MPC step from a CD-MPC plan and a measured state. */
#ifndef HMPC_WB_STEP_H
#define HMPC_WB_STEP_H

#include "ddp.h"

#ifdef __cplusplus
extern "C" {
#endif

/* What the controller solves with (wb_data.c, written by hmpc.deploy.tree from its options and weights). */
extern const double hmpc_wb_weights[];   /* HMPC_WB_NY_AL: the inner stage's output weights (the WB-MPC's, then 1s) */
extern const double hmpc_wb_weights_N[]; /* HMPC_WB_NY_N: the terminal's */
extern const double hmpc_wb_lower[], hmpc_wb_upper[]; /* HMPC_WB_NC: the stage constraint's bounds */
extern const hmpc_ddp_options hmpc_wb_ddp_options;   /* its DDP options (iterations, tolerance, ...) */
extern const hmpc_ddp_al_options hmpc_wb_al_options; /* and its augmented Lagrangian's */
extern const double hmpc_wb_rho0;                    /* the first penalty */
/* a cold start's inputs: the reference wrenches, entry i of u at hmpc_wb_wrench_inputs[i] from the stage's
   targets (hmpc_wb_problem) at hmpc_wb_wrench_targets[i] */
extern const int hmpc_wb_wrench_inputs[12], hmpc_wb_wrench_targets[12];

/* A solver of WB-MPC problems over n stages: the DDP problem of the generated wb_* functions and the memory of
   one solve at a time (one per thread). */
typedef struct {
    long long n;
    hmpc_ddp_model model;
    hmpc_ddp_problem pb;
    hmpc_ddp_constraint stage_c;
    hmpc_ddp_al_problem ap;
    int *stage_model;
    hmpc_int *p_offset, *y_offset;
    double *params, *refs, *weights, *alphas; /* the inner problem's data */
    void *work;
} hmpc_wb_solver;

/* Make s for n stages; 0, or -1 if memory ran out (then hmpc_wb_solver_free(s) frees what was made). */
int hmpc_wb_solver_init(hmpc_wb_solver *s, long long n);
void hmpc_wb_solver_free(hmpc_wb_solver *s);

/* A cold start (no previous solution): the measured state held, the reference wrenches from the targets ((n + 1)
   x HMPC_WB_TARGETS_OUT, hmpc_wb_problem's), zero multipliers (n x HMPC_WB_NC) and the first penalty. */
void hmpc_wb_cold_start(long long n, const double *x0, const double *targets, double *xs, double *us, double *lam,
                        double *rho);

/* Solve the problem (x0, params (n + 1) x HMPC_WB_NP, refs n x HMPC_WB_NY then HMPC_WB_NY_N: hmpc_wb_problem's)
   from the guess (xs, us; hmpc_wb_cold_start or hmpc_wb_warm_start), overwritten by the solution, with the
   multipliers lam (n x HMPC_WB_NC, overwritten by the final ones) and penalty *rho (overwritten: the next solve's);
   previous: the last solve's violation (INFINITY for a cold start). gains: n x HMPC_WB_NU x HMPC_WB_NX. Returns the
   status (HMPC_DDP_*), res and ares the solve's figures. */
int hmpc_wb_solve(hmpc_wb_solver *s, const double *x0, const double *params, const double *refs, double *xs,
                  double *us, double *lam, double *rho, double previous, double *gains, hmpc_ddp_result *res,
                  hmpc_ddp_al_result *ares);

#ifdef __cplusplus
} /* extern "C" */
#endif

#endif /* HMPC_WB_STEP_H */
