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
#include <stdlib.h>
#include <string.h>

typedef long long casadi_int;

#define DECLARE(name)                                                                   \
    int name(const double **arg, double **res, casadi_int *iw, double *w, int mem);     \
    int name##_work(casadi_int *sz_arg, casadi_int *sz_res, casadi_int *sz_iw,          \
                    casadi_int *sz_w);
DECLARE(whip_adj_dense)
DECLARE(whip_adj1_step)
DECLARE(whip_adj2_step)

typedef int (*casadi_work)(casadi_int *, casadi_int *, casadi_int *, casadi_int *);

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
 * from the states a and z (q, dq, ddq, ...) at its ends (mocapwhip.whip.model.
 * hermite_coefficients, operation for operation). */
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
    double seed2[8];
    double *direct2 = malloc(sizeof(double) * (size_t)(6 * n));
    long j;
    int status = 0;
    if (!xb1 || !xb2 || !out || !direct2 || work_alloc(whip_adj1_step_work, &wk1) != 0) {
        free(xb1);
        free(xb2);
        free(out);
        free(direct2);
        return -1;
    }
    if (work_alloc(whip_adj2_step_work, &wk2) != 0) {
        work_free(&wk1);
        free(xb1);
        free(xb2);
        free(out);
        free(direct2);
        return -1;
    }
    for (j = m - 1; j >= 0; j--) {
        const double *seed_j = seeds + j * n_k * 4;
        const double *direct_j = direct + (j + 1) * n_k * 3 * n;
        if (j >= two || n_k == 1) {
            wk1.arg[0] = xb1;
            wk1.arg[1] = states + j * nx;
            wk1.arg[2] = acc_st + j * 6;
            wk1.arg[3] = hs + j;
            wk1.arg[4] = k;
            wk1.arg[5] = b;
            wk1.arg[6] = seed_j;
            wk1.arg[7] = direct_j;
            wk1.res[0] = out;
            wk1.res[1] = accb_st + j * 12;
            if (whip_adj1_step(wk1.arg, wk1.res, wk1.iw, wk1.w, 0) != 0) {
                status = -2;
                break;
            }
            memcpy(xb1, out, sizeof(double) * (size_t)nx);
        } else {
            if (j == two - 1) memcpy(xb2, xb1, sizeof(double) * (size_t)nx);
            memcpy(seed2, seed_j, sizeof(double) * 8);
            memcpy(direct2, direct_j, sizeof(double) * (size_t)(6 * n));
            wk2.arg[0] = xb2;
            wk2.arg[1] = states + j * nx;
            wk2.arg[2] = acc_st + j * 6;
            wk2.arg[3] = hs + j;
            wk2.arg[4] = k;
            wk2.arg[5] = b;
            wk2.arg[6] = seed2;
            wk2.arg[7] = direct2;
            wk2.res[0] = out;
            wk2.res[1] = accb_st + j * 12;
            if (whip_adj2_step(wk2.arg, wk2.res, wk2.iw, wk2.w, 0) != 0) {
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
    free(direct2);
    return status;
}
