/*
 * hmpc deployment tree: check the compiled model functions, and a DDP solve over them, against the
 * reference values that Python (hmpc.deploy) computed and wrote into reference.txt. Plain C99.
 *
 *   usage: test_main [-b N] [reference.txt]   exit 0: every check passed, 1: a mismatch, 2: unreadable file
 *          -b N: then time every function, DDP solve, CD-MPC step and WB-MPC problem N times (`make bench`): median,
 *          min, max [ms]
 *          (a WB-MPC tree's "ddp_al wb" is a controller's WB-MPC solve: its problem, options and cold start)
 *
 * reference.txt is whitespace-separated text. After the header "hmpc-reference 1" come blocks:
 *
 *   function NAME CASES      then per case, per input i:  in i NNZ v_1 .. v_NNZ
 *                                           per output i: out i NNZ v_1 .. v_NNZ
 *   ddp PREFIX N NX NU NPAR NY NPAR_N NY_N   a solve with PREFIX_linearization, _rollout, _terminal_linearization
 *                                           and _terminal_cost; then the keyed vectors options (max_iter, tol,
 *                                           mu0, mu_min, mu_max, mu_factor, alpha_min, accept_ratio,
 *                                           merit_rho, final_expansion: hmpc_ddp_options), x0, params,
 *                                           refs, weights, xs, us (the initial guess), then "result STATUS
 *                                           ITERATIONS COST MAX_DEFECT" and the keyed xs, us, gains (N x nu x
 *                                           nx, row-major per stage) of the result
 *   ddp_al PREFIX N NX NU NPAR NY NPAR_N NY_N NC NC_N   a constrained solve (hmpc_ddp_solve_al) with the inner
 *                                           problem's functions PREFIX_* (NPAR, NY: its sizes) and NC rows of
 *                                           PREFIX_constraint per stage, NC_N of PREFIX_terminal_constraint;
 *                                           then options, "al" (constraint_tol, rho_factor, rho_max, max_outer,
 *                                           rho), lower, upper, lower_N, upper_N, x0, params (the inner ones: p,
 *                                           lambda, rho per stage), refs, weights, xs, us; "result STATUS
 *                                           ITERATIONS OUTER COST VIOLATION" and the keyed xs, us, multipliers
 *                                           (N x NC then NC_N) of the result
 *   wb_problem wb N WIDTH NSEG                a WB-MPC problem built in C (hmpc_wb_problem, trees with the WB-MPC)
 *                                           over N stages from a CD-MPC plan: the keyed vectors grid (t0, dt,
 *                                           the table's t0, dt and rows), times, key_times, key_rows (the
 *                                           plan's), columns_at (where elapsed, rate and R_bar go), then NSEG
 *                                           times "segment" (row kind, destination, width, count), "rows" (the
 *                                           source's rows given, sorted) and "data" (those rows, row-major; the
 *                                           others are never read), then state, r_bar and
 *                                           the expected columns, targets, params, refs and x0
 *   wb_warm_start wb N                        the initial guess of a warm-started WB-MPC solve (hmpc_wb_warm_start):
 *                                           the keyed vectors grid (t0, dt, the previous solve's t0), x0, r_bar,
 *                                           r_bar_prev, xs_prev, us_prev, lam_prev, then the expected xs, us, lam
 *   wb_step wb N                              a controller's WB-MPC solve with the tree's own data (hmpc_wb_cold_start,
 *                                           hmpc_wb_solve: wb_data.c's weights, bounds and options): x0, params,
 *                                           refs and targets of the problem (as hmpc_wb_problem writes them), then
 *                                           "result STATUS ITERATIONS" and the expected xs, us, multipliers
 *   cd_step cd N SHIFT MAX_ITER               a controller's CD-MPC solve at a key frame switch with the tree's own
 *                                           data (hmpc_cd_start, hmpc_cd_solve: cd_data.c's weights and options):
 *                                           stance0 (the first interval's, left, right), feet (2 x 3), the
 *                                           window's x_ref, u_ref, params, refs, lower, upper, then unless SHIFT is
 *                                           0 (a cold start) the previous plan's xs_prev, us_prev, lam_prev and
 *                                           prev (its penalty, its violation); the expected start x0, xs, us, lam,
 *                                           rho; "result STATUS ITERATIONS" and the expected xs, us, multipliers,
 *                                           rho of the solution
 *   end
 *
 * Values are written as Python's repr (the shortest decimal that reads back exactly), so strtod reads
 * back the very doubles Python had.
 *
 * Tolerances. The generated C is a statement-by-statement translation of the CasADi SX algorithm that
 * Python evaluated (CasADi's virtual machine runs the same operations in the same order in double
 * precision), and the Makefile compiles it with -ffp-contract=off (no fused multiply-add) and without
 * -ffast-math, so on the machine that wrote the tree the results are bitwise equal (error 0). What may
 * differ elsewhere is the last bit of libm's sin/cos/exp; propagated through the straight-line code
 * that stays at a few ulps of the larger operands. The test accepts |c - r| <= RTOL * max(1, |r|):
 * relative above 1, absolute below (entries that are zero or tiny by cancellation), RTOL = 1e-12.
 * The DDP solve is compared with hmpc's Python DDP (numpy linear algebra, another summation order, so
 * it agrees to round-off amplified by the conditioning of the Riccati recursion, not bitwise):
 * iterations and status must be equal, trajectories and cost within DDP_RTOL = 1e-8 in the same sense.
 */
#define _POSIX_C_SOURCE 199309L /* clock_gettime */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "ddp.h"
#include "hmpc_models.h"
#ifdef HMPC_HAS_CD_STEP
#include "cd_step.h"
#endif
#ifdef HMPC_HAS_WB_STEP
#include "wb_problem.h"
#include "wb_step.h"
#endif

#define RTOL 1e-12
#define DDP_RTOL 1e-8
#define TOKEN 128

static FILE *ref_file;
static const char *ref_path;
static long bench_repeats; /* -b N: time each DDP solve and WB-MPC problem N times after its check */

static void bad_file(const char *what) {
    fprintf(stderr, "test_main: %s: %s\n", ref_path, what);
    exit(2);
}

static int next_token(char *buf) {
    return fscanf(ref_file, "%127s", buf) == 1;
}

static void expect(const char *word) {
    char buf[TOKEN];
    if (!next_token(buf) || strcmp(buf, word) != 0) {
        char msg[2 * TOKEN + 32];
        snprintf(msg, sizeof msg, "expected \"%s\"", word);
        bad_file(msg);
    }
}

static double next_double(void) {
    char buf[TOKEN], *end;
    if (!next_token(buf)) bad_file("unexpected end of file");
    double v = strtod(buf, &end);
    if (*end != '\0') bad_file("a number is malformed");
    return v;
}

static long next_long(void) {
    char buf[TOKEN], *end;
    if (!next_token(buf)) bad_file("unexpected end of file");
    long v = strtol(buf, &end, 10);
    if (*end != '\0') bad_file("an integer is malformed");
    return v;
}

static void *alloc(size_t n, size_t size) {
    void *p = calloc(n ? n : 1, size);
    if (!p) {
        fprintf(stderr, "test_main: out of memory\n");
        exit(2);
    }
    return p;
}

/* A new copy of the n values of a. */
static double *dup(const double *a, long n) {
    double *c = alloc((size_t)n, sizeof(double));
    memcpy(c, a, sizeof(double) * (size_t)n);
    return c;
}

/* Number of stored entries of a CasADi sparsity pattern ({nrow, ncol, 1} is CasADi's dense shorthand). */
static casadi_int nnz(const casadi_int *sp) {
    return sp[2] == 1 ? sp[0] * sp[1] : sp[2 + sp[1]];
}

/* Read "KEY n v_1 .. v_n" into a new array of `expected` values. */
static double *read_vector(const char *key, long expected) {
    expect(key);
    if (next_long() != expected) {
        char msg[TOKEN + 64];
        snprintf(msg, sizeof msg, "\"%s\" does not have %ld values", key, expected);
        bad_file(msg);
    }
    double *v = alloc((size_t)expected, sizeof(double));
    for (long i = 0; i < expected; ++i) v[i] = next_double();
    return v;
}

/* The relative-ish error of c against the reference r (see the top of the file); NaN matches NaN. */
static double error(double c, double r) {
    if (isnan(r) || isnan(c)) return isnan(r) && isnan(c) ? 0.0 : INFINITY;
    if (isinf(r) || isinf(c)) return c == r ? 0.0 : INFINITY;
    return fabs(c - r) / fmax(1.0, fabs(r));
}

static double now_ms(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return 1e3 * (double)t.tv_sec + 1e-6 * (double)t.tv_nsec;
}

static int by_value(const void *a, const void *b) {
    const double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* Print the median, least and largest of n timings [ms] (sorted in place). */
static void report_times(const char *what, const char *name, double *ms, long n) {
    qsort(ms, (size_t)n, sizeof(double), by_value);
    printf("bench %-10s %-22s %ld runs: median %.6f ms, min %.6f, max %.6f\n", what, name, n, ms[n / 2], ms[0],
           ms[n - 1]);
}

/* ------------------------------------------------------------------ one function, CASES inputs */

static int check_function(const char *name, long cases) {
    const hmpc_function *f = hmpc_find_function(name);
    if (!f) {
        printf("FAIL %-32s not in this library\n", name);
        return 1;
    }
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    f->work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    casadi_int n_in = f->n_in(), n_out = f->n_out();
    const casadi_real **arg = alloc((size_t)sz_arg, sizeof(*arg));
    casadi_real **res = alloc((size_t)sz_res, sizeof(*res));
    casadi_int *iw = alloc((size_t)sz_iw, sizeof(*iw));
    casadi_real *w = alloc((size_t)sz_w, sizeof(*w));
    double **inputs = alloc((size_t)n_in, sizeof(double *)), **outputs = alloc((size_t)n_out, sizeof(double *));
    for (casadi_int i = 0; i < n_in; ++i) arg[i] = inputs[i] = alloc((size_t)nnz(f->sparsity_in(i)), sizeof(double));
    for (casadi_int i = 0; i < n_out; ++i) res[i] = outputs[i] = alloc((size_t)nnz(f->sparsity_out(i)), sizeof(double));
    double worst = 0.0;
    int failed = 0;
    char where[256] = "";
    for (long c = 0; c < cases; ++c) {
        for (casadi_int i = 0; i < n_in; ++i) {
            expect("in");
            casadi_int n = nnz(f->sparsity_in(i));
            if (next_long() != i || next_long() != n) bad_file("an input block does not match the function");
            for (casadi_int j = 0; j < n; ++j) inputs[i][j] = next_double();
        }
        int status = f->eval(arg, res, iw, w, 0);
        for (casadi_int i = 0; i < n_out; ++i) {
            expect("out");
            casadi_int n = nnz(f->sparsity_out(i));
            if (next_long() != i || next_long() != n) bad_file("an output block does not match the function");
            for (casadi_int j = 0; j < n; ++j) {
                double r = next_double(), e = status ? INFINITY : error(outputs[i][j], r);
                if (e > worst || (e != e)) {
                    worst = e;
                    snprintf(where, sizeof where, "case %ld, output %s entry %lld: got %.17g, expected %.17g",
                             c, f->name_out(i), (long long)j, outputs[i][j], r);
                }
                if (!(e <= RTOL)) failed = 1;
            }
        }
    }
    if (failed)
        printf("FAIL %-32s %ld cases, max error %.1e > %.0e (%s)\n", name, cases, worst, RTOL, where);
    else
        printf("ok   %-32s %ld cases, max error %.1e\n", name, cases, worst);
    if (bench_repeats > 0 && cases > 0) { /* at the last case's inputs */
        double *times = alloc((size_t)bench_repeats, sizeof(double));
        for (long r = 0; r < bench_repeats; ++r) {
            const double t = now_ms();
            f->eval(arg, res, iw, w, 0);
            times[r] = now_ms() - t;
        }
        report_times("function", name, times, bench_repeats);
        free(times);
    }
    for (casadi_int i = 0; i < n_in; ++i) free(inputs[i]);
    for (casadi_int i = 0; i < n_out; ++i) free(outputs[i]);
    free(inputs), free(outputs), free(arg), free(res), free(iw), free(w);
    return failed;
}

/* ------------------------------------------------------------------ one DDP solve */

static const hmpc_function *need(const char *prefix, const char *suffix) {
    char name[TOKEN + 32];
    snprintf(name, sizeof name, "%s_%s", prefix, suffix);
    const hmpc_function *f = hmpc_find_function(name);
    if (!f) {
        printf("FAIL ddp %-28s %s is not in this library\n", prefix, name);
        exit(1);
    }
    return f;
}

static void max_work(const hmpc_function *f, hmpc_ddp_problem *pb) {
    casadi_int a, r, i, w;
    f->work(&a, &r, &i, &w);
    pb->sz_arg = a > pb->sz_arg ? a : pb->sz_arg;
    pb->sz_res = r > pb->sz_res ? r : pb->sz_res;
    pb->sz_iw = i > pb->sz_iw ? i : pb->sz_iw;
    pb->sz_w = w > pb->sz_w ? w : pb->sz_w;
}

static double worst_error(long n, const double *c, const double *r, double worst) {
    for (long i = 0; i < n; ++i) {
        double e = error(c[i], r[i]);
        if (!(e <= worst)) worst = e;
    }
    return worst;
}

static const char *status_name(long status) {
    static const char *names[] = {"converged", "max_iter", "regularization_exceeded", "line_search_failed",
                                  "max_outer"};
    return status >= 0 && status <= 4 ? names[status] : status == HMPC_DDP_EVAL_FAILED ? "eval_failed" : "?";
}

/* The DDP problem over PREFIX_linearization, _rollout, _terminal_linearization and _terminal_cost (one stage model
   for all N stages), with the sizes of a ddp block checked against the functions; its arrays are allocated. */
typedef struct {
    hmpc_ddp_model model;
    hmpc_ddp_problem pb;
    int *stage_model;
    hmpc_int *p_offset, *y_offset;
} ddp_setup;

static void setup_ddp(const char *prefix, long N, long nx, long nu, long npar, long ny, long npar_N, long ny_N,
                      ddp_setup *s) {
    const hmpc_function *lin = need(prefix, "linearization"), *roll = need(prefix, "rollout");
    const hmpc_function *term_lin = need(prefix, "terminal_linearization");
    const hmpc_function *term_cost = need(prefix, "terminal_cost");
    if (nnz(lin->sparsity_in(0)) != nx || nnz(lin->sparsity_in(1)) != nu || nnz(lin->sparsity_in(2)) != npar ||
        nnz(lin->sparsity_in(3)) != ny || nnz(term_lin->sparsity_in(1)) != npar_N ||
        nnz(term_lin->sparsity_in(2)) != ny_N)
        bad_file("the sizes of a ddp block do not match its functions");
    s->model = (hmpc_ddp_model){(hmpc_casadi_fn)lin->eval, (hmpc_casadi_fn)roll->eval, lin->sparsity_out(1),
                                lin->sparsity_out(3)}; /* the patterns of F_z and r_zT */
    s->stage_model = alloc((size_t)N, sizeof(int));
    s->p_offset = alloc((size_t)N + 2, sizeof(hmpc_int)), s->y_offset = alloc((size_t)N + 2, sizeof(hmpc_int));
    for (long k = 0; k <= N + 1; ++k) {
        s->p_offset[k] = k <= N ? k * npar : N * npar + npar_N;
        s->y_offset[k] = k <= N ? k * ny : N * ny + ny_N;
    }
    s->pb = (hmpc_ddp_problem){(int)N, (int)nx, (int)nu, (int)(ny > ny_N ? ny : ny_N), 1, &s->model, s->stage_model,
                               (hmpc_casadi_fn)term_lin->eval, term_lin->sparsity_out(1),
                               (hmpc_casadi_fn)term_cost->eval, s->p_offset, s->y_offset, 0, 0, 0, 0};
    max_work(lin, &s->pb), max_work(roll, &s->pb), max_work(term_lin, &s->pb), max_work(term_cost, &s->pb);
}

static void free_ddp(ddp_setup *s) {
    free(s->stage_model), free(s->p_offset), free(s->y_offset);
}

static hmpc_ddp_options read_options(double **o) {
    *o = read_vector("options", 10);
    const double *v = *o;
    return (hmpc_ddp_options){(int)v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8], (int)v[9],
                              NULL, NULL}; /* no per-iteration callback */
}

static int check_ddp(const char *prefix) {
    long N = next_long(), nx = next_long(), nu = next_long(), npar = next_long(), ny = next_long();
    long npar_N = next_long(), ny_N = next_long();
    ddp_setup s;
    setup_ddp(prefix, N, nx, nu, npar, ny, npar_N, ny_N, &s);
    double *o;
    hmpc_ddp_options opt = read_options(&o);
    double *x0 = read_vector("x0", nx);
    double *params = read_vector("params", N * npar + npar_N);
    double *refs = read_vector("refs", N * ny + ny_N), *weights = read_vector("weights", N * ny + ny_N);
    double *xs = read_vector("xs", (N + 1) * nx), *us = read_vector("us", N * nu);
    expect("result");
    long status_ref = next_long(), iterations_ref = next_long();
    double cost_ref = next_double(), defect_ref = next_double();
    double *xs_ref = read_vector("xs", (N + 1) * nx), *us_ref = read_vector("us", N * nu);
    double *gains_ref = read_vector("gains", N * nu * nx);

    double *gains = alloc((size_t)(N * nu * nx), sizeof(double));
    double *alphas = alloc((size_t)opt.max_iter + 1, sizeof(double));
    hmpc_ddp_result result;
    memset(&result, 0, sizeof result);
    result.alphas = alphas;
    void *work = alloc(hmpc_ddp_work_size(&s.pb), 1);
    double *xs0 = dup(xs, (N + 1) * nx), *us0 = dup(us, N * nu); /* the guess, for the timed repeats */
    clock_t start = clock();
    int status = hmpc_ddp_solve(&s.pb, &opt, x0, params, refs, weights, xs, us, gains, &result, work);
    double ms = 1e3 * (double)(clock() - start) / CLOCKS_PER_SEC;
    double worst = worst_error((N + 1) * nx, xs, xs_ref, 0.0);
    worst = worst_error(N * nu, us, us_ref, worst);
    if (result.has_policy) worst = worst_error(N * nu * nx, gains, gains_ref, worst);
    worst = worst_error(1, &result.cost, &cost_ref, worst);
    worst = worst_error(1, &result.max_defect, &defect_ref, worst);
    int failed = status != status_ref || result.iterations != iterations_ref || !(worst <= DDP_RTOL);
    printf("%s ddp %-28s N %ld, %s (expected %s), %d iterations (expected %ld), cost %.6e, max error %.1e%s, "
           "%.2f ms\n", failed ? "FAIL" : "ok  ", prefix, N, status_name(status), status_name(status_ref),
           result.iterations, iterations_ref, result.cost, worst, worst <= DDP_RTOL ? "" : " > 1e-8", ms);
    if (bench_repeats > 0) {
        double *times = alloc((size_t)bench_repeats, sizeof(double));
        for (long r = 0; r < bench_repeats; ++r) {
            memcpy(xs, xs0, sizeof(double) * (size_t)((N + 1) * nx));
            memcpy(us, us0, sizeof(double) * (size_t)(N * nu));
            const double t = now_ms();
            hmpc_ddp_solve(&s.pb, &opt, x0, params, refs, weights, xs, us, gains, &result, work);
            times[r] = now_ms() - t;
        }
        report_times("ddp", prefix, times, bench_repeats);
        free(times);
    }
    free(xs0), free(us0);
    free(o), free(x0), free(params), free(refs), free(weights), free(xs), free(us);
    free(xs_ref), free(us_ref), free(gains_ref);
    free_ddp(&s), free(gains), free(alphas), free(work);
    return failed;
}

/* A constrained solve (hmpc_ddp_solve_al) with the inner functions PREFIX_* and PREFIX_constraint,
   PREFIX_terminal_constraint: the Python DDP's augmented Lagrangian from the same guess, the same multipliers. */
static int check_ddp_al(const char *prefix) {
    long N = next_long(), nx = next_long(), nu = next_long(), npar = next_long(), ny = next_long();
    long npar_N = next_long(), ny_N = next_long(), nc = next_long(), nc_N = next_long();
    ddp_setup s;
    setup_ddp(prefix, N, nx, nu, npar, ny, npar_N, ny_N, &s);
    const hmpc_function *h = nc ? need(prefix, "constraint") : NULL;
    const hmpc_function *h_N = nc_N ? need(prefix, "terminal_constraint") : NULL;
    double *o;
    hmpc_ddp_options opt = read_options(&o);
    double *a = read_vector("al", 5); /* constraint_tol, rho_factor, rho_max, max_outer, rho */
    hmpc_ddp_al_options al = {a[0], a[1], a[2], (int)a[3]};
    double *lower = read_vector("lower", nc), *upper = read_vector("upper", nc);
    double *lower_N = read_vector("lower_N", nc_N), *upper_N = read_vector("upper_N", nc_N);
    double *x0 = read_vector("x0", nx);
    double *params = read_vector("params", N * npar + npar_N);
    double *refs = read_vector("refs", N * ny + ny_N), *weights = read_vector("weights", N * ny + ny_N);
    double *xs = read_vector("xs", (N + 1) * nx), *us = read_vector("us", N * nu);
    expect("result");
    long status_ref = next_long(), iterations_ref = next_long(), outer_ref = next_long();
    double cost_ref = next_double(), violation_ref = next_double();
    double *xs_ref = read_vector("xs", (N + 1) * nx), *us_ref = read_vector("us", N * nu);
    double *lam_ref = read_vector("multipliers", N * nc + nc_N);

    hmpc_ddp_constraint stage_c = {(int)nc, h ? (hmpc_casadi_fn)h->eval : NULL, lower, upper};
    hmpc_ddp_al_problem ap = {&s.pb, &stage_c, {(int)nc_N, h_N ? (hmpc_casadi_fn)h_N->eval : NULL, lower_N, upper_N},
                              0, 0, 0, 0};
    hmpc_ddp_problem sizes = {0};
    if (h) max_work(h, &sizes);
    if (h_N) max_work(h_N, &sizes);
    ap.sz_arg = sizes.sz_arg, ap.sz_res = sizes.sz_res, ap.sz_iw = sizes.sz_iw, ap.sz_w = sizes.sz_w;
    double *gains = alloc((size_t)(N * nu * nx), sizeof(double));
    double *alphas = alloc((size_t)(opt.max_iter + 1) * (size_t)(al.max_outer + 1), sizeof(double));
    hmpc_ddp_result result;
    hmpc_ddp_al_result ares;
    memset(&result, 0, sizeof result);
    result.alphas = alphas;
    void *work = alloc(hmpc_ddp_al_work_size(&ap), 1);
    double rho = a[4];
    double *xs0 = dup(xs, (N + 1) * nx), *us0 = dup(us, N * nu), *params0 = dup(params, N * npar + npar_N);
    clock_t start = clock();
    int status = hmpc_ddp_solve_al(&ap, &opt, &al, x0, params, refs, weights, &rho, INFINITY, xs, us, gains,
                                   &result, &ares, work);
    double ms = 1e3 * (double)(clock() - start) / CLOCKS_PER_SEC;
    double worst = worst_error((N + 1) * nx, xs, xs_ref, 0.0);
    worst = worst_error(N * nu, us, us_ref, worst);
    worst = worst_error(1, &ares.cost, &cost_ref, worst);
    /* the multipliers: in params after each stage's own parameters (npar - nc - 1 of them), then rho */
    for (long k = 0; k <= N; ++k) {
        const long n = k < N ? nc : nc_N, end = (long)s.p_offset[k + 1];
        worst = worst_error(n, params + end - 1 - n, lam_ref + k * nc, worst);
    }
    int failed = status != status_ref || result.iterations != iterations_ref ||
                 ares.outer_iterations != outer_ref || !(worst <= DDP_RTOL) ||
                 !(fabs(ares.violation - violation_ref) <= DDP_RTOL);
    printf("%s ddp_al %-25s N %ld, %s (expected %s), %d iterations in %d outer (expected %ld in %ld), cost %.6e, "
           "violation %.1e, max error %.1e%s, %.2f ms\n", failed ? "FAIL" : "ok  ", prefix, N, status_name(status),
           status_name(status_ref), result.iterations, ares.outer_iterations, iterations_ref, outer_ref, ares.cost,
           ares.violation, worst, worst <= DDP_RTOL ? "" : " > 1e-8", ms);
    if (bench_repeats > 0) { /* from the same guess, multipliers (overwritten in params) and penalty each time */
        double *times = alloc((size_t)bench_repeats, sizeof(double));
        for (long r = 0; r < bench_repeats; ++r) {
            memcpy(xs, xs0, sizeof(double) * (size_t)((N + 1) * nx));
            memcpy(us, us0, sizeof(double) * (size_t)(N * nu));
            memcpy(params, params0, sizeof(double) * (size_t)(N * npar + npar_N));
            rho = a[4];
            const double t = now_ms();
            hmpc_ddp_solve_al(&ap, &opt, &al, x0, params, refs, weights, &rho, INFINITY, xs, us, gains, &result,
                              &ares, work);
            times[r] = now_ms() - t;
        }
        report_times("ddp_al", prefix, times, bench_repeats);
        free(times);
    }
    free(xs0), free(us0), free(params0);
    free(o), free(a), free(lower), free(upper), free(lower_N), free(upper_N), free(x0), free(params), free(refs);
    free(weights), free(xs), free(us), free(xs_ref), free(us_ref), free(lam_ref);
    free_ddp(&s), free(gains), free(alphas), free(work);
    return failed;
}

#ifdef HMPC_HAS_CD_STEP
static int check_cd_step(const char *name) {
    const long N = next_long(), shift = next_long(), max_iter = next_long();
    const long nx = HMPC_CD_NX, nu = HMPC_CD_NU, nc = HMPC_CD_NC;
    double *stance_d = read_vector("stance0", 2), *feet = read_vector("feet", 6);
    double *x_ref = read_vector("x_ref", (N + 1) * nx), *u_ref = read_vector("u_ref", N * nu);
    double *params = read_vector("params", N * HMPC_CD_NP + HMPC_CD_NP_N);
    double *refs = read_vector("refs", N * HMPC_CD_NY + HMPC_CD_NY_N);
    double *lower = read_vector("lower", N * nc), *upper = read_vector("upper", N * nc);
    double *xs_prev = NULL, *us_prev = NULL, *lam_prev = NULL, *prev = NULL;
    if (shift > 0) {
        xs_prev = read_vector("xs_prev", (N + 1) * nx), us_prev = read_vector("us_prev", N * nu);
        lam_prev = read_vector("lam_prev", N * nc), prev = read_vector("prev", 2);
    }
    double *x0_ref = read_vector("x0", nx), *xs0_ref = read_vector("xs", (N + 1) * nx);
    double *us0_ref = read_vector("us", N * nu), *lam0_ref = read_vector("lam", N * nc), *rho0_ref = read_vector("rho", 1);
    expect("result");
    long status_ref = next_long(), iterations_ref = next_long();
    double *xs_ref = read_vector("xs", (N + 1) * nx), *us_ref = read_vector("us", N * nu);
    double *lam_ref = read_vector("multipliers", N * nc), *rho_ref = read_vector("rho", 1);
    const int stance0[2] = {stance_d[0] != 0.0, stance_d[1] != 0.0};
    hmpc_cd_solver solver;
    if (hmpc_cd_solver_init(&solver, N)) {
        fprintf(stderr, "test_main: out of memory\n");
        exit(2);
    }
    double *x0 = alloc((size_t)nx, sizeof(double)), *xs = alloc((size_t)((N + 1) * nx), sizeof(double));
    double *us = alloc((size_t)(N * nu), sizeof(double)), *lam = alloc((size_t)(N * nc), sizeof(double));
    double *gains = alloc((size_t)(N * nu * nx), sizeof(double));
    double rho, previous = shift > 0 ? prev[1] : INFINITY;
    hmpc_ddp_result res;
    hmpc_ddp_al_result ares;
    int bad_start = hmpc_cd_start(N, shift, x_ref, u_ref, stance0, feet, xs_prev, us_prev, lam_prev,
                                  shift > 0 ? prev[0] : 0.0, x0, xs, us, lam, &rho);
    double start = worst_error(nx, x0, x0_ref, 0.0);
    start = worst_error((N + 1) * nx, xs, xs0_ref, start);
    start = worst_error(N * nu, us, us0_ref, start);
    start = worst_error(N * nc, lam, lam0_ref, start);
    start = worst_error(1, &rho, rho0_ref, start);
    int status = hmpc_cd_solve(&solver, (int)max_iter, x0, params, refs, lower, upper, xs, us, lam, &rho, previous,
                               gains, &res, &ares);
    double worst = worst_error((N + 1) * nx, xs, xs_ref, 0.0);
    worst = worst_error(N * nu, us, us_ref, worst);
    worst = worst_error(N * nc, lam, lam_ref, worst);
    worst = worst_error(1, &rho, rho_ref, worst);
    int failed = bad_start || !(start <= RTOL) || status != status_ref || res.iterations != iterations_ref ||
                 !(worst <= DDP_RTOL);
    char from[64];
    if (shift > 0) snprintf(from, sizeof from, "from the plan %ld key frame(s) before", shift);
    else snprintf(from, sizeof from, "a cold start");
    printf("%s cd_step %-25s N %ld, %s: start max error %.1e; solve %s, %d iterations (expected %s, %ld), max error "
           "%.1e\n", failed ? "FAIL" : "ok  ", name, N, from, start, status_name(status), res.iterations,
           status_name(status_ref), iterations_ref, worst);
    if (bench_repeats > 0) { /* the C-only CD-MPC step at a switch: its start and solve */
        double *times = alloc((size_t)bench_repeats, sizeof(double));
        for (long r = 0; r < bench_repeats; ++r) {
            const double t = now_ms();
            hmpc_cd_start(N, shift, x_ref, u_ref, stance0, feet, xs_prev, us_prev, lam_prev, shift > 0 ? prev[0] : 0.0,
                          x0, xs, us, lam, &rho);
            hmpc_cd_solve(&solver, (int)max_iter, x0, params, refs, lower, upper, xs, us, lam, &rho, previous, gains,
                          &res, &ares);
            times[r] = now_ms() - t;
        }
        char what[TOKEN + 16];
        snprintf(what, sizeof what, "%s/%s", name, shift > 0 ? "switch" : "first");
        report_times("cd_step", what, times, bench_repeats);
        free(times);
    }
    hmpc_cd_solver_free(&solver);
    free(stance_d), free(feet), free(x_ref), free(u_ref), free(params), free(refs), free(lower), free(upper);
    free(xs_prev), free(us_prev), free(lam_prev), free(prev), free(x0_ref), free(xs0_ref), free(us0_ref);
    free(lam0_ref), free(rho0_ref), free(xs_ref), free(us_ref), free(lam_ref), free(rho_ref);
    free(x0), free(xs), free(us), free(lam), free(gains);
    return failed;
}
#endif

#ifdef HMPC_HAS_WB_STEP
/* Read "KEY n v_1 .. v_n" into a new array; n in *n. */
static double *read_sized(const char *key, long *n) {
    expect(key);
    *n = next_long();
    if (*n < 1) bad_file("a vector is empty");
    double *v = alloc((size_t)*n, sizeof(double));
    for (long i = 0; i < *n; ++i) v[i] = next_double();
    return v;
}

static int check_wb_problem(const char *name) {
    const long N = next_long(), width = next_long(), nseg = next_long();
    double *grid = read_vector("grid", 5);
    long nt;
    double *times = read_sized("times", &nt);
    double *key_times = read_vector("key_times", nt);
    double *key_rows_in = read_vector("key_rows", nt - 1);
    long long *key_rows = alloc((size_t)(nt - 1), sizeof(long long));
    for (long i = 0; i < nt - 1; ++i) key_rows[i] = (long long)key_rows_in[i];
    double *at = read_vector("columns_at", 3);
    hmpc_segment *seg = alloc((size_t)nseg, sizeof(hmpc_segment));
    double **data = alloc((size_t)nseg, sizeof(double *));
    for (long s = 0; s < nseg; ++s) {
        double *h = read_vector("segment", 4);
        const long row = (long)h[0], dest = (long)h[1], w = (long)h[2], count = (long)h[3];
        free(h);
        if (w < 1 || count < 1 || dest < 0 || dest + w > width) bad_file("a segment is malformed");
        double *rows = read_vector("rows", count), *values = read_vector("data", count * w);
        const long last = (long)rows[count - 1]; /* sorted: the source holds rows 0 .. last, the others unread */
        data[s] = alloc((size_t)((last + 1) * w), sizeof(double));
        for (long r = 0; r < count; ++r) memcpy(data[s] + (long)rows[r] * w, values + r * w, sizeof(double) * w);
        free(rows), free(values);
        seg[s].data = data[s], seg[s].stride = w, seg[s].width = w, seg[s].dest = dest, seg[s].row = row;
    }
    double *state = read_vector("state", HMPC_WB_STATE), *r_bar = read_vector("r_bar", 9);
    const long n_col = (N + 1) * width, n_tg = (N + 1) * HMPC_WB_TARGETS_OUT, n_p = (N + 1) * HMPC_WB_NP;
    const long n_ref = N * HMPC_WB_NY + HMPC_WB_NY_N;
    double *col_ref = read_vector("columns", n_col), *tg_ref = read_vector("targets", n_tg);
    double *p_ref = read_vector("params", n_p), *ref_ref = read_vector("refs", n_ref);
    double *x0_ref = read_vector("x0", HMPC_WB_NX);
    hmpc_gather g = {nt - 1, times, key_times, key_rows, grid[2], grid[3], (long long)grid[4], seg, nseg,
                     (long long)at[0], (long long)at[1], (long long)at[2], width};
    double *col = alloc((size_t)n_col, sizeof(double)), *tg = alloc((size_t)n_tg, sizeof(double));
    double *p = alloc((size_t)n_p, sizeof(double)), *ref = alloc((size_t)n_ref, sizeof(double));
    double *x0 = alloc(HMPC_WB_NX, sizeof(double));
    clock_t start = clock();
    int status = hmpc_wb_problem(&g, grid[0], grid[1], N, state, r_bar, col, tg, p, ref, x0);
    double ms = 1e3 * (double)(clock() - start) / CLOCKS_PER_SEC;
    double worst = worst_error(n_col, col, col_ref, 0.0);
    worst = worst_error(n_tg, tg, tg_ref, worst);
    worst = worst_error(n_p, p, p_ref, worst);
    worst = worst_error(n_ref, ref, ref_ref, worst);
    worst = worst_error(HMPC_WB_NX, x0, x0_ref, worst);
    int failed = status != 0 || !(worst <= RTOL);
    printf("%s wb_problem %-22s N %ld from a CD-MPC plan of %ld intervals, %ld segments: columns, targets, p, "
           "y_ref, x0 max error %.1e, %.3f ms\n", failed ? "FAIL" : "ok  ", name, N, nt - 1, nseg, worst, ms);
    if (bench_repeats > 0) {
        double *times = alloc((size_t)bench_repeats, sizeof(double));
        for (long r = 0; r < bench_repeats; ++r) {
            const double t = now_ms();
            hmpc_wb_problem(&g, grid[0], grid[1], N, state, r_bar, col, tg, p, ref, x0);
            times[r] = now_ms() - t;
        }
        report_times("wb_problem", name, times, bench_repeats);
        free(times);
    }
    for (long s = 0; s < nseg; ++s) free(data[s]);
    free(data), free(seg), free(grid), free(times), free(key_times), free(key_rows_in), free(key_rows), free(at);
    free(state), free(r_bar), free(col_ref), free(tg_ref), free(p_ref), free(ref_ref), free(x0_ref);
    free(col), free(tg), free(p), free(ref), free(x0);
    return failed;
}

static int check_wb_warm_start(const char *name) {
    const long N = next_long(), nx = HMPC_WB_NX, nu = HMPC_WB_NU, nc = HMPC_WB_NC;
    double *grid = read_vector("grid", 3), *x0 = read_vector("x0", nx), *r_bar = read_vector("r_bar", 9);
    double *r_bar_prev = read_vector("r_bar_prev", 9), *xs_prev = read_vector("xs_prev", (N + 1) * nx);
    double *us_prev = read_vector("us_prev", N * nu), *lam_prev = read_vector("lam_prev", N * nc);
    double *xs_ref = read_vector("xs", (N + 1) * nx), *us_ref = read_vector("us", N * nu);
    double *lam_ref = read_vector("lam", N * nc);
    double *xs = alloc((size_t)((N + 1) * nx), sizeof(double)), *us = alloc((size_t)(N * nu), sizeof(double));
    double *lam = alloc((size_t)(N * nc), sizeof(double));
    int status = hmpc_wb_warm_start(grid[0], grid[1], N, x0, r_bar, grid[2], xs_prev, us_prev, lam_prev, r_bar_prev,
                                    xs, us, lam);
    double worst = worst_error((N + 1) * nx, xs, xs_ref, 0.0);
    worst = worst_error(N * nu, us, us_ref, worst);
    worst = worst_error(N * nc, lam, lam_ref, worst);
    int failed = status != 0 || !(worst <= RTOL);
    printf("%s wb_warm_start %-19s N %ld, %.3f s after the previous solve: xs, us, multipliers max error %.1e\n",
           failed ? "FAIL" : "ok  ", name, N, grid[0] - grid[2], worst);
    free(grid), free(x0), free(r_bar), free(r_bar_prev), free(xs_prev), free(us_prev), free(lam_prev);
    free(xs_ref), free(us_ref), free(lam_ref), free(xs), free(us), free(lam);
    return failed;
}

static int check_wb_step(const char *name) {
    const long N = next_long(), nx = HMPC_WB_NX, nu = HMPC_WB_NU, nc = HMPC_WB_NC;
    double *x0 = read_vector("x0", nx), *params = read_vector("params", (N + 1) * HMPC_WB_NP);
    double *refs = read_vector("refs", N * HMPC_WB_NY + HMPC_WB_NY_N);
    double *targets = read_vector("targets", (N + 1) * HMPC_WB_TARGETS_OUT);
    expect("result");
    long status_ref = next_long(), iterations_ref = next_long();
    double *xs_ref = read_vector("xs", (N + 1) * nx), *us_ref = read_vector("us", N * nu);
    double *lam_ref = read_vector("multipliers", N * nc);
    hmpc_wb_solver solver;
    if (hmpc_wb_solver_init(&solver, N)) {
        fprintf(stderr, "test_main: out of memory\n");
        exit(2);
    }
    double *xs = alloc((size_t)((N + 1) * nx), sizeof(double)), *us = alloc((size_t)(N * nu), sizeof(double));
    double *lam = alloc((size_t)(N * nc), sizeof(double)), *gains = alloc((size_t)(N * nu * nx), sizeof(double));
    double rho;
    hmpc_ddp_result res;
    hmpc_ddp_al_result ares;
    hmpc_wb_cold_start(N, x0, targets, xs, us, lam, &rho);
    int status = hmpc_wb_solve(&solver, x0, params, refs, xs, us, lam, &rho, INFINITY, gains, &res, &ares);
    double worst = worst_error((N + 1) * nx, xs, xs_ref, 0.0);
    worst = worst_error(N * nu, us, us_ref, worst);
    worst = worst_error(N * nc, lam, lam_ref, worst);
    int failed = status != status_ref || res.iterations != iterations_ref || !(worst <= DDP_RTOL);
    printf("%s wb_step %-25s N %ld, cold start and solve with the tree's weights and options: %s, %d iterations "
           "(expected %ld), max error %.1e\n", failed ? "FAIL" : "ok  ", name, N, status_name(status), res.iterations,
           iterations_ref, worst);
    if (bench_repeats > 0) { /* the C-only WB-MPC step from a built problem: cold start and solve */
        double *times = alloc((size_t)bench_repeats, sizeof(double));
        for (long r = 0; r < bench_repeats; ++r) {
            const double t = now_ms();
            hmpc_wb_cold_start(N, x0, targets, xs, us, lam, &rho);
            hmpc_wb_solve(&solver, x0, params, refs, xs, us, lam, &rho, INFINITY, gains, &res, &ares);
            times[r] = now_ms() - t;
        }
        report_times("wb_step", name, times, bench_repeats);
        free(times);
    }
    hmpc_wb_solver_free(&solver);
    free(x0), free(params), free(refs), free(targets), free(xs_ref), free(us_ref), free(lam_ref);
    free(xs), free(us), free(lam), free(gains);
    return failed;
}
#endif

int main(int argc, char **argv) {
    int arg = 1;
    if (argc > 1 && strcmp(argv[1], "-b") == 0) {
        char *end = NULL;
        bench_repeats = argc > 2 ? strtol(argv[2], &end, 10) : 0;
        if (argc <= 2 || *end != '\0' || bench_repeats < 1) {
            fprintf(stderr, "test_main: -b needs a positive number of runs\n");
            return 2;
        }
        arg = 3;
    }
    ref_path = arg < argc ? argv[arg] : "reference.txt";
    ref_file = fopen(ref_path, "r");
    if (!ref_file) bad_file("cannot open");
    expect("hmpc-reference");
    if (next_long() != 1) bad_file("unknown format version");
    printf("hmpc deployment tree of %s: %d functions, checking against %s\n", HMPC_ROBOT, hmpc_n_functions,
           ref_path);
    int failures = 0, checks = 0;
    char word[TOKEN], name[TOKEN];
    for (;;) {
        if (!next_token(word)) bad_file("missing \"end\"");
        if (strcmp(word, "end") == 0) break;
        if (!next_token(name)) bad_file("unexpected end of file");
        if (strcmp(word, "function") == 0) {
            long cases = next_long();
            failures += check_function(name, cases);
        } else if (strcmp(word, "ddp") == 0) {
            failures += check_ddp(name);
        } else if (strcmp(word, "ddp_al") == 0) {
            failures += check_ddp_al(name);
#ifdef HMPC_HAS_CD_STEP
        } else if (strcmp(word, "cd_step") == 0) {
            failures += check_cd_step(name);
#endif
#ifdef HMPC_HAS_WB_STEP
        } else if (strcmp(word, "wb_problem") == 0) {
            failures += check_wb_problem(name);
        } else if (strcmp(word, "wb_warm_start") == 0) {
            failures += check_wb_warm_start(name);
        } else if (strcmp(word, "wb_step") == 0) {
            failures += check_wb_step(name);
#endif
        } else {
            bad_file("expected \"function\", \"ddp\", \"ddp_al\" or \"end\"");
        }
        ++checks;
    }
    fclose(ref_file);
    if (checks == 0) bad_file("no checks");
    printf("%s: %d of %d checks passed\n", failures ? "FAILED" : "passed", checks - failures, checks);
    return failures ? 1 : 0;
}
