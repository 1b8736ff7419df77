/* The WB-MPC problem's stage columns gathered from a CD-MPC plan and the reference table (hmpc.mpc.gather).

   Stage i of a solve starting at t0 is at t_i = t0 + i dt. Its plan interval k is the last whose planned start
   time is at most t_i, clamped to the plan's intervals; the reference time is the choreography's, the interval
   mapped linearly onto its key interval (timing adaptation), and the reference row the table's nearest grid row
   to it (ties to even), clamped to the table. Each segment copies `width` doubles of one source row into the
   stage's column; which row is the segment's `row` kind. Two scalars are written too: the time since the
   interval's planned start (unclamped) and the rate d(choreography time)/dt of the interval.
   The arithmetic is numpy's, operation by operation (hmpc.mpc.gather.problem_columns): the columns are bit for bit. */

#include <math.h>
#include <string.h>

#include "gather.h"

/* Fill out (n_stages x g->width, row-major) for stage times t0 + i dt and the base rotation R̄ (row-major);
   returns 0. */
int hmpc_wb_gather(const hmpc_gather *g, double t0, double dt, long long n_stages, const double *r_bar,
                   double *out) {
    for (long long i = 0; i < n_stages; ++i) {
        const double t = t0 + dt * (double)i;
        long long k = -1;
        while (k + 1 <= g->n_intervals && g->times[k + 1] <= t) ++k; /* searchsorted(times, t, "right") - 1 */
        if (k > g->n_intervals - 1) k = g->n_intervals - 1;
        if (k < 0) k = 0;
        const double span = g->times[k + 1] - g->times[k];
        const double rate = (g->key_times[k + 1] - g->key_times[k]) / span;
        const double elapsed = t - g->times[k];
        const double t_ref = g->key_times[k] + rate * fmin(fmax(elapsed, 0.0), span);
        long long ref = (long long)nearbyint((t_ref - g->table_t0) / g->table_dt);
        if (ref < 0) ref = 0;
        if (ref > g->table_rows - 1) ref = g->table_rows - 1;
        double *col = out + i * g->width;
        for (long long s = 0; s < g->n_segments; ++s) {
            const hmpc_segment *seg = g->segments + s;
            const long long row = seg->row == HMPC_ROW_INTERVAL ? k : seg->row == HMPC_ROW_NEXT ? k + 1
                : seg->row == HMPC_ROW_REFERENCE ? ref : g->key_rows[k];
            memcpy(col + seg->dest, seg->data + row * seg->stride, (size_t)seg->width * sizeof(double));
        }
        col[g->elapsed_col] = elapsed;
        col[g->rate_col] = rate;
        memcpy(col + g->r_bar_col, r_bar, 9 * sizeof(double));
    }
    return 0;
}
