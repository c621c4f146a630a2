/* What driver.c and adjoint.c share: the work memory of a CasADi-generated function and the
 * quintic Hermite coefficients of the dense output. Included by both (static functions). */
#ifndef MOCAPWHIP_DRIVER_COMMON_H
#define MOCAPWHIP_DRIVER_COMMON_H

#include <stdlib.h>

typedef long long casadi_int;

typedef int (*casadi_fun)(const double **, double **, casadi_int *, double *, int);
typedef int (*casadi_work)(casadi_int *, casadi_int *, casadi_int *, casadi_int *);

/* Declares a generated function and its work-size query. */
#define DECLARE_CASADI(name)                                                            \
    int name(const double **arg, double **res, casadi_int *iw, double *w, int mem);     \
    int name##_work(casadi_int *sz_arg, casadi_int *sz_res, casadi_int *sz_iw,          \
                    casadi_int *sz_w);

/* The work memory of one generated function (work_alloc, work_free). */
typedef struct {
    const double **arg;
    double **res;
    casadi_int *iw;
    double *w;
} work_t;

static void work_free(work_t *wk) {
    free((void *)wk->arg);
    free(wk->res);
    free(wk->iw);
    free(wk->w);
    wk->arg = NULL;
    wk->res = NULL;
    wk->iw = NULL;
    wk->w = NULL;
}

/* Allocate wk for the function whose sizes `size` reports; on failure nothing stays
 * allocated and -1 is returned. */
static int work_alloc(casadi_work size, work_t *wk) {
    casadi_int n_arg, n_res, n_iw, n_w;
    wk->arg = NULL;
    wk->res = NULL;
    wk->iw = NULL;
    wk->w = NULL;
    if (size(&n_arg, &n_res, &n_iw, &n_w) != 0) return -1;
    wk->arg = malloc(sizeof(double *) * (size_t)(n_arg > 8 ? n_arg : 8));
    wk->res = malloc(sizeof(double *) * (size_t)(n_res > 8 ? n_res : 8));
    wk->iw = malloc(sizeof(casadi_int) * (size_t)(n_iw > 1 ? n_iw : 1));
    wk->w = malloc(sizeof(double) * (size_t)(n_w > 1 ? n_w : 1));
    if (!wk->arg || !wk->res || !wk->iw || !wk->w) {
        work_free(wk);
        return -1;
    }
    return 0;
}

/* The quintic Hermite coefficients c_0..c_5 (6N, N each) of the angles across a step of h
 * from the states a and z (q, dq, ddq, ...) at its ends: the formula of
 * mocapwhip.whip.model.hermite_coefficients, operation for operation. */
static void hermite(long n, const double *a, const double *z, double h, double *coef) {
    long i;
    for (i = 0; i < n; i++) {
        double y0 = a[i], dy0 = a[n + i], ddy0 = a[2 * n + i];
        double y1 = z[i], dy1 = z[n + i], ddy1 = z[2 * n + i];
        double d0 = h * dy0, d1 = h * dy1;
        double a0 = h * h * ddy0, a1 = h * h * ddy1;
        double dy = y1 - y0;
        coef[i] = y0;
        coef[n + i] = d0;
        coef[2 * n + i] = 0.5 * a0;
        coef[3 * n + i] = 10.0 * dy - 6.0 * d0 - 4.0 * d1 - 1.5 * a0 + 0.5 * a1;
        coef[4 * n + i] = -15.0 * dy + 8.0 * d0 + 7.0 * d1 + 1.5 * a0 - a1;
        coef[5 * n + i] = 6.0 * dy - 3.0 * d0 - 3.0 * d1 - 0.5 * a0 + 0.5 * a1;
    }
}

#endif
