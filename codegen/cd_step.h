/* hmpc_cd_start / hmpc_cd_solve: the CD-MPC's solve at a key frame switch in C only, as hmpc's controller makes
   it (cd_step.c; hmpc.mpc.cd.CentroidalMPC.solve): the window's start from the previous plan and the measured soles,
   then the constrained DDP solve with the tree's weights and options (cd_data.c). */
#ifndef HMPC_CD_STEP_H
#define HMPC_CD_STEP_H

#include "ddp.h"

#ifdef __cplusplus
extern "C" {
#endif

/* What the controller solves with (cd_data.c, written by hmpc.deploy.tree from its options and weights). */
extern const double hmpc_cd_weights[];   /* HMPC_CD_NY_AL: the inner stage's output weights (the CD-MPC's, then 1s) */
extern const double hmpc_cd_weights_N[]; /* HMPC_CD_NY_N: the terminal's */
extern const hmpc_ddp_options hmpc_cd_ddp_options;   /* its DDP options; max_iter: a solve's after the first */
extern const int hmpc_cd_first_iterations;           /* the first solve's iteration limit (a cold start) */
extern const hmpc_ddp_al_options hmpc_cd_al_options; /* and its augmented Lagrangian's */
extern const double hmpc_cd_rho0;                    /* the first penalty */

/* A solver of CD-MPC windows of n key frame intervals: the DDP problem of the generated cd_* functions, one
   constraint per stage (each interval's bounds follow its contact kinds) and the memory of one solve. */
typedef struct {
    long long n;
    hmpc_ddp_model model;
    hmpc_ddp_problem pb;
    hmpc_ddp_constraint *stage_c; /* n: every stage its own bounds, lower and upper below */
    hmpc_ddp_al_problem ap;
    int *stage_model;
    hmpc_int *p_offset, *y_offset;
    double *params, *refs, *weights, *lower, *upper, *alphas; /* the inner problem's data */
    int max_iter;  /* the most iterations a solve may take: max(hmpc_cd_first_iterations, hmpc_cd_ddp_options') */
    void *work;
} hmpc_cd_solver;

/* Make s for n intervals; 0, or -1 if memory ran out (then hmpc_cd_solver_free(s) frees what was made). */
int hmpc_cd_solver_init(hmpc_cd_solver *s, long long n);
void hmpc_cd_solver_free(hmpc_cd_solver *s);

/*
 * The start of a window of n intervals: x0, the guess (xs (n + 1) x HMPC_CD_NX, us n x HMPC_CD_NU), the multipliers
 * lam (n x HMPC_CD_NC) and the penalty *rho. With the previous plan (xs_prev, us_prev, lam_prev, rho_prev of a
 * window `shift` >= 1 key frames earlier, 1 <= shift <= n): x0 its prediction xs_prev[shift], the guess its rest
 * then the window's reference x_ref ((n + 1) x NX), u_ref (n x NU) for the last `shift` intervals, its multipliers
 * shifted with zeros after them, its penalty. Without (xs_prev NULL, a cold start): x0 and the guess the reference,
 * zero multipliers, hmpc_cd_rho0. feet (2 x 3: the measured left and right sole origins [m, world], or NULL) replace
 * the start of each foot in stance over the first interval (stance0: left, right). Returns 0, or -1 for a bad shift.
 */
int hmpc_cd_start(long long n, long long shift, const double *x_ref, const double *u_ref, const int *stance0,
                  const double *feet, const double *xs_prev, const double *us_prev, const double *lam_prev,
                  double rho_prev, double *x0, double *xs, double *us, double *lam, double *rho);

/*
 * Solve the window (x0; params n x HMPC_CD_NP, refs n x HMPC_CD_NY then HMPC_CD_NY_N, the constraint bounds lower,
 * upper n x HMPC_CD_NC: hmpc.mpc.cd.CentroidalMPC.window_reference's, per choreography) from the start (xs, us, lam,
 * *rho: hmpc_cd_start's), overwritten by the solution, its final multipliers and the next solve's penalty, in at
 * most max_iter iterations (hmpc_cd_ddp_options.max_iter, or hmpc_cd_first_iterations for the first solve; at most
 * s->max_iter);
 * previous: the last solve's violation (ares->violation; INFINITY for a cold start). gains: n x NU x NX. Returns the
 * status (HMPC_DDP_*; HMPC_DDP_EVAL_FAILED for max_iter out of range), res and ares the solve's figures.
 */
int hmpc_cd_solve(hmpc_cd_solver *s, int max_iter, const double *x0, const double *params, const double *refs,
                  const double *lower, const double *upper, double *xs, double *us, double *lam, double *rho,
                  double previous, double *gains, hmpc_ddp_result *res, hmpc_ddp_al_result *ares);

#ifdef __cplusplus
} /* extern "C" */
#endif

#endif /* HMPC_CD_STEP_H */
