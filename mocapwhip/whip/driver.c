/* The step control and the output sampling of mocapwhip.whip.simulate in C.
 *
 * Compiled into the same shared library as the CasADi-generated whip functions
 * (mocapwhip.whip.cache), it calls the generated single step (whip_step) and the single dense
 * outputs (whip_dense, whip_dense_tip) in a loop, so that a simulation calls compiled code
 * once per stretch of equal steps and once for all its outputs, not once per chunk and per
 * batch, and no step is computed after one that fails. The arithmetic of every step and
 * every dense output is the generated code's own; what is written here is the bookkeeping
 * around it, the same rules as the Python loops it replaces (mocapwhip/whip/simulate.py:
 * _integrate, _sample).
 *
 * Arrays are float64, C-ordered, time on axis 0.
 */
#include <math.h>
#include <string.h>

#include "driver_common.h"

DECLARE_CASADI(whip_step)
DECLARE_CASADI(whip_dense)
DECLARE_CASADI(whip_dense_tip)

/* n_sub steps of h (s) from the state x0 (4N,), one call of whip_step each, until the last
 * or the first step that fails a check: a Newton defect above max_defect, a link rotation
 * above max_rotation, a non-finite state or a local error estimate above tol (pass INFINITY
 * for no error check); the comparisons are written so that a NaN fails them.
 *
 * acc (n_sub, 6): the handle accelerations at every step's stage times. Accepted step j
 * writes row j of states (4N), lam (2), aux (2N + 3), defect and error. bad_res (3,)
 * receives the failing step's res (defect, rotation, error estimate).
 *
 * Returns the number of steps accepted (n_sub when none failed), or -1 when the work memory
 * could not be allocated, -2 when the generated step returned an error. */
long whip_steps(long n, const double *x0, const double *acc, long n_sub, double h, double tol,
                double max_defect, double max_rotation, const double *k, const double *b,
                double *states, double *lam, double *aux, double *defect, double *error,
                double *bad_res) {
    const long nx = 4 * n, naux = 2 * n + 3;
    work_t wk;
    double res[3];
    const double *x = x0;
    long j, c, done = 0;
    if (work_alloc(whip_step_work, &wk) != 0) return -1;
    for (j = 0; j < n_sub; j++) {
        double *xj = states + j * nx;
        int finite = 1;
        wk.arg[0] = x;
        wk.arg[1] = acc + j * 6;
        wk.arg[2] = &h;
        wk.arg[3] = k;
        wk.arg[4] = b;
        wk.res[0] = xj;
        wk.res[1] = lam + j * 2;
        wk.res[2] = res;
        wk.res[3] = aux + j * naux;
        if (whip_step(wk.arg, wk.res, wk.iw, wk.w, 0) != 0) {
            done = -2;
            break;
        }
        for (c = 0; c < nx; c++) {
            if (!isfinite(xj[c])) {
                finite = 0;
                break;
            }
        }
        if (!(res[0] <= max_defect) || !(res[1] <= max_rotation) || !finite
                || !(res[2] <= tol)) {
            bad_res[0] = res[0];
            bad_res[1] = res[1];
            bad_res[2] = res[2];
            break;
        }
        defect[j] = res[0];
        error[j] = res[2];
        x = xj;
        done = j + 1;
    }
    work_free(&wk);
    return done;
}

/* The motion at the output times t_out (n_out,), sorted, from the m accepted steps: t_grid
 * (m + 1,) step ends from the start, states (m + 1, 4N), lams (m + 1, 2), step_aux (m + 1,
 * 2N + 3). An output within on_grid of a step's length from a step end (other than the
 * initial state) takes that step's values; any other output is the dense output of its step
 * (whip_dense with geometry, else whip_dense_tip) at the handle acceleration acc_out (n_out,
 * 2). Writes q, dq (n_out, N), lam (n_out, 2) and aux (n_out, 2N + 3 with geometry, else 2:
 * the tip relative to the handle). Returns 0, -1 when the work memory could not be
 * allocated, -2 when a generated function returned an error. */
int whip_sample(long n, long m, const double *t_grid, const double *states, const double *lams,
                const double *step_aux, long n_out, const double *t_out, const double *acc_out,
                const double *k, const double *b, int geometry, double on_grid, double *q,
                double *dq, double *lam, double *aux) {
    const long nx = 4 * n, naux_step = 2 * n + 3, naux = geometry ? 2 * n + 3 : 2;
    casadi_fun dense = geometry ? whip_dense : whip_dense_tip;
    work_t wk;
    double *coef = malloc(sizeof(double) * (size_t)(6 * n));
    double *y = malloc(sizeof(double) * (size_t)(2 * n));
    double sh[2];
    long j, p = 0, coef_step = -1;
    int status = 0;
    if (!coef || !y || work_alloc(geometry ? whip_dense_work : whip_dense_tip_work, &wk) != 0) {
        free(coef);
        free(y);
        return -1;
    }
    for (j = 0; j < n_out; j++) {
        double t = t_out[j], hs, s;
        long idx, node;
        int at_end, on;
        while (p <= m && t_grid[p] <= t) p++; /* p: the step ends at or before t */
        idx = p - 1;
        if (idx < 0) idx = 0;
        if (idx > m - 1) idx = m - 1;
        hs = t_grid[idx + 1] - t_grid[idx];
        s = (t - t_grid[idx]) / hs;
        at_end = s >= 1.0 - on_grid;
        node = at_end ? idx + 1 : idx;
        on = (at_end || s <= on_grid) && node > 0;
        if (on) {
            memcpy(q + j * n, states + node * nx, sizeof(double) * (size_t)n);
            memcpy(dq + j * n, states + node * nx + n, sizeof(double) * (size_t)n);
            memcpy(lam + j * 2, lams + node * 2, sizeof(double) * 2);
            memcpy(aux + j * naux, step_aux + node * naux_step + (geometry ? 0 : 2 * n - 2),
                   sizeof(double) * (size_t)naux);
            continue;
        }
        if (idx != coef_step) {
            hermite(n, states + idx * nx, states + (idx + 1) * nx, hs, coef);
            coef_step = idx;
        }
        sh[0] = s < 0.0 ? 0.0 : (s > 1.0 ? 1.0 : s);
        sh[1] = hs;
        wk.arg[0] = coef;
        wk.arg[1] = sh;
        wk.arg[2] = acc_out + j * 2;
        wk.arg[3] = k;
        wk.arg[4] = b;
        wk.res[0] = y;
        wk.res[1] = lam + j * 2;
        wk.res[2] = aux + j * naux;
        if (dense(wk.arg, wk.res, wk.iw, wk.w, 0) != 0) {
            status = -2;
            break;
        }
        memcpy(q + j * n, y, sizeof(double) * (size_t)n);
        memcpy(dq + j * n, y + n, sizeof(double) * (size_t)n);
    }
    work_free(&wk);
    free(coef);
    free(y);
    return status;
}
