/* hmpc_wb_gather: the WB-MPC problem's stage columns from a CD-MPC plan and the reference table (gather.c). */
#ifndef HMPC_GATHER_H
#define HMPC_GATHER_H

#ifdef __cplusplus
extern "C" {
#endif

enum { HMPC_ROW_INTERVAL = 0, HMPC_ROW_NEXT = 1, HMPC_ROW_REFERENCE = 2, HMPC_ROW_KEY = 3 };

typedef struct {
    const double *data; /* row 0 of the source */
    long long stride;   /* doubles from one row to the next */
    long long width;    /* doubles copied */
    long long dest;     /* their first column in the stage's column */
    long long row;      /* HMPC_ROW_*: which row */
} hmpc_segment;

typedef struct {
    long long n_intervals;    /* N: the plan's intervals */
    const double *times;      /* N + 1 planned key-frame times [s] */
    const double *key_times;  /* N + 1 choreography key-frame times [s] */
    const long long *key_rows; /* N: the table row of each interval's first key frame */
    double table_t0, table_dt; /* the table's grid [s] */
    long long table_rows;
    const hmpc_segment *segments;
    long long n_segments;
    long long elapsed_col, rate_col; /* where the two scalars go */
    long long r_bar_col;      /* where the 9 entries of R̄ (row-major) go */
    long long width;          /* doubles in one stage's column */
} hmpc_gather;

/* Fill out (n_stages x g->width, row-major) for stage times t0 + i dt and the base rotation R̄ (row-major);
   returns 0. */
int hmpc_wb_gather(const hmpc_gather *g, double t0, double dt, long long n_stages, const double *r_bar,
                   double *out);

#ifdef __cplusplus
} /* extern "C" */
#endif

#endif /* HMPC_GATHER_H */
