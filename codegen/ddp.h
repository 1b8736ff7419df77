/*
 * hmpc: one solve of the Gauss-Newton multiple-shooting DDP in plain C99.
 *
 * The same algorithm, in the same order, as hmpc/solvers/ddp.py (the readable reference; read its
 * module docstring for the maths). The model functions are CasADi-generated C (hmpc.codegen), called
 * through the standard CasADi C API fn(arg, res, iw, w, mem); this file only needs their pointers.
 *
 * Storage: matrices are column-major (CasADi's layout); the Jacobians of the model functions are sparse,
 * in CasADi's compressed column format (their patterns are given with the models, see hmpc_ddp_model).
 * Trajectories are row per stage: xs (N+1) x nx, us N x nu, gains N x nu x nx (row-major per stage,
 * numpy's (N, nu, nx) C order). All memory is provided by the caller (hmpc_ddp_work_size bytes of
 * workspace per concurrent solve); nothing is global, so solves on different workspaces may run on
 * different threads.
 */
#ifndef HMPC_DDP_H
#define HMPC_DDP_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

/* casadi_int of hmpc's generated code (hmpc.codegen.generate_source) */
typedef long long hmpc_int;

/* The CasADi C API of one generated function. */
typedef int (*hmpc_casadi_fn)(const double **arg, double **res, hmpc_int *iw, double *w, int mem);

/*
 * A sparsity pattern as CasADi's generated code stores it (fn_sparsity_out): nrow, ncol, then either
 * colind[0..ncol] and row[0..nnz-1] (compressed columns, rows sorted), or the single entry 1 for a dense
 * matrix.
 */
typedef const hmpc_int *hmpc_sparsity;

/* The generated functions of one stage model (hmpc.solvers.ddp._build_stage) and their Jacobian patterns. */
typedef struct {
    hmpc_casadi_fn lin;  /* (x, u, p, ref, w) -> F, F_z, r, r_zT: z = (x, u), F_z = [F_x F_u] (nx x nz) and
                            r_zT = [r_x r_u]' (nz x ny) sparse, F and r dense */
    hmpc_casadi_fn roll; /* (x^, x, u, k, K (nu x nx, row by row), d+, p, ref, w, alpha) -> x^+, u^,
                            1/2 |r(x^, u^)|^2 */
    hmpc_sparsity sp_Fz, sp_rzT; /* the patterns of lin's outputs F_z and r_zT */
} hmpc_ddp_model;

/* The structure of an OCP: sizes, models, which model each stage uses. Read only during a solve. */
typedef struct {
    int N, nx, nu;
    int ny_max;                 /* largest output size of the stage models and the terminal */
    int n_models;               /* entries of models */
    const hmpc_ddp_model *models;
    const int *stage_model;     /* N: index into models of each stage */
    hmpc_casadi_fn term_lin;    /* (x, p, ref, w) -> r, r_xT (nx x ny, sparse) */
    hmpc_sparsity term_sp_rxT;  /* the pattern of r_xT */
    hmpc_casadi_fn term_cost;   /* (x, p, ref, w) -> 1/2 |r|^2 */
    const hmpc_int *p_offset;   /* N+2: parameters of stage k (k = N: terminal) at params[p_offset[k]] */
    const hmpc_int *y_offset;   /* N+2: references and weights of stage k at refs/weights[y_offset[k]] */
    hmpc_int sz_arg, sz_res, sz_iw, sz_w; /* maxima of the generated functions' work sizes */
} hmpc_ddp_problem;

/* The figures of one iteration given to a callback, in this order (hmpc.solvers.callbacks.Iteration). */
enum { HMPC_DDP_FIGURES = 6 }; /* iteration (1, 2, ...), cost, max |defect|, max |Q_u| (NaN: no backward pass
                                  at the iterate), step length (0: rejected), mu */

/* Called at the end of every iteration with HMPC_DDP_FIGURES numbers of the iterate it produced. */
typedef void (*hmpc_ddp_callback)(void *user, const double *figures);

/* hmpc.solvers.ddp.DDPOptions (max_iter and tol as given to one solve). */
typedef struct {
    int max_iter;
    double tol, mu0, mu_min, mu_max, mu_factor, alpha_min, accept_ratio, merit_rho;
    int final_expansion; /* 0: a solve that ends on max_iter keeps the last backward pass's gains */
    hmpc_ddp_callback callback; /* NULL (no call), or called once per iteration */
    void *user;                 /* passed to callback */
} hmpc_ddp_options;

enum {
    HMPC_DDP_EVAL_FAILED = -1,           /* a generated function returned nonzero */
    HMPC_DDP_CONVERGED = 0,
    HMPC_DDP_MAX_ITER = 1,
    HMPC_DDP_REGULARIZATION_EXCEEDED = 2,
    HMPC_DDP_LINE_SEARCH_FAILED = 3
};

typedef struct {
    int status, iterations;
    int has_policy;      /* 0: the last backward pass failed (gains and stationarity undefined) */
    int n_alphas;
    double cost, max_defect, stationarity, mu, merit_nu;
    double *alphas;      /* caller's buffer of max_iter entries: accepted step sizes */
} hmpc_ddp_result;

/* Bytes of workspace one solve of this problem needs. */
size_t hmpc_ddp_work_size(const hmpc_ddp_problem *pb);

/*
 * Solve from the guess in (xs, us), which are overwritten with the result; gains (N x nu x nx) receive
 * the feedback of the last backward pass. x0: nx; params, refs, weights: the stages' data concatenated
 * (offsets in pb). work: hmpc_ddp_work_size(pb) bytes, 8-byte aligned. Returns res->status.
 */
int hmpc_ddp_solve(const hmpc_ddp_problem *pb, const hmpc_ddp_options *opt, const double *x0,
                   const double *params, const double *refs, const double *weights, double *xs, double *us,
                   double *gains, hmpc_ddp_result *res, void *work);

/* ------------------------------------------------------------------ constrained OCPs: augmented Lagrangian */

/*
 * An OCP with constraints lower <= h_k(x_k, u_k, p_k) <= upper (terminal: h_N(x_N, p_N); hmpc.ocp.Constraint),
 * solved by the augmented Lagrangian of hmpc/solvers/ddp.py (its module docstring): hmpc_ddp_solve, unchanged,
 * solves the inner problem, whose models (hmpc.solvers.ddp.augmented) have the parameters (p, lambda (nc), rho)
 * and the outputs (y, r_c), r_c = sqrt(rho) (max(0, h - upper + lambda/rho) + min(0, h - lower + lambda/rho)),
 * with reference 0 and weight 1; between inner solves the multipliers are updated, lambda <- rho (max(..) +
 * min(..)), and rho raised when the violation fell less than 4x.
 */

/* The constraint of one model: nc rows (0: none, h NULL). */
typedef struct {
    int nc;
    hmpc_casadi_fn h;             /* stage: (x, u, p) -> h (nc); terminal: (x, p) -> h (p: the model's own) */
    const double *lower, *upper;  /* nc each, -INFINITY / INFINITY where unbounded */
} hmpc_ddp_constraint;

/* A constrained OCP: the inner problem and the constraints. Read only during a solve. */
typedef struct {
    const hmpc_ddp_problem *inner;            /* the augmented models: parameters (p, lambda, rho) where nc > 0 */
    const hmpc_ddp_constraint *constraints;   /* inner->n_models: the constraint of each stage model */
    hmpc_ddp_constraint terminal;
    hmpc_int sz_arg, sz_res, sz_iw, sz_w;      /* maxima of the h functions' work sizes */
} hmpc_ddp_al_problem;

/* hmpc.solvers.ddp.DDPOptions of the outer loop. */
typedef struct {
    double constraint_tol, rho_factor, rho_max;
    int max_outer;
} hmpc_ddp_al_options;

enum { HMPC_DDP_MAX_OUTER = 4 }; /* a status: max_outer outer iterations without convergence */
enum { HMPC_DDP_AL_FIGURES = 7 }; /* a constrained solve's callback: HMPC_DDP_FIGURES (the inner problem's cost,
                                     iterations counted on over the outer ones), then the iterate's violation */

typedef struct {
    int status, outer_iterations;
    double violation;  /* max over the rows of how far h lies outside its bounds, at the result */
    double cost;       /* the OCP's cost at the result (the inner cost without the penalty 1/2 |r_c|^2) */
    double rho;        /* the final penalty */
} hmpc_ddp_al_result;

/* Bytes of workspace one constrained solve needs. */
size_t hmpc_ddp_al_work_size(const hmpc_ddp_al_problem *pb);

/*
 * Solve the constrained OCP from the guess in (xs, us) (overwritten with the result). params: the inner
 * problem's parameters, per stage (p_k, lambda_k, rho) where nc_k > 0 (p_k alone where 0): lambda_k is read as
 * the starting multipliers and overwritten with the final ones (signed: > 0 at an active upper bound); the rho
 * entries are set to *rho, and *rho receives the penalty for a warm start of the next solve (raised after the
 * last outer iteration too, where its violation fell less than 4x). previous: the violation the first outer
 * iteration must reduce 4x to keep rho (INFINITY; a warm start: the last solve's). refs, weights: the inner problem's (those of the
 * OCP followed, per constrained stage, by nc zeros and nc ones). res: the last inner solve's figures, but for
 * iterations (their total) and alphas (every accepted step; max_outer * max_iter entries). opt->callback, if
 * set, receives HMPC_DDP_AL_FIGURES numbers per iteration. Returns ares->status (an HMPC_DDP_* code).
 */
int hmpc_ddp_solve_al(const hmpc_ddp_al_problem *pb, const hmpc_ddp_options *opt, const hmpc_ddp_al_options *al,
                      const double *x0, double *params, const double *refs, const double *weights, double *rho,
                      double previous, double *xs, double *us, double *gains, hmpc_ddp_result *res,
                      hmpc_ddp_al_result *ares, void *work);

/*
 * The inner problem's data of an OCP whose N stages have np parameters, nc constraint rows and ny outputs each (the
 * terminal np_N parameters, ny_N outputs, no constraint), laid out by inner->p_offset and ->y_offset: stage k's
 * (p_k, lambda_k, rho) from params (N x np, then np_N), lam (N x nc) and rho, its references from refs (N x ny,
 * then ny_N; the nc zeros after a stage's references are left as they are). hmpc_ddp_al_multipliers copies the
 * multipliers back out of the inner parameters (after a solve: the final ones) into lam.
 */
void hmpc_ddp_al_inner_data(const hmpc_ddp_problem *inner, int np, int nc, int ny, int np_N, int ny_N,
                            const double *params, const double *lam, double rho, const double *refs,
                            double *inner_params, double *inner_refs);
void hmpc_ddp_al_multipliers(const hmpc_ddp_problem *inner, int np, int nc, const double *inner_params, double *lam);

/*
 * The layout of an inner problem whose N stages share one model's sizes (np_al parameters, ny_al outputs each; the
 * terminal np_N, ny_N): p_offset and y_offset (N + 2 entries each, as hmpc_ddp_problem reads them) and the weights,
 * w (ny_al) repeated for every stage, then w_N (ny_N).
 */
void hmpc_ddp_uniform_layout(hmpc_int N, int np_al, int np_N, int ny_al, int ny_N, const double *w, const double *w_N,
                             hmpc_int *p_offset, hmpc_int *y_offset, double *weights);

#ifdef __cplusplus
}
#endif

#endif /* HMPC_DDP_H */
