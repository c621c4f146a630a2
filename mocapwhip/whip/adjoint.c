/* The backward pass of mocapwhip.whip.sensitivity in C: the dense outputs' adjoints and the
 * pass over the steps.
 *
 * Compiled into the same shared library as the CasADi-generated reverse-mode functions
 * (mocapwhip.whip.cache.get_adjoint), it calls the generated transposed derivatives of one
 * dense output (whip_adj_dense) and of one step (whip_adj1_step, whip_adj2_step on one or two
 * seeds) in a loop, so that a gradient calls compiled code twice rather than once per batch
 * of outputs and per chunk of steps. The arithmetic of every transposed derivative is the
 * generated code's own; what is written here is the bookkeeping around it, the same as the
 * Python it replaces (mocapwhip/whip/sensitivity.py: _dense_adjoint and the sums over its
 * results, _backward).
 *
 * Arrays are float64 (indices int64), C-ordered, time on axis 0.
 */
#include <string.h>

#include "driver_common.h"

DECLARE_CASADI(whip_adj_dense)
DECLARE_CASADI(whip_adj1_step)
DECLARE_CASADI(whip_adj2_step)

/* mocapwhip.whip.model.HERMITE: c = HERMITE (y0, h dy0, h^2 ddy0, y1, h dy1, h^2 ddy1). */
static const double HERMITE[6][6] = {{1.0, 0.0, 0.0, 0.0, 0.0, 0.0},
                                     {0.0, 1.0, 0.0, 0.0, 0.0, 0.0},
                                     {0.0, 0.0, 0.5, 0.0, 0.0, 0.0},
                                     {-10.0, -6.0, -1.5, 10.0, -4.0, 0.5},
                                     {15.0, 8.0, 1.5, -15.0, 7.0, -1.0},
                                     {-6.0, -3.0, -0.5, 6.0, -3.0, 0.5}};

/* Add the adjoint csum (6N) of one step's Hermite coefficients, for sum kq, to the adjoints
 * of (q, dq, ddq) at the step's two ends: direct[step] and direct[step + 1], (m + 1, n_k, 3N). */
static void flush(long n, long n_k, long kq, long step, double h, const double *csum,
                  double *direct) {
    double scale[6] = {1.0, h, h * h, 1.0, h, h * h};
    double *lo = direct + (step * n_k + kq) * 3 * n;
    double *hi = direct + ((step + 1) * n_k + kq) * 3 * n;
    long i, j, c;
    for (c = 0; c < 6; c++) {
        double *dst = c < 3 ? lo + c * n : hi + (c - 3) * n;
        for (i = 0; i < n; i++) {
            double u = 0.0;
            for (j = 0; j < 6; j++) u += HERMITE[j][c] * csum[j * n + i];
            dst[i] += u * scale[c];
        }
    }
}

/* The adjoints of r weighted dense outputs (sum, output) pairs, sorted by sum and then by
 * output time: pair p lies in step step_i[p] at the fraction s[p] of its length hs[p] (s),
 * with the handle acceleration acc[p] (2) and the weights w[p] (4: lam_x, lam_z, tip_x,
 * tip_z) of sum pair_k[p]. states (m + 1, 4N) are the steps' states. Writes the adjoint of
 * each pair's handle acceleration to accb (r, 2) and adds those of its step's end states'
 * (q, dq, ddq) to direct (m + 1, n_k, 3N). Returns 0, -1 when the work memory could not be
 * allocated, -2 when the generated function returned an error. */
int whip_dense_adjoints(long n, long n_k, const double *states, long r, const long long *pair_k,
                        const long long *step_i, const double *s, const double *hs,
                        const double *acc, const double *w, const double *k, const double *b,
                        double *direct, double *accb) {
    const long nx = 4 * n;
    work_t wk;
    double *coef = malloc(sizeof(double) * (size_t)(6 * n));
    double *coefb = malloc(sizeof(double) * (size_t)(6 * n));
    double *csum = calloc((size_t)(6 * n), sizeof(double));
    double sh[2];
    long p, i, coef_step = -1, group_k = -1, group_step = -1;
    double group_h = 0.0;
    int status = 0;
    if (!coef || !coefb || !csum || work_alloc(whip_adj_dense_work, &wk) != 0) {
        free(coef);
        free(coefb);
        free(csum);
        return -1;
    }
    for (p = 0; p < r; p++) {
        long step = (long)step_i[p], kq = (long)pair_k[p];
        if (kq != group_k || step != group_step) {
            if (group_step >= 0) flush(n, n_k, group_k, group_step, group_h, csum, direct);
            memset(csum, 0, sizeof(double) * (size_t)(6 * n));
            group_k = kq;
            group_step = step;
            group_h = hs[p];
        }
        if (step != coef_step) {
            hermite(n, states + step * nx, states + (step + 1) * nx, hs[p], coef);
            coef_step = step;
        }
        sh[0] = s[p] < 0.0 ? 0.0 : (s[p] > 1.0 ? 1.0 : s[p]);
        sh[1] = hs[p];
        wk.arg[0] = coef;
        wk.arg[1] = sh;
        wk.arg[2] = acc + 2 * p;
        wk.arg[3] = w + 4 * p;
        wk.arg[4] = k;
        wk.arg[5] = b;
        wk.res[0] = coefb;
        wk.res[1] = accb + 2 * p;
        if (whip_adj_dense(wk.arg, wk.res, wk.iw, wk.w, 0) != 0) {
            status = -2;
            break;
        }
        for (i = 0; i < 6 * n; i++) csum[i] += coefb[i];
    }
    if (status == 0 && group_step >= 0) flush(n, n_k, group_k, group_step, group_h, csum, direct);
    work_free(&wk);
    free(coef);
    free(coefb);
    free(csum);
    return status;
}

/* One generated transposed step: the adjoint xb of the state after it (without direct), the
 * state x before it, its stage accelerations acc (6), its length h, the seed (4 per sum) and
 * direct (3N per sum) -> out (the adjoint of x, 4N per sum) and accb (6 per sum). Returns the
 * generated function's status. */
static int adjoint_step(casadi_fun step, work_t *wk, const double *xb, const double *x,
                        const double *acc, const double *h, const double *k, const double *b,
                        const double *seed, const double *direct, double *out, double *accb) {
    wk->arg[0] = xb;
    wk->arg[1] = x;
    wk->arg[2] = acc;
    wk->arg[3] = h;
    wk->arg[4] = k;
    wk->arg[5] = b;
    wk->arg[6] = seed;
    wk->arg[7] = direct;
    wk->res[0] = out;
    wk->res[1] = accb;
    return step(wk->arg, wk->res, wk->iw, wk->w, 0);
}

/* The backward pass over the m steps for n_k = 1 or 2 sums: seeds (m, n_k, 4) the adjoints
 * of each step's outputs (handle force, tip relative to the handle at its end), direct
 * (m + 1, n_k, 3N) those of the states' (q, dq, ddq) from outside the steps; states (m + 1,
 * 4N), acc_st (m, 6) the handle accelerations at the stage times, hs (m,) the steps (s).
 * Steps two .. m - 1 are taken back on the first sum alone (the second has no adjoint
 * there), steps 0 .. two - 1 on both. Writes accb_st (m, 2, 6) (the second sum's rows only
 * where it is taken back) and xb_end (2, 4N): the adjoints of the initial state through the
 * steps, without direct[0] (the second row zero when two is 0). Returns 0, -1 when the work
 * memory could not be allocated, -2 when a generated function returned an error. */
int whip_backward(long n, long m, long n_k, long two, const double *states,
                  const double *acc_st, const double *hs, const double *k, const double *b,
                  const double *seeds, const double *direct, double *accb_st, double *xb_end) {
    const long nx = 4 * n;
    work_t wk1, wk2;
    double *xb1 = calloc((size_t)nx, sizeof(double));
    double *xb2 = calloc((size_t)(2 * nx), sizeof(double));
    double *out = malloc(sizeof(double) * (size_t)(2 * nx));
    long j;
    /* (a failed work_alloc leaves nothing allocated: the frees at the end are safe) */
    int ok1 = work_alloc(whip_adj1_step_work, &wk1) == 0;
    int ok2 = work_alloc(whip_adj2_step_work, &wk2) == 0;
    int status = (xb1 && xb2 && out && ok1 && ok2) ? 0 : -1;
    for (j = m - 1; status == 0 && j >= 0; j--) {
        const double *seed_j = seeds + j * n_k * 4;
        const double *direct_j = direct + (j + 1) * n_k * 3 * n;
        if (j >= two || n_k == 1) {
            if (adjoint_step(whip_adj1_step, &wk1, xb1, states + j * nx, acc_st + j * 6,
                             hs + j, k, b, seed_j, direct_j, out, accb_st + j * 12) != 0) {
                status = -2;
                break;
            }
            memcpy(xb1, out, sizeof(double) * (size_t)nx);
        } else {
            if (j == two - 1) memcpy(xb2, xb1, sizeof(double) * (size_t)nx);
            if (adjoint_step(whip_adj2_step, &wk2, xb2, states + j * nx, acc_st + j * 6,
                             hs + j, k, b, seed_j, direct_j, out, accb_st + j * 12) != 0) {
                status = -2;
                break;
            }
            memcpy(xb2, out, sizeof(double) * (size_t)(2 * nx));
        }
    }
    if (status == 0) {
        if (two > 0 && n_k > 1) {
            memcpy(xb_end, xb2, sizeof(double) * (size_t)(2 * nx));
        } else {
            memcpy(xb_end, xb1, sizeof(double) * (size_t)nx);
            memset(xb_end + nx, 0, sizeof(double) * (size_t)nx);
        }
    }
    work_free(&wk1);
    work_free(&wk2);
    free(xb1);
    free(xb2);
    free(out);
    return status;
}
