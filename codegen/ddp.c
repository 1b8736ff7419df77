/*
 * hmpc: Gauss-Newton multiple-shooting DDP, one solve in plain C99 (see ddp.h).
 *
 * Mirrors hmpc/solvers/ddp.py step by step (function names in brackets): linearize [_expand],
 * backward pass with regularization [_backward], quadratic model of the step [_model], nonlinear
 * rollout [_rollout], backtracking on the l1 merit [_line_search], the mu schedule and the stopping
 * test [solve]. Compile with -ffp-contract=off so that a*b+c is rounded as in the Python reference.
 */
#include "ddp.h"

#include <math.h>
#include <string.h>

/* ------------------------------------------------------------------ workspace */

typedef struct {
    /* quadratic model of the iterate */
    double *d;    /* (N+1) x nx defects */
    double *AB;   /* N x [nx x nz] [A_k B_k], column-major */
    double *lz;   /* N x nz cost gradient (l_x, l_u) */
    double *lzz;  /* N x [nz x nz] Gauss-Newton cost Hessian */
    double *lxN;  /* nx terminal gradient */
    double *lxxN; /* nx x nx terminal Hessian */
    double cost;
    /* policy */
    double *kff;  /* N x nu feedforward */
    double *K;    /* N x [nu x nx] feedback, column-major (the rollout function's vec K) */
    double stationarity;
    /* trial point of the line search */
    double *xt, *ut;
    /* scratch of the backward pass */
    double *Vx, *Vxx, *v, *P, *q, *Q, *L, *t, *M, *Vxxn, *ABr, *Kr;
    /* scratch of the linearization and the model */
    double *r, *Rz, *Rr, *dx, *dz, *dxn, *tz;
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

/* Lay the workspace out over `base`; returns its size in bytes. */
static size_t layout(const hmpc_ddp_problem *pb, char *base, work_t *wk) {
    const size_t N = (size_t)pb->N, nx = (size_t)pb->nx, nu = (size_t)pb->nu, nz = nx + nu;
    const size_t ny = (size_t)pb->ny_max, D = sizeof(double);
    size_t off = 0;
    wk->d = take(base, &off, (N + 1) * nx * D);
    wk->AB = take(base, &off, N * nx * nz * D);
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
    wk->P = take(base, &off, nx * nz * D);
    wk->q = take(base, &off, nz * D);
    wk->Q = take(base, &off, nz * nz * D);
    wk->L = take(base, &off, nu * nu * D);
    wk->t = take(base, &off, nu * D);
    wk->M = take(base, &off, nu * nx * D);
    wk->Vxxn = take(base, &off, nx * nx * D);
    wk->ABr = take(base, &off, nx * nz * D);
    wk->Kr = take(base, &off, nu * nx * D);
    wk->r = take(base, &off, ny * D);
    wk->Rz = take(base, &off, ny * nz * D);
    wk->Rr = take(base, &off, ny * nz * D);
    wk->dx = take(base, &off, nx * D);
    wk->dz = take(base, &off, nz * D);
    wk->dxn = take(base, &off, nx * D);
    wk->tz = take(base, &off, nz * D);
    wk->w = take(base, &off, (size_t)pb->sz_w * D + D);
    wk->iw = take(base, &off, (size_t)pb->sz_iw * sizeof(hmpc_int) + sizeof(hmpc_int));
    wk->arg = take(base, &off, (size_t)pb->sz_arg * sizeof(double *) + sizeof(double *));
    wk->res = take(base, &off, (size_t)pb->sz_res * sizeof(double *) + sizeof(double *));
    return off;
}

size_t hmpc_ddp_work_size(const hmpc_ddp_problem *pb) {
    work_t wk;
    return layout(pb, NULL, &wk);
}

/* ------------------------------------------------------------------ small dense linear algebra */

/* a'b with four partial sums (independent chains the compiler can pipeline or vectorize; fixed order) */
static double dot(int n, const double *a, const double *b) {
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

/* y += c x (n entries): the kernel of the matrix products below, independent entries (vectorizes) */
static void axpy(int n, double c, const double *restrict x, double *restrict y) {
    for (int i = 0; i < n; ++i) y[i] += c * x[i];
}

/* The rows of the column-major m x n matrix A, one after the other (Ar row-major m x n). */
static void to_rows(int m, int n, const double *A, double *Ar) {
    for (int j = 0; j < n; ++j)
        for (int i = 0; i < m; ++i) Ar[i * n + j] = A[i + j * m];
}

/* Copy the upper triangle of the n x n column-major G to its lower triangle. */
static void mirror(int n, double *G) {
    for (int j = 0; j < n; ++j)
        for (int i = 0; i < j; ++i) G[j + i * n] = G[i + j * n];
}

/* G = J' J (n x n, exactly symmetric) for J given by its m rows Jr (row-major m x n): the upper triangle
   accumulates row outer products, skipping the exact zeros of J (output Jacobians are often sparse). */
static void gram_rows(int m, int n, const double *Jr, double *G) {
    memset(G, 0, sizeof(double) * (size_t)n * n);
    for (int t = 0; t < m; ++t) {
        const double *row = Jr + (size_t)t * n;
        for (int j = 0; j < n; ++j)
            if (row[j] != 0.0) axpy(j + 1, row[j], row, G + (size_t)j * n);
    }
    mirror(n, G);
}

/* In place Cholesky A = L L' of the n x n matrix in L (row-major; only its lower triangle is read).
   Returns 0, or 1 when A is not positive definite (a pivot <= 0 or NaN, as LAPACK's potrf). */
static int cholesky(int n, double *L) {
    for (int j = 0; j < n; ++j) {
        double *Lj = L + j * n;
        double s = Lj[j] - dot(j, Lj, Lj);
        if (!(s > 0.0)) return 1;
        Lj[j] = sqrt(s);
        for (int i = j + 1; i < n; ++i) {
            double *Li = L + i * n;
            Li[j] = (Li[j] - dot(j, Li, Lj)) / Lj[j];
        }
    }
    return 0;
}

/* x = -(L L')^{-1} b for the row-major Cholesky factor L (n x n). */
static void chol_solve_neg(int n, const double *L, const double *b, double *x) {
    for (int i = 0; i < n; ++i) x[i] = (b[i] - dot(i, L + i * n, x)) / L[i * n + i]; /* L y = b */
    for (int i = n - 1; i >= 0; --i) {                                              /* L' x = y */
        x[i] /= L[i * n + i];
        const double *Li = L + i * n;
        for (int j = 0; j < i; ++j) x[j] -= Li[j] * x[i];
    }
    for (int i = 0; i < n; ++i) x[i] = -x[i];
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
        const hmpc_ddp_model *m = pb->models + pb->stage_model[k];
        const int ny = (int)(pb->y_offset[k + 1] - pb->y_offset[k]);
        const double *x = xs + (size_t)k * nx, *xn = x + nx;
        double *dn = wk->d + (size_t)(k + 1) * nx, *AB = wk->AB + (size_t)k * nx * nz;
        /* F -> d_{k+1}, [F_x F_u] -> AB_k, r, [r_x r_u] -> Rz (contiguous column-major blocks) */
        const double *in[5] = {x, us + (size_t)k * nu, params + pb->p_offset[k], refs + pb->y_offset[k],
                               weights + pb->y_offset[k]};
        double *out[6] = {dn, AB, AB + (size_t)nx * nx, wk->r, wk->Rz, wk->Rz + (size_t)ny * nx};
        if (call(m->lin, wk, 5, in, 6, out)) return -1;
        for (int i = 0; i < nx; ++i) dn[i] -= xn[i]; /* d_{k+1} = F_k - x_{k+1} */
        cost += 0.5 * dot(ny, wk->r, wk->r);
        /* l_z = R_z' r, l_zz = R_z' R_z */
        double *lz = wk->lz + (size_t)k * nz;
        for (int j = 0; j < nz; ++j) lz[j] = dot(ny, wk->Rz + (size_t)j * ny, wk->r);
        to_rows(ny, nz, wk->Rz, wk->Rr);
        gram_rows(ny, nz, wk->Rr, wk->lzz + (size_t)k * nz * nz);
    }
    /* terminal: r_N, r_x -> l_x = r_x' r, l_xx = r_x' r_x */
    const int ny = (int)(pb->y_offset[N + 1] - pb->y_offset[N]);
    const double *in[4] = {xs + (size_t)N * nx, params + pb->p_offset[N], refs + pb->y_offset[N],
                           weights + pb->y_offset[N]};
    double *out[2] = {wk->r, wk->Rz};
    if (call(pb->term_lin, wk, 4, in, 2, out)) return -1;
    for (int j = 0; j < nx; ++j) wk->lxN[j] = dot(ny, wk->Rz + (size_t)j * ny, wk->r);
    to_rows(ny, nx, wk->Rz, wk->Rr);
    gram_rows(ny, nx, wk->Rr, wk->lxxN);
    wk->cost = cost + 0.5 * dot(ny, wk->r, wk->r);
    return 0;
}

/* Riccati recursion with the defects [_backward]. Returns 0, or 1 when Q_uu + mu I is not positive definite. */
static int backward(const hmpc_ddp_problem *pb, work_t *wk, double mu) {
    const int N = pb->N, nx = pb->nx, nu = pb->nu, nz = nx + nu;
    double *Vx = wk->Vx, *Vxx = wk->Vxx, *v = wk->v, *P = wk->P, *q = wk->q, *Q = wk->Q;
    double *L = wk->L, *t = wk->t, *M = wk->M, *Vn = wk->Vxxn, *ABr = wk->ABr, *Kr = wk->Kr;
    double stationarity = 0.0;
    memcpy(Vx, wk->lxN, sizeof(double) * (size_t)nx);
    memcpy(Vxx, wk->lxxN, sizeof(double) * (size_t)nx * nx);
    for (int k = N - 1; k >= 0; --k) {
        const double *AB = wk->AB + (size_t)k * nx * nz, *lz = wk->lz + (size_t)k * nz;
        const double *lzz = wk->lzz + (size_t)k * nz * nz, *dn = wk->d + (size_t)(k + 1) * nx;
        double *kk = wk->kff + (size_t)k * nu, *Kk = wk->K + (size_t)k * nu * nx;
        /* v = V_x + V_xx d_{k+1}  (V_xx is exactly symmetric: column i is row i) */
        for (int i = 0; i < nx; ++i) v[i] = Vx[i] + dot(nx, Vxx + (size_t)i * nx, dn);
        /* q = (Q_x, Q_u) = l_z + [A B]' v */
        for (int j = 0; j < nz; ++j) q[j] = lz[j] + dot(nx, AB + (size_t)j * nx, v);
        /* P = V_xx [A B] (column j of P: the columns of V_xx combined by column j of [A B]) */
        for (int j = 0; j < nz; ++j) {
            double *Pj = P + (size_t)j * nx;
            memset(Pj, 0, sizeof(double) * (size_t)nx);
            for (int l = 0; l < nx; ++l)
                if (AB[l + (size_t)j * nx] != 0.0) axpy(nx, AB[l + (size_t)j * nx], Vxx + (size_t)l * nx, Pj);
        }
        /* Q = l_zz + [A B]' P, symmetric: its upper triangle from the rows of [A B], mirrored */
        to_rows(nx, nz, AB, ABr);
        for (int j = 0; j < nz; ++j) {
            double *Qj = Q + (size_t)j * nz;
            memset(Qj, 0, sizeof(double) * (size_t)(j + 1));
            for (int l = 0; l < nx; ++l)
                if (P[l + (size_t)j * nx] != 0.0) axpy(j + 1, P[l + (size_t)j * nx], ABr + (size_t)l * nz, Qj);
            for (int i = 0; i <= j; ++i) Qj[i] = lzz[i + (size_t)j * nz] + Qj[i];
        }
        mirror(nz, Q);
        const double *Qx = q, *Qu = q + nx;
        const double *Quu = Q + (size_t)nx * nz + nx; /* column b of Q_uu at Quu + b nz */
        /* Cholesky of Q_uu + mu I */
        for (int a = 0; a < nu; ++a)
            for (int b = 0; b < nu; ++b) L[a * nu + b] = Quu[a + (size_t)b * nz] + (a == b ? mu : 0.0);
        if (cholesky(nu, L)) return 1;
        /* k = -(Q_uu + mu I)^{-1} Q_u;  column j of K = -(Q_uu + mu I)^{-1} Q_ux[:, j] (Q_ux[:, j] = Q[nx.., j]) */
        chol_solve_neg(nu, L, Qu, kk);
        for (int j = 0; j < nx; ++j) chol_solve_neg(nu, L, Q + (size_t)j * nz + nx, Kk + (size_t)j * nu);
        double s = max_abs(nu, Qu);
        if (s > stationarity) stationarity = s;
        /* value of the policy under the unregularized Q (Tassa et al. 2012, eq. 11):
           t = Q_uu k + Q_u,  M = Q_uu K + Q_ux */
        for (int a = 0; a < nu; ++a) t[a] = 0.0;
        for (int b = 0; b < nu; ++b) axpy(nu, kk[b], Quu + (size_t)b * nz, t);
        for (int a = 0; a < nu; ++a) t[a] += Qu[a];
        for (int j = 0; j < nx; ++j) {
            double *Mj = M + (size_t)j * nu;
            memset(Mj, 0, sizeof(double) * (size_t)nu);
            for (int b = 0; b < nu; ++b)
                if (Kk[b + (size_t)j * nu] != 0.0) axpy(nu, Kk[b + (size_t)j * nu], Quu + (size_t)b * nz, Mj);
            for (int a = 0; a < nu; ++a) Mj[a] += Q[(nx + a) + (size_t)j * nz];
        }
        /* V_x = Q_x + K' t + Q_ux' k */
        for (int i = 0; i < nx; ++i)
            Vx[i] = Qx[i] + dot(nu, Kk + (size_t)i * nu, t) + dot(nu, Q + (size_t)i * nz + nx, kk);
        /* V_xx = Q_xx + K' M + Q_ux' K: symmetric in exact arithmetic, so its upper triangle, mirrored
           (the reference symmetrizes the full matrix). Row a of K: Kr; row a of Q_ux = column nx+a of Q. */
        to_rows(nu, nx, Kk, Kr);
        for (int j = 0; j < nx; ++j) {
            double *Vj = Vn + (size_t)j * nx;
            memset(Vj, 0, sizeof(double) * (size_t)(j + 1));
            for (int a = 0; a < nu; ++a) {
                const double m_aj = M[a + (size_t)j * nu], k_aj = Kk[a + (size_t)j * nu];
                if (m_aj != 0.0) axpy(j + 1, m_aj, Kr + (size_t)a * nx, Vj);
                if (k_aj != 0.0) axpy(j + 1, k_aj, Q + (size_t)(nx + a) * nz, Vj);
            }
            for (int i = 0; i <= j; ++i) Vxx[i + (size_t)j * nx] = Q[i + (size_t)j * nz] + Vj[i];
        }
        mirror(nx, Vxx);
    }
    wk->stationarity = stationarity;
    return 0;
}

/* Slope g'dw and curvature dw'H dw of the cost along the linear rollout dw of the policy [_model]. */
static void quadratic_model(const hmpc_ddp_problem *pb, work_t *wk, double *slope_out, double *curvature_out) {
    const int N = pb->N, nx = pb->nx, nu = pb->nu, nz = nx + nu;
    double *dx = wk->dx, *dz = wk->dz, *dxn = wk->dxn, *tz = wk->tz;
    double slope = 0.0, curvature = 0.0;
    for (int i = 0; i < nx; ++i) dx[i] = -wk->d[i];
    for (int k = 0; k < N; ++k) {
        const double *AB = wk->AB + (size_t)k * nx * nz, *lzz = wk->lzz + (size_t)k * nz * nz;
        const double *kk = wk->kff + (size_t)k * nu, *Kk = wk->K + (size_t)k * nu * nx;
        /* dz = (dx, k + K dx) */
        memcpy(dz, dx, sizeof(double) * (size_t)nx);
        for (int a = 0; a < nu; ++a) {
            double s = 0.0;
            for (int j = 0; j < nx; ++j) s += Kk[a + j * nu] * dx[j];
            dz[nx + a] = kk[a] + s;
        }
        slope += dot(nz, wk->lz + (size_t)k * nz, dz);
        for (int j = 0; j < nz; ++j) tz[j] = dot(nz, dz, lzz + (size_t)j * nz); /* (dz' l_zz)_j */
        curvature += dot(nz, tz, dz);
        /* dx+ = [A B] dz + d_{k+1} */
        for (int i = 0; i < nx; ++i) {
            double s = 0.0;
            for (int j = 0; j < nz; ++j) s += AB[i + j * nx] * dz[j];
            dxn[i] = s + wk->d[(size_t)(k + 1) * nx + i];
        }
        memcpy(dx, dxn, sizeof(double) * (size_t)nx);
    }
    for (int j = 0; j < nx; ++j) tz[j] = dot(nx, dx, wk->lxxN + (size_t)j * nx);
    *slope_out = slope + dot(nx, wk->lxN, dx);
    *curvature_out = curvature + dot(nx, tz, dx);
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

/* Backtracking on the l1 merit [_line_search]: 1 with the step in (xt, ut), 0 if none, -1 on failure. */
static int line_search(const hmpc_ddp_problem *pb, const hmpc_ddp_options *o, const double *params,
                       const double *refs, const double *weights, const double *xs, const double *us, work_t *wk,
                       double *nu_merit, double *alpha_out) {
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
            *alpha_out = alpha;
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

/* ------------------------------------------------------------------ one solve [DDP.solve] */

int hmpc_ddp_solve(const hmpc_ddp_problem *pb, const hmpc_ddp_options *opt, const double *x0,
                   const double *params, const double *refs, const double *weights, double *xs, double *us,
                   double *gains, hmpc_ddp_result *res, void *work) {
    const int N = pb->N, nx = pb->nx, nu = pb->nu;
    work_t wk;
    layout(pb, (char *)work, &wk);
    double mu = opt->mu0, nu_merit = 0.0, max_defect = 0.0, alpha = 1.0;
    int it = 0, status = HMPC_DDP_MAX_ITER, has_policy = 0, fresh = 0;
    wk.cost = wk.stationarity = NAN; /* until the first linearization and backward pass */
    res->n_alphas = res->n_log = 0;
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
            break;
        }
        has_policy = 1;
        if (res->log) {
            double *row = res->log + (size_t)res->n_log++ * HMPC_DDP_LOG_COLS;
            row[0] = it, row[1] = wk.cost, row[2] = max_defect, row[3] = wk.stationarity, row[4] = mu;
        }
        /* 3. stopping test */
        if (max_defect <= opt->tol && wk.stationarity <= opt->tol) {
            status = HMPC_DDP_CONVERGED;
            break;
        }
        if (it >= opt->max_iter) break;
        ++it;
        /* 4. forward pass: line search on the merit */
        const int step = line_search(pb, opt, params, refs, weights, xs, us, &wk, &nu_merit, &alpha);
        if (step < 0) {
            status = HMPC_DDP_EVAL_FAILED;
            break;
        }
        if (step == 0) {
            mu = raise_mu(opt, mu);
            if (mu > opt->mu_max) {
                status = HMPC_DDP_LINE_SEARCH_FAILED;
                break;
            }
            continue;
        }
        memcpy(xs, wk.xt, sizeof(double) * (size_t)(N + 1) * nx);
        memcpy(us, wk.ut, sizeof(double) * (size_t)N * nu);
        fresh = 0;
        res->alphas[res->n_alphas++] = alpha;
        mu = lower_mu(opt, mu);
    }
    /* gains: column-major K (nu x nx) of each stage -> row-major */
    if (has_policy)
        for (int k = 0; k < N; ++k)
            for (int a = 0; a < nu; ++a)
                for (int j = 0; j < nx; ++j)
                    gains[((size_t)k * nu + a) * nx + j] = wk.K[(size_t)k * nu * nx + a + (size_t)j * nu];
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
