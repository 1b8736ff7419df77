/*
 * hmpc: Gauss-Newton multiple-shooting DDP, one solve in plain C99 (see ddp.h).
 *
 * Mirrors hmpc/solvers/ddp.py step by step (function names in brackets): linearize [_expand],
 * backward pass with regularization [_backward], quadratic model of the step [_model], nonlinear
 * rollout [_rollout], backtracking on the l1 merit [_line_search], the mu schedule and the stopping
 * test [solve]. Compile with -ffp-contract=off so that a*b+c is rounded as in the Python reference.
 *
 * Where the arithmetic goes and how it is kept short (the WB-MPC: nx 76, nu 44, nz = nx + nu 120, 147
 * outputs; [A B] has about 500 nonzeros of 9120, R_z about 1100 of 17640):
 * - the Jacobians come sparse from the generated functions, and every product with them runs over their
 *   nonzeros: l_zz = R_z' R_z row by row of R_z (a column of r_zT; most have one nonzero, the others go four
 *   at a time over the span of their columns), W = V_xx [A B] and Q = l_zz + [A B]' W over the columns of
 *   [A B];
 * - the value function is V_xx = Q_xx - G'G (- mu K'K) with G = L^-1 Q_ux (ddp.py's module docstring);
 * - every dense product is a sum of scaled contiguous vectors (rows of G, columns of V_xx, ...), added four
 *   at a time (`sub_rows`, `add_rows`): the compiler vectorizes them, and each entry is summed in the same
 *   order as by one axpy after the other;
 * - symmetric matrices (l_zz, Q, V_xx) are computed on their upper triangle; the lower one is filled only
 *   where a whole matrix is read (V_xx).
 * Matrices are column-major unless a name ends in r (row-major) or says otherwise.
 */
#include "ddp.h"

#include <math.h>
#include <string.h>

/* ------------------------------------------------------------------ sparsity patterns */

/* A compressed-column pattern with explicit indices (a CasADi pattern, its dense shorthand expanded). */
typedef struct {
    int nrow, ncol, nnz;
    int *colind; /* ncol + 1: the nonzeros of column j are colind[j] .. colind[j+1]-1 */
    int *row;    /* nnz: their rows, increasing within a column */
} pattern_t;

static int sp_dense(hmpc_sparsity sp) { return sp[2] == 1; } /* colind[0] is 0 in the compressed form */

static int sp_nnz(hmpc_sparsity sp) {
    return sp_dense(sp) ? (int)(sp[0] * sp[1]) : (int)sp[2 + sp[1]];
}

/* Fill p (its arrays already laid out) from the CasADi pattern sp. */
static void unpack_pattern(hmpc_sparsity sp, pattern_t *p) {
    p->nrow = (int)sp[0], p->ncol = (int)sp[1], p->nnz = sp_nnz(sp);
    for (int j = 0; j <= p->ncol; ++j) p->colind[j] = sp_dense(sp) ? j * p->nrow : (int)sp[2 + j];
    for (int k = 0; k < p->nnz; ++k) p->row[k] = sp_dense(sp) ? k % p->nrow : (int)sp[3 + p->ncol + k];
}

/* ------------------------------------------------------------------ workspace */

enum { GN_ROWS = 4 }; /* rows of a residual Jacobian that gauss_newton takes together */

typedef struct {
    /* the models' Jacobian patterns */
    pattern_t *Fz;  /* per model: F_z = [A B], nx x nz */
    pattern_t *rzT; /* per model: r_zT = R_z', nz x ny */
    pattern_t rxT;  /* terminal: R_x', nx x ny */
    int nnz_F;      /* largest nnz of the F_z patterns: the stride of AB */
    /* quadratic model of the iterate */
    double *d;    /* (N+1) x nx defects */
    double *AB;   /* N x nnz_F: the nonzeros of [A_k B_k] */
    double *lz;   /* N x nz cost gradient (l_x, l_u) */
    double *lzz;  /* N x [nz x nz] Gauss-Newton cost Hessian (its upper triangle) */
    double *lxN;  /* nx terminal gradient */
    double *lxxN; /* nx x nx terminal Hessian (whole) */
    double cost;
    /* policy */
    double *kff;  /* N x nu feedforward */
    double *K;    /* N x [nu x nx] feedback, row-major (as the rollout function takes it, and the gains) */
    double stationarity;
    /* trial point of the line search */
    double *xt, *ut;
    /* scratch of the backward pass: Q on its upper triangle, L (nu x nu) lower, G and Y nu x (nx+1) row-major */
    double *Vx, *Vxx, *v, *W, *Wr, *q, *Q, *L, *G, *Y;
    /* scratch of the linearization and the model: Rd is GN_ROWS x nz (gauss_newton) */
    double *r, *rz, *Rd, *dx, *dz, *dxn;
    /* work of the generated functions */
    double *w;
    hmpc_int *iw;
    const double **arg;
    double **res;
} work_t;

/* Reserve `bytes` at base + *off (base NULL: only count), rounded up to 64 bytes. */
static void *take(char *base, size_t *off, size_t bytes) {
    void *p = base ? (void *)(base + *off) : NULL;
    *off += (bytes + 63u) & ~(size_t)63u;
    return p;
}

/* Lay out p's index arrays for the pattern sp (and fill them when base is set). */
static void take_pattern(char *base, size_t *off, hmpc_sparsity sp, pattern_t *p) {
    p->colind = take(base, off, sizeof(int) * (size_t)(sp[1] + 1));
    p->row = take(base, off, sizeof(int) * (size_t)sp_nnz(sp) + sizeof(int));
    if (base) unpack_pattern(sp, p);
}

/* The work arrays w, iw, arg, res of generated functions whose work sizes are at most sz_* (CasADi's fn_work). */
static void take_fn_work(char *base, size_t *off, hmpc_int sz_arg, hmpc_int sz_res, hmpc_int sz_iw, hmpc_int sz_w,
                         double **w, hmpc_int **iw, const double ***arg, double ***res) {
    *w = take(base, off, (size_t)sz_w * sizeof(double) + sizeof(double));
    *iw = take(base, off, (size_t)sz_iw * sizeof(hmpc_int) + sizeof(hmpc_int));
    *arg = take(base, off, (size_t)sz_arg * sizeof(double *) + sizeof(double *));
    *res = take(base, off, (size_t)sz_res * sizeof(double *) + sizeof(double *));
}

/* Lay the workspace out over `base`; returns its size in bytes. */
static size_t layout(const hmpc_ddp_problem *pb, char *base, work_t *wk) {
    const size_t N = (size_t)pb->N, nx = (size_t)pb->nx, nu = (size_t)pb->nu, nz = nx + nu;
    const size_t ny = (size_t)pb->ny_max, M = (size_t)pb->n_models, D = sizeof(double);
    size_t off = 0, nnz_r = (size_t)sp_nnz(pb->term_sp_rxT);
    wk->Fz = take(base, &off, M * sizeof(pattern_t));
    wk->rzT = take(base, &off, M * sizeof(pattern_t));
    wk->nnz_F = 0;
    for (size_t m = 0; m < M; ++m) {
        pattern_t scratch[2], *p = base ? wk->Fz + m : scratch, *q = base ? wk->rzT + m : scratch + 1;
        take_pattern(base, &off, pb->models[m].sp_Fz, p);
        take_pattern(base, &off, pb->models[m].sp_rzT, q);
        const int nf = sp_nnz(pb->models[m].sp_Fz), nr = sp_nnz(pb->models[m].sp_rzT);
        if (nf > wk->nnz_F) wk->nnz_F = nf;
        if ((size_t)nr > nnz_r) nnz_r = (size_t)nr;
    }
    take_pattern(base, &off, pb->term_sp_rxT, &wk->rxT);
    wk->d = take(base, &off, (N + 1) * nx * D);
    wk->AB = take(base, &off, N * (size_t)wk->nnz_F * D + D);
    wk->lz = take(base, &off, N * nz * D);
    wk->lzz = take(base, &off, N * nz * nz * D);
    wk->lxN = take(base, &off, nx * D);
    wk->lxxN = take(base, &off, nx * nx * D);
    wk->kff = take(base, &off, N * nu * D);
    wk->K = take(base, &off, N * nu * nx * D);
    wk->xt = take(base, &off, (N + 1) * nx * D);
    wk->ut = take(base, &off, N * nu * D);
    wk->Vx = take(base, &off, nx * D);
    wk->Vxx = take(base, &off, nx * nx * D);
    wk->v = take(base, &off, nx * D);
    wk->W = take(base, &off, nx * nz * D);
    wk->Wr = take(base, &off, nx * nz * D);
    wk->q = take(base, &off, nz * D);
    wk->Q = take(base, &off, nz * nz * D);
    wk->L = take(base, &off, nu * nu * D);
    wk->G = take(base, &off, nu * (nx + 1) * D);
    wk->Y = take(base, &off, nu * (nx + 1) * D);
    wk->r = take(base, &off, ny * D);
    wk->rz = take(base, &off, nnz_r * D + D);
    wk->Rd = take(base, &off, GN_ROWS * nz * D);
    wk->dx = take(base, &off, nx * D);
    wk->dz = take(base, &off, nz * D);
    wk->dxn = take(base, &off, nx * D);
    take_fn_work(base, &off, pb->sz_arg, pb->sz_res, pb->sz_iw, pb->sz_w, &wk->w, &wk->iw, &wk->arg, &wk->res);
    return off;
}

size_t hmpc_ddp_work_size(const hmpc_ddp_problem *pb) {
    work_t wk;
    return layout(pb, NULL, &wk);
}

/* ------------------------------------------------------------------ small dense linear algebra */

/* a'b with four partial sums (independent chains the compiler can pipeline or vectorize; fixed order) */
static inline double dot(int n, const double *a, const double *b) {
    double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
    int i = 0;
    for (; i + 4 <= n; i += 4) {
        s0 += a[i] * b[i];
        s1 += a[i + 1] * b[i + 1];
        s2 += a[i + 2] * b[i + 2];
        s3 += a[i + 3] * b[i + 3];
    }
    for (; i < n; ++i) s0 += a[i] * b[i];
    return (s0 + s1) + (s2 + s3);
}

/* max |a_i|, NaN if any a_i is NaN (as numpy's max). */
static double max_abs(int n, const double *a) {
    double m = 0.0;
    for (int i = 0; i < n; ++i) {
        double v = fabs(a[i]);
        if (v > m || v != v) m = v;
        if (m != m) break;
    }
    return m;
}

/* y += c x (n entries) */
static void axpy(int n, double c, const double *restrict x, double *restrict y) {
    for (int i = 0; i < n; ++i) y[i] += c * x[i];
}

static void scale(int n, double c, double *x) {
    for (int i = 0; i < n; ++i) x[i] *= c;
}

static int min_int(int a, int b) { return a < b ? a : b; }
static int max_int(int a, int b) { return a > b ? a : b; }

/* y -= sum_{k < m} (s c[k ldc]) X[k ldx + i] for i < n: m scaled rows of X (ldx apart) subtracted from y. Entry by
   entry the same operations in the same order as m calls y -= (s c_k) x_k, but y is read and written once per
   four rows. (Products with s = 1 are exact: s only carries mu.) */
static void sub_rows(int n, int m, double s, const double *c, size_t ldc, const double *X, size_t ldx,
                     double *restrict y) {
    int k = 0;
    for (; k + 4 <= m; k += 4) {
        const double c0 = s * c[k * ldc], c1 = s * c[(k + 1) * ldc], c2 = s * c[(k + 2) * ldc];
        const double c3 = s * c[(k + 3) * ldc];
        const double *restrict x0 = X + k * ldx, *restrict x1 = x0 + ldx, *restrict x2 = x1 + ldx;
        const double *restrict x3 = x2 + ldx;
        for (int i = 0; i < n; ++i) y[i] = y[i] - c0 * x0[i] - c1 * x1[i] - c2 * x2[i] - c3 * x3[i];
    }
    for (; k < m; ++k) {
        const double ck = s * c[k * ldc], *restrict x = X + k * ldx;
        for (int i = 0; i < n; ++i) y[i] -= ck * x[i];
    }
}

/* y += sum_{k < m} c[k] X[idx[k] ldx + i] for i < n: the rows idx of X, scaled by c, added to y (the sums of m axpy
   calls in the order of k, four rows a pass). */
static void add_rows(int n, int m, const double *c, const int *idx, const double *X, size_t ldx,
                     double *restrict y) {
    int k = 0;
    for (; k + 4 <= m; k += 4) {
        const double c0 = c[k], c1 = c[k + 1], c2 = c[k + 2], c3 = c[k + 3];
        const double *restrict x0 = X + idx[k] * ldx, *restrict x1 = X + idx[k + 1] * ldx;
        const double *restrict x2 = X + idx[k + 2] * ldx, *restrict x3 = X + idx[k + 3] * ldx;
        for (int i = 0; i < n; ++i) y[i] = y[i] + c0 * x0[i] + c1 * x1[i] + c2 * x2[i] + c3 * x3[i];
    }
    for (; k < m; ++k) axpy(n, c[k], X + idx[k] * ldx, y);
}

/* The rows of the column-major m x n matrix A, one after the other (Ar row-major m x n). */
static void to_rows(int m, int n, const double *restrict A, double *restrict Ar) {
    for (int i = 0; i < m; ++i)
        for (int j = 0; j < n; ++j) Ar[(size_t)i * n + j] = A[i + (size_t)j * m];
}

/* Copy the upper triangle of the n x n column-major M to its lower triangle. */
static void fill_lower(int n, double *M) {
    for (int j = 0; j < n; ++j)
        for (int i = j + 1; i < n; ++i) M[i + (size_t)j * n] = M[j + (size_t)i * n];
}

/* x'H x for the symmetric n x n H given by its upper triangle (column-major). */
static double quad_upper(int n, const double *H, const double *x) {
    double s = 0.0;
    for (int j = 0; j < n; ++j) s += x[j] * (2.0 * dot(j, H + (size_t)j * n, x) + H[j + (size_t)j * n] * x[j]);
    return s;
}

/* In place Cholesky A = L L' of the n x n matrix in L (column-major; only its lower triangle is read and written),
   column by column (left-looking, as LAPACK's potf2): column j of A minus the columns k < j of L by L_jk, then
   divided by its pivot sqrt(.). Returns 0, or 1 when A is not positive definite (a pivot <= 0 or NaN). */
static int cholesky(int n, double *L) {
    for (int j = 0; j < n; ++j) {
        double *Lj = L + (size_t)j * n;
        sub_rows(n - j, j, 1.0, L + j, (size_t)n, L + j, (size_t)n, Lj + j);
        if (!(Lj[j] > 0.0)) return 1;
        Lj[j] = sqrt(Lj[j]);
        scale(n - j - 1, 1.0 / Lj[j], Lj + j + 1);
    }
    return 0;
}

/* Gauss-Newton expansion g = R' r, H = R' R (n x n, its upper triangle) of the residual r with Jacobian R, given
   as RT = R' (n x ny, pattern p, nonzeros v): row t of R (column t of RT) adds r_t times itself to g and its
   outer product to H. A row with one nonzero adds its square to the diagonal; rows with more go GN_ROWS at a
   time (consecutive ones, as the x, y, z of an output), spread out densely in D over the span of their
   columns, and add D'D to the columns of H that they touch (sub_rows with s = -1). Each entry of H sums its
   products in the order of t either way; the zeros of D only add exact zeros. */
static void gauss_newton(const pattern_t *p, const double *v, const double *r, double *g, double *H, double *D) {
    const int n = p->nrow;
    const int *c = p->colind, *row = p->row;
    memset(g, 0, sizeof(double) * (size_t)n);
    for (int j = 0; j < n; ++j) memset(H + (size_t)j * n, 0, sizeof(double) * (size_t)(j + 1));
    for (int t = 0, m; t < p->ncol; t += m) {
        m = 1;
        if (c[t + 1] - c[t] <= 1) {
            if (c[t + 1] > c[t]) {
                const int j = row[c[t]];
                g[j] += v[c[t]] * r[t];
                H[j + (size_t)j * n] += v[c[t]] * v[c[t]];
            }
            continue;
        }
        int lo = row[c[t]], hi = row[c[t + 1] - 1];
        while (m < GN_ROWS && t + m < p->ncol && c[t + m + 1] - c[t + m] > 1) {
            lo = min_int(lo, row[c[t + m]]), hi = max_int(hi, row[c[t + m + 1] - 1]);
            ++m;
        }
        const int w = hi - lo + 1; /* D: m x w, row-major; row k is row t + k of R over the columns lo .. hi */
        memset(D, 0, sizeof(double) * (size_t)m * w);
        for (int k = 0; k < m; ++k)
            for (int a = c[t + k]; a < c[t + k + 1]; ++a) {
                D[k * w + row[a] - lo] = v[a];
                g[row[a]] += v[a] * r[t + k];
            }
        for (int j = 0; j < w; ++j) {
            int used = 0;
            for (int k = 0; k < m; ++k) used |= D[k * w + j] != 0.0;
            if (used) sub_rows(j + 1, m, -1.0, D + j, (size_t)w, D, (size_t)w, H + lo + (size_t)(lo + j) * n);
        }
    }
}

/* ------------------------------------------------------------------ calls of the generated functions */

static int call(hmpc_casadi_fn f, work_t *wk, int n_in, const double *const *in, int n_out, double *const *out) {
    for (int i = 0; i < n_in; ++i) wk->arg[i] = in[i];
    for (int i = 0; i < n_out; ++i) wk->res[i] = out[i];
    return f(wk->arg, wk->res, wk->iw, wk->w, 0);
}

/* ------------------------------------------------------------------ the algorithm */

/* Defects and Gauss-Newton expansion at (xs, us) [_expand]. Returns 0, or -1 if an evaluation failed. */
static int expand(const hmpc_ddp_problem *pb, const double *x0, const double *params, const double *refs,
                  const double *weights, const double *xs, const double *us, work_t *wk) {
    const int N = pb->N, nx = pb->nx, nu = pb->nu, nz = nx + nu;
    double cost = 0.0;
    for (int i = 0; i < nx; ++i) wk->d[i] = xs[i] - x0[i]; /* d_0 = x_0 - x0 */
    for (int k = 0; k < N; ++k) {
        const int m = pb->stage_model[k];
        const int ny = (int)(pb->y_offset[k + 1] - pb->y_offset[k]);
        const double *x = xs + (size_t)k * nx, *xn = x + nx;
        double *dn = wk->d + (size_t)(k + 1) * nx;
        /* F -> d_{k+1}, the nonzeros of [A B] -> AB_k, r, the nonzeros of R_z' -> rz */
        const double *in[5] = {x, us + (size_t)k * nu, params + pb->p_offset[k], refs + pb->y_offset[k],
                               weights + pb->y_offset[k]};
        double *out[4] = {dn, wk->AB + (size_t)k * wk->nnz_F, wk->r, wk->rz};
        if (call(pb->models[m].lin, wk, 5, in, 4, out)) return -1;
        for (int i = 0; i < nx; ++i) dn[i] -= xn[i]; /* d_{k+1} = F_k - x_{k+1} */
        cost += 0.5 * dot(ny, wk->r, wk->r);
        gauss_newton(wk->rzT + m, wk->rz, wk->r, wk->lz + (size_t)k * nz, wk->lzz + (size_t)k * nz * nz, wk->Rd);
    }
    /* terminal: r_N, R_x' -> l_x = R_x' r, l_xx = R_x' R_x (whole: the first V_xx) */
    const int ny = (int)(pb->y_offset[N + 1] - pb->y_offset[N]);
    const double *in[4] = {xs + (size_t)N * nx, params + pb->p_offset[N], refs + pb->y_offset[N],
                           weights + pb->y_offset[N]};
    double *out[2] = {wk->r, wk->rz};
    if (call(pb->term_lin, wk, 4, in, 2, out)) return -1;
    gauss_newton(&wk->rxT, wk->rz, wk->r, wk->lxN, wk->lxxN, wk->Rd);
    fill_lower(nx, wk->lxxN);
    wk->cost = cost + 0.5 * dot(ny, wk->r, wk->r);
    return 0;
}

/* Riccati recursion with the defects [_backward]. Returns 0, or 1 when Q_uu + mu I is not positive definite. */
static int backward(const hmpc_ddp_problem *pb, work_t *wk, double mu) {
    const int N = pb->N, nx = pb->nx, nu = pb->nu, nz = nx + nu, m1 = nx + 1;
    double *Vx = wk->Vx, *Vxx = wk->Vxx, *v = wk->v, *W = wk->W, *Wr = wk->Wr, *q = wk->q, *Q = wk->Q;
    double *L = wk->L, *G = wk->G, *Y = wk->Y;
    double stationarity = 0.0;
    memcpy(Vx, wk->lxN, sizeof(double) * (size_t)nx);
    memcpy(Vxx, wk->lxxN, sizeof(double) * (size_t)nx * nx);
    for (int k = N - 1; k >= 0; --k) {
        /* [A B]: the nonzeros of column j are AB[c[j] .. c[j+1]), in the rows row[c[j] ..] */
        const int *c = wk->Fz[pb->stage_model[k]].colind, *row = wk->Fz[pb->stage_model[k]].row;
        const double *AB = wk->AB + (size_t)k * wk->nnz_F, *lz = wk->lz + (size_t)k * nz;
        const double *lzz = wk->lzz + (size_t)k * nz * nz, *dn = wk->d + (size_t)(k + 1) * nx;
        double *kk = wk->kff + (size_t)k * nu, *Kk = wk->K + (size_t)k * nu * nx;
        /* v = V_x + V_xx d_{k+1}  (V_xx is exactly symmetric: column i is row i) */
        for (int i = 0; i < nx; ++i) v[i] = Vx[i] + dot(nx, Vxx + (size_t)i * nx, dn);
        /* q = (Q_x, Q_u) = l_z + [A B]' v;  W = V_xx [A B]: column j, the columns of V_xx by column j of [A B] */
        for (int j = 0; j < nz; ++j) {
            double s = 0.0, *Wj = W + (size_t)j * nx;
            for (int a = c[j]; a < c[j + 1]; ++a) s += AB[a] * v[row[a]];
            q[j] = lz[j] + s;
            memset(Wj, 0, sizeof(double) * (size_t)nx);
            add_rows(nx, c[j + 1] - c[j], AB + c[j], row + c[j], Vxx, (size_t)nx, Wj);
        }
        /* Q = l_zz + [A B]' W on its upper triangle: column i, rows l <= i, is l_zz's plus
           sum_m [A B]_mi W_ml, the rows m of Wr = W' (entries 0 .. i) by column i of [A B] */
        to_rows(nx, nz, W, Wr);
        for (int i = 0; i < nz; ++i) {
            double *Qi = Q + (size_t)i * nz;
            memcpy(Qi, lzz + (size_t)i * nz, sizeof(double) * (size_t)(i + 1));
            add_rows(i + 1, c[i + 1] - c[i], AB + c[i], row + c[i], Wr, (size_t)nz, Qi);
        }
        const double *Qu = q + nx;
        /* Cholesky L L' = Q_uu + mu I (L column-major; its entry (a, b), a >= b, from Q's (nx + b, nx + a)) */
        for (int b = 0; b < nu; ++b)
            for (int a = b; a < nu; ++a) L[a + b * nu] = Q[(nx + b) + (size_t)(nx + a) * nz] + (a == b ? mu : 0.0);
        if (cholesky(nu, L)) return 1;
        /* rows of G: (g_a, G_a) = row a of L^-1 (Q_u, Q_ux), by forward substitution over whole rows;
           row a of Q_ux is column nx + a of Q above its diagonal block */
        for (int a = 0; a < nu; ++a) {
            double *Ga = G + (size_t)a * m1;
            Ga[0] = Qu[a];
            memcpy(Ga + 1, Q + (size_t)(nx + a) * nz, sizeof(double) * (size_t)nx);
            sub_rows(m1, a, 1.0, L + a, (size_t)nu, G, (size_t)m1, Ga); /* - sum_{b<a} L_ab G_b */
            scale(m1, 1.0 / L[a + a * nu], Ga);
        }
        /* rows of Y = L'^-1 G by back substitution; (k, K) = -Y */
        for (int a = nu - 1; a >= 0; --a) {
            double *Ya = Y + (size_t)a * m1;
            memcpy(Ya, G + (size_t)a * m1, sizeof(double) * (size_t)m1);
            sub_rows(m1, nu - 1 - a, 1.0, L + a * nu + a + 1, 1, Ya + m1, (size_t)m1, Ya); /* - sum_{b>a} L_ba Y_b */
            scale(m1, 1.0 / L[a + a * nu], Ya);
            kk[a] = -Ya[0];
            for (int j = 0; j < nx; ++j) Kk[(size_t)a * nx + j] = -Ya[1 + j];
        }
        double s = max_abs(nu, Qu);
        if (s > stationarity) stationarity = s;
        /* value of the policy under the unregularized Q: V_x = Q_x - G'g - mu K'k, V_xx = Q_xx - G'G - mu K'K
           (K'k = Y'y and K'K = Y'Y for the rows (y_a, Y_a) of Y: the signs cancel); V_xx on its upper triangle,
           column j: Q_xx's minus the rows of G (of Y) up to j, by their entry j */
        memcpy(Vx, q, sizeof(double) * (size_t)nx);
        sub_rows(nx, nu, 1.0, G, (size_t)m1, G + 1, (size_t)m1, Vx);
        if (mu != 0.0) sub_rows(nx, nu, mu, Y, (size_t)m1, Y + 1, (size_t)m1, Vx);
        for (int j = 0; j < nx; ++j) {
            double *Vj = Vxx + (size_t)j * nx;
            memcpy(Vj, Q + (size_t)j * nz, sizeof(double) * (size_t)(j + 1));
            sub_rows(j + 1, nu, 1.0, G + 1 + j, (size_t)m1, G + 1, (size_t)m1, Vj);
            if (mu != 0.0) sub_rows(j + 1, nu, mu, Y + 1 + j, (size_t)m1, Y + 1, (size_t)m1, Vj);
        }
        fill_lower(nx, Vxx);
    }
    wk->stationarity = stationarity;
    return 0;
}

/* Slope g'dw and curvature dw'H dw of the cost along the linear rollout dw of the policy [_model]. */
static void quadratic_model(const hmpc_ddp_problem *pb, work_t *wk, double *slope_out, double *curvature_out) {
    const int N = pb->N, nx = pb->nx, nu = pb->nu, nz = nx + nu;
    double *dx = wk->dx, *dz = wk->dz, *dxn = wk->dxn;
    double slope = 0.0, curvature = 0.0;
    for (int i = 0; i < nx; ++i) dx[i] = -wk->d[i];
    for (int k = 0; k < N; ++k) {
        const pattern_t *F = wk->Fz + pb->stage_model[k];
        const double *AB = wk->AB + (size_t)k * wk->nnz_F, *lzz = wk->lzz + (size_t)k * nz * nz;
        const double *kk = wk->kff + (size_t)k * nu, *Kk = wk->K + (size_t)k * nu * nx;
        /* dz = (dx, k + K dx) */
        memcpy(dz, dx, sizeof(double) * (size_t)nx);
        for (int a = 0; a < nu; ++a) dz[nx + a] = kk[a] + dot(nx, Kk + (size_t)a * nx, dx);
        slope += dot(nz, wk->lz + (size_t)k * nz, dz);
        curvature += quad_upper(nz, lzz, dz);
        /* dx+ = [A B] dz + d_{k+1} */
        memset(dxn, 0, sizeof(double) * (size_t)nx);
        for (int j = 0; j < nz; ++j)
            for (int a = F->colind[j]; a < F->colind[j + 1]; ++a) dxn[F->row[a]] += AB[a] * dz[j];
        for (int i = 0; i < nx; ++i) dx[i] = dxn[i] + wk->d[(size_t)(k + 1) * nx + i];
    }
    *slope_out = slope + dot(nx, wk->lxN, dx);
    *curvature_out = curvature + quad_upper(nx, wk->lxxN, dx);
}

/* Nonlinear rollout of step alpha into (xt, ut) [_rollout]; its cost in *cost. Returns 0 or -1. */
static int rollout(const hmpc_ddp_problem *pb, const double *params, const double *refs, const double *weights,
                   const double *xs, const double *us, work_t *wk, double alpha, double *cost_out) {
    const int N = pb->N, nx = pb->nx, nu = pb->nu;
    double cost = 0.0, c;
    for (int i = 0; i < nx; ++i) wk->xt[i] = xs[i] - alpha * wk->d[i]; /* x^_0 = x_0 - alpha d_0 */
    for (int k = 0; k < N; ++k) {
        /* u^ = u + alpha k + K (x^ - x);  x^+ = F(x^, u^) - (1 - alpha) d_{k+1};  c = 1/2 |r(x^, u^)|^2 */
        const double *in[10] = {wk->xt + (size_t)k * nx, xs + (size_t)k * nx, us + (size_t)k * nu,
                                wk->kff + (size_t)k * nu, wk->K + (size_t)k * nu * nx, wk->d + (size_t)(k + 1) * nx,
                                params + pb->p_offset[k], refs + pb->y_offset[k], weights + pb->y_offset[k], &alpha};
        double *out[3] = {wk->xt + (size_t)(k + 1) * nx, wk->ut + (size_t)k * nu, &c};
        if (call(pb->models[pb->stage_model[k]].roll, wk, 10, in, 3, out)) return -1;
        cost += c;
    }
    const double *in[4] = {wk->xt + (size_t)N * nx, params + pb->p_offset[N], refs + pb->y_offset[N],
                           weights + pb->y_offset[N]};
    double *out[1] = {&c};
    if (call(pb->term_cost, wk, 4, in, 1, out)) return -1;
    *cost_out = cost + c;
    return 0;
}

/* Backtracking on the l1 merit [_line_search]: 1 with the step in (xt, ut) and its cost, 0 if none, -1 on
 * failure. */
static int line_search(const hmpc_ddp_problem *pb, const hmpc_ddp_options *o, const double *params,
                       const double *refs, const double *weights, const double *xs, const double *us, work_t *wk,
                       double *nu_merit, double *alpha_out, double *cost_out) {
    double slope, curvature, infeas = 0.0;
    quadratic_model(pb, wk, &slope, &curvature);
    for (size_t i = 0; i < (size_t)(pb->N + 1) * pb->nx; ++i) infeas += fabs(wk->d[i]);
    if (infeas > 0.0) { /* nu such that the model predicts a decrease (N&W 18.36) */
        double nu = (slope + 0.5 * curvature) / ((1.0 - o->merit_rho) * infeas);
        if (nu > *nu_merit) *nu_merit = nu;
    }
    const double phi0 = wk->cost + *nu_merit * infeas;
    const double noise = 1e-13 * (1.0 + fabs(phi0));
    for (double alpha = 1.0; alpha >= o->alpha_min; alpha *= 0.5) {
        const double predicted = alpha * (slope + 0.5 * alpha * curvature - *nu_merit * infeas);
        double cost;
        if (rollout(pb, params, refs, weights, xs, us, wk, alpha, &cost)) return -1;
        const double actual = cost + *nu_merit * (1.0 - alpha) * infeas - phi0;
        /* at round-off level the merit cannot tell a step apart: take it */
        if (fabs(predicted) <= noise || (predicted < 0.0 && actual <= o->accept_ratio * predicted)) {
            *alpha_out = alpha, *cost_out = cost;
            return 1;
        }
    }
    return 0;
}

static double raise_mu(const hmpc_ddp_options *o, double mu) {
    double m = mu * o->mu_factor;
    return o->mu_min > m ? o->mu_min : m; /* Python's max(mu_min, m) */
}

static double lower_mu(const hmpc_ddp_options *o, double mu) {
    mu /= o->mu_factor;
    return mu >= o->mu_min ? mu : 0.0;
}

/* The figures of iteration it to the caller's callback, if there is one [Reporter; iteration 0 is not reported]. */
static void report(const hmpc_ddp_options *o, int it, double cost, double defect, double stationarity, double step,
                   double mu) {
    if (!o->callback || it == 0) return;
    const double figures[HMPC_DDP_FIGURES] = {it, cost, defect, stationarity, step, mu};
    o->callback(o->user, figures);
}

/* ------------------------------------------------------------------ one solve [DDP.solve] */

int hmpc_ddp_solve(const hmpc_ddp_problem *pb, const hmpc_ddp_options *opt, const double *x0,
                   const double *params, const double *refs, const double *weights, double *xs, double *us,
                   double *gains, hmpc_ddp_result *res, void *work) {
    const int N = pb->N, nx = pb->nx, nu = pb->nu;
    work_t wk;
    layout(pb, (char *)work, &wk);
    double mu = opt->mu0, nu_merit = 0.0, max_defect = 0.0, alpha = 0.0; /* the step of the iteration */
    int it = 0, status = HMPC_DDP_MAX_ITER, has_policy = 0, fresh = 0;
    wk.cost = wk.stationarity = NAN; /* until the first linearization and backward pass */
    res->n_alphas = 0;
    for (;;) {
        /* 1. linearize (skipped after a failed line search: the iterate has not changed) */
        if (!fresh) {
            if (expand(pb, x0, params, refs, weights, xs, us, &wk)) {
                status = HMPC_DDP_EVAL_FAILED;
                has_policy = 0;
                break;
            }
            fresh = 1;
        }
        /* 2. backward pass, raising mu until Q_uu + mu I is positive definite (one try above mu_max) */
        int failed = backward(pb, &wk, mu);
        while (failed && mu <= opt->mu_max) {
            mu = raise_mu(opt, mu);
            failed = backward(pb, &wk, mu);
        }
        max_defect = max_abs((N + 1) * nx, wk.d);
        if (failed) {
            status = HMPC_DDP_REGULARIZATION_EXCEEDED;
            has_policy = 0;
            report(opt, it, wk.cost, max_defect, NAN, alpha, mu);
            break;
        }
        has_policy = 1;
        report(opt, it, wk.cost, max_defect, wk.stationarity, alpha, mu);
        /* 3. stopping test */
        if (max_defect <= opt->tol && wk.stationarity <= opt->tol * fmax(1.0, fabs(wk.cost))) {
            status = HMPC_DDP_CONVERGED;
            break;
        }
        if (it >= opt->max_iter) break;
        ++it;
        alpha = 0.0; /* until a step is accepted */
        /* 4. forward pass: line search on the merit */
        double step_cost;
        const int step = line_search(pb, opt, params, refs, weights, xs, us, &wk, &nu_merit, &alpha, &step_cost);
        if (step < 0) {
            status = HMPC_DDP_EVAL_FAILED;
            break;
        }
        if (step == 0) {
            mu = raise_mu(opt, mu);
            if (mu > opt->mu_max) {
                status = HMPC_DDP_LINE_SEARCH_FAILED;
                report(opt, it, wk.cost, max_defect, wk.stationarity, alpha, mu);
                break;
            }
            continue;
        }
        memcpy(xs, wk.xt, sizeof(double) * (size_t)(N + 1) * nx);
        memcpy(us, wk.ut, sizeof(double) * (size_t)N * nu);
        fresh = 0;
        res->alphas[res->n_alphas++] = alpha;
        mu = lower_mu(opt, mu);
        if (it >= opt->max_iter && !opt->final_expansion) { /* the step's policy stands; no expansion at it */
            wk.cost = step_cost, max_defect = (1.0 - alpha) * max_defect, wk.stationarity = NAN;
            report(opt, it, wk.cost, max_defect, wk.stationarity, alpha, mu);
            break;
        }
    }
    if (has_policy) memcpy(gains, wk.K, sizeof(double) * (size_t)N * nu * nx);
    res->status = status;
    res->iterations = it;
    res->has_policy = has_policy;
    res->cost = wk.cost;
    res->max_defect = max_defect;
    res->stationarity = wk.stationarity;
    res->mu = mu;
    res->merit_nu = nu_merit;
    return status;
}

/* ------------------------------------------------------------------ the augmented Lagrangian [AugmentedLagrangian] */

typedef struct {
    const hmpc_ddp_al_problem *ap;
    double *h, *e;   /* nc_max: the rows of one constraint, their shifted residual */
    hmpc_int *iw;    /* work of the h functions */
    double *w;
    const double **arg;
    double **res;
    /* the running solve, for the callback */
    const hmpc_ddp_options *opt;
    const double *params, *xs, *us;
    int offset;      /* iterations of the earlier outer iterations */
} al_work_t;

static int al_nc_max(const hmpc_ddp_al_problem *ap) {
    int n = ap->terminal.nc;
    for (int m = 0; m < ap->inner->n_models; ++m) n = max_int(n, ap->constraints[m].nc);
    return n;
}

static size_t al_layout(const hmpc_ddp_al_problem *ap, char *base, al_work_t *aw) {
    size_t off = hmpc_ddp_work_size(ap->inner), D = sizeof(double), nc = (size_t)al_nc_max(ap);
    aw->ap = ap;
    aw->h = take(base, &off, nc * D + D);
    aw->e = take(base, &off, nc * D + D);
    take_fn_work(base, &off, ap->sz_arg, ap->sz_res, ap->sz_iw, ap->sz_w, &aw->w, &aw->iw, &aw->arg, &aw->res);
    return off;
}

size_t hmpc_ddp_al_work_size(const hmpc_ddp_al_problem *pb) {
    al_work_t aw;
    return al_layout(pb, NULL, &aw);
}

/* The constraint of stage k (k = N: the terminal). */
static const hmpc_ddp_constraint *al_constraint(const hmpc_ddp_al_problem *ap, int k) {
    return k == ap->inner->N ? &ap->terminal : ap->constraints + ap->inner->stage_model[k];
}

/* Violation of the iterate (xs, us) and, with `update`, the penalty 1/2 |r_c|^2 of the inner problem of params
   (into *penalty) and lambda+ = rho e written over the multipliers in params [AugmentedLagrangian.outer].
   Returns 0, or -1 if an h failed. */
static int al_outer(al_work_t *aw, double *params, const double *xs, const double *us, int update,
                    double *violation_out, double *penalty_out) {
    const hmpc_ddp_al_problem *ap = aw->ap;
    const hmpc_ddp_problem *pb = ap->inner;
    const int N = pb->N, nx = pb->nx, nu = pb->nu;
    double violation = 0.0, penalty = 0.0;
    for (int k = 0; k <= N; ++k) {
        const hmpc_ddp_constraint *c = al_constraint(ap, k);
        if (c->nc == 0) continue;
        const int nc = c->nc;
        double *p = params + pb->p_offset[k], *lam = params + pb->p_offset[k + 1] - 1 - nc;
        const double rho = params[pb->p_offset[k + 1] - 1];
        for (int i = 0; i < aw->ap->sz_arg; ++i) aw->arg[i] = NULL;
        aw->arg[0] = xs + (size_t)k * nx;
        if (k < N) aw->arg[1] = us + (size_t)k * nu, aw->arg[2] = p;
        else aw->arg[1] = p;
        aw->res[0] = aw->h;
        if (c->h(aw->arg, aw->res, aw->iw, aw->w, 0)) return -1;
        for (int i = 0; i < nc; ++i) {
            const double h = aw->h[i], v = fmax(c->lower[i] - h, h - c->upper[i]);
            if (v > violation || v != v) violation = v; /* Python's max(.., initial=0): NaN wins */
            const double s = lam[i] / rho, hi = (h - c->upper[i]) + s, lo = (h - c->lower[i]) + s;
            aw->e[i] = (hi > 0.0 ? hi : 0.0) + (lo < 0.0 ? lo : 0.0);
        }
        if (!update) continue;
        const double sr = sqrt(rho);
        double rr = 0.0;
        for (int i = 0; i < nc; ++i) {
            const double r = sr * aw->e[i];
            rr += r * r;
            lam[i] = rho * aw->e[i];
        }
        penalty += 0.5 * rr;
    }
    *violation_out = violation;
    if (penalty_out) *penalty_out = penalty;
    return 0;
}

/* The inner solve's callback: its figures with the iteration counted on and the iterate's violation. */
static void al_report(void *user, const double *figures) {
    al_work_t *aw = user;
    double all[HMPC_DDP_AL_FIGURES], violation = NAN;
    memcpy(all, figures, sizeof(double) * HMPC_DDP_FIGURES);
    all[0] += aw->offset;
    if (al_outer(aw, (double *)aw->params, aw->xs, aw->us, 0, &violation, NULL)) violation = NAN;
    all[HMPC_DDP_FIGURES] = violation;
    aw->opt->callback(aw->opt->user, all);
}

static void al_set_rho(const hmpc_ddp_al_problem *ap, double *params, double rho) {
    const hmpc_ddp_problem *pb = ap->inner;
    for (int k = 0; k <= pb->N; ++k)
        if (al_constraint(ap, k)->nc > 0) params[pb->p_offset[k + 1] - 1] = rho;
}

/* The outer loop [AugmentedLagrangian.solve]. */
int hmpc_ddp_solve_al(const hmpc_ddp_al_problem *pb, const hmpc_ddp_options *opt, const hmpc_ddp_al_options *al,
                      const double *x0, double *params, const double *refs, const double *weights, double *rho,
                      double previous, double *xs, double *us, double *gains, hmpc_ddp_result *res,
                      hmpc_ddp_al_result *ares, void *work) {
    al_work_t aw;
    al_layout(pb, (char *)work, &aw);
    aw.opt = opt, aw.params = params, aw.xs = xs, aw.us = us, aw.offset = 0;
    hmpc_ddp_options inner = *opt;
    if (opt->callback) inner.callback = al_report, inner.user = &aw;
    double *alphas = res->alphas, violation = NAN, penalty = 0.0, r = *rho;
    int outer = 0, iterations = 0, n_alphas = 0, status;
    al_set_rho(pb, params, r);
    for (;;) {
        ++outer;
        res->alphas = alphas + n_alphas;
        const int st = hmpc_ddp_solve(pb->inner, &inner, x0, params, refs, weights, xs, us, gains, res, work);
        iterations += res->iterations, n_alphas += res->n_alphas;
        aw.offset = iterations;
        if (st < 0) {
            status = st;
            break;
        }
        if (al_outer(&aw, params, xs, us, 1, &violation, &penalty)) {
            status = HMPC_DDP_EVAL_FAILED;
            break;
        }
        if (st == HMPC_DDP_CONVERGED && violation <= al->constraint_tol) {
            status = HMPC_DDP_CONVERGED;
            break;
        }
        status = st == HMPC_DDP_REGULARIZATION_EXCEEDED || st == HMPC_DDP_LINE_SEARCH_FAILED ? st
                                                                                               : HMPC_DDP_MAX_OUTER;
        /* (also after the last one: the penalty of a warm start); rho rises only after a converged inner solve
           outside the tolerance */
        if (st == HMPC_DDP_CONVERGED && violation > 0.25 * previous && violation > al->constraint_tol) {
            const double grown = r * al->rho_factor;
            r = al->rho_max < grown ? al->rho_max : grown; /* Python's min(rho * factor, rho_max) */
        }
        previous = violation;
        if (outer >= al->max_outer) break;
        al_set_rho(pb, params, r);
    }
    res->alphas = alphas;
    res->n_alphas = n_alphas;
    res->iterations = iterations;
    ares->status = status;
    ares->outer_iterations = outer;
    ares->violation = violation;
    ares->cost = res->cost - penalty;
    ares->rho = *rho = r;
    return status;
}

void hmpc_ddp_al_inner_data(const hmpc_ddp_problem *inner, int np, int nc, int ny, int np_N, int ny_N,
                            const double *params, const double *lam, double rho, const double *refs,
                            double *inner_params, double *inner_refs) {
    const int N = inner->N;
    const size_t D = sizeof(double);
    for (int k = 0; k < N; ++k) {
        double *p = inner_params + inner->p_offset[k];
        memcpy(p, params + (size_t)k * np, D * (size_t)np);
        memcpy(p + np, lam + (size_t)k * nc, D * (size_t)nc);
        p[np + nc] = rho;
        memcpy(inner_refs + inner->y_offset[k], refs + (size_t)k * ny, D * (size_t)ny);
    }
    memcpy(inner_params + inner->p_offset[N], params + (size_t)N * np, D * (size_t)np_N);
    memcpy(inner_refs + inner->y_offset[N], refs + (size_t)N * ny, D * (size_t)ny_N);
}

void hmpc_ddp_al_multipliers(const hmpc_ddp_problem *inner, int np, int nc, const double *inner_params, double *lam) {
    for (int k = 0; k < inner->N; ++k)
        memcpy(lam + (size_t)k * nc, inner_params + inner->p_offset[k] + np, sizeof(double) * (size_t)nc);
}

void hmpc_ddp_uniform_layout(hmpc_int N, int np_al, int np_N, int ny_al, int ny_N, const double *w, const double *w_N,
                             hmpc_int *p_offset, hmpc_int *y_offset, double *weights) {
    for (hmpc_int k = 0; k <= N + 1; ++k) {
        p_offset[k] = k <= N ? k * np_al : N * np_al + np_N;
        y_offset[k] = k <= N ? k * ny_al : N * ny_al + ny_N;
    }
    for (hmpc_int k = 0; k < N; ++k) memcpy(weights + k * ny_al, w, sizeof(double) * (size_t)ny_al);
    memcpy(weights + N * ny_al, w_N, sizeof(double) * (size_t)ny_N);
}
