/* squeal native FMU: the nonlinear transient of spec section 15 (see transient.h).
 *
 * A port of squeal_model/_transient_kernel.py (run_hold without recording, _build, _candidates,
 * _root, _first_root, _state_at) and of TransientSystem.initial_state / advance_transient; it
 * follows them step by step, so that the C and the core take the same kinks. The 6 x 6
 * eigen-decomposition (numpy.linalg.eig in the core) is balancing, Householder reduction to
 * Hessenberg form and the shifted double QR iteration with back-substitution (EISPACK hqr2,
 * after the public-domain JAMA). No allocation after sq_transient_init.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "transient.h"

#define SQ_TR_GRID_PER_PERIOD 32.0
#define SQ_TR_MAX_STALLS 10000
#define SQ_TR_TWO_PI 6.283185307179586

/* -- complex helpers (re, im pairs; no complex.h) --------------------------------------- */
static void sq_tr_cexp(double re, double im, double *er, double *ei) {
    double a = exp(re);
    *er = a * cos(im);
    *ei = a * sin(im);
}

/* x / y (Smith) */
static void sq_tr_cdiv(double xr, double xi, double yr, double yi, double *qr, double *qi) {
    double r, d;
    if (fabs(yr) > fabs(yi)) {
        r = yi / yr;
        d = yr + r * yi;
        *qr = (xr + r * xi) / d;
        *qi = (xi - r * xr) / d;
    } else {
        r = yr / yi;
        d = yi + r * yr;
        *qr = (r * xr + xi) / d;
        *qi = (r * xi - xr) / d;
    }
}

/* -- eigen-decomposition of a real 6 x 6 matrix ---------------------------------------- */
#define N6 6

/* Balance A in place (power-of-two diagonal similarity D^-1 A D; scale = diag(D)). */
static void sq_tr_balance(double A[N6][N6], double scale[N6]) {
    int i, j, noconv, sweeps = 0;
    for (i = 0; i < N6; i++) scale[i] = 1.0;
    do {
        noconv = 0;
        for (i = 0; i < N6; i++) {
            double c = 0.0, r = 0.0, f = 1.0, g, s;
            for (j = 0; j < N6; j++)
                if (j != i) {
                    c += fabs(A[j][i]);
                    r += fabs(A[i][j]);
                }
            if (c == 0.0 || r == 0.0) continue;
            g = r / 2.0;
            s = c + r;
            while (c < g) {
                f *= 2.0;
                c *= 4.0;
            }
            g = r * 2.0;
            while (c > g) {
                f /= 2.0;
                c /= 4.0;
            }
            if ((c + r) / f < 0.95 * s) {
                noconv = 1;
                scale[i] *= f;
                for (j = 0; j < N6; j++) A[i][j] /= f;
                for (j = 0; j < N6; j++) A[j][i] *= f;
            }
        }
    } while (noconv && ++sweeps < 100);
}

/* Householder reduction to upper Hessenberg form H, accumulating the transformations in V (orthes). */
static void sq_tr_orthes(double H[N6][N6], double V[N6][N6]) {
    double ort[N6];
    int m, i, j;
    const int low = 0, high = N6 - 1;
    memset(ort, 0, sizeof ort);
    for (m = low + 1; m <= high - 1; m++) {
        double scale = 0.0;
        for (i = m; i <= high; i++) scale += fabs(H[i][m - 1]);
        if (scale != 0.0) {
            double h = 0.0, g, f;
            for (i = high; i >= m; i--) {
                ort[i] = H[i][m - 1] / scale;
                h += ort[i] * ort[i];
            }
            g = sqrt(h);
            if (ort[m] > 0) g = -g;
            h = h - ort[m] * g;
            ort[m] = ort[m] - g;
            for (j = m; j < N6; j++) {
                f = 0.0;
                for (i = high; i >= m; i--) f += ort[i] * H[i][j];
                f = f / h;
                for (i = m; i <= high; i++) H[i][j] -= f * ort[i];
            }
            for (i = 0; i <= high; i++) {
                f = 0.0;
                for (j = high; j >= m; j--) f += ort[j] * H[i][j];
                f = f / h;
                for (j = m; j <= high; j++) H[i][j] -= f * ort[j];
            }
            ort[m] = scale * ort[m];
            H[m][m - 1] = scale * g;
        }
    }
    for (i = 0; i < N6; i++)
        for (j = 0; j < N6; j++) V[i][j] = (i == j ? 1.0 : 0.0);
    for (m = high - 1; m >= low + 1; m--) {
        if (H[m][m - 1] != 0.0) {
            for (i = m + 1; i <= high; i++) ort[i] = H[i][m - 1];
            for (j = m; j <= high; j++) {
                double g = 0.0;
                for (i = m; i <= high; i++) g += ort[i] * V[i][j];
                g = (g / ort[m]) / H[m][m - 1]; /* double division avoids possible underflow */
                for (i = m; i <= high; i++) V[i][j] += g * ort[i];
            }
        }
    }
}

/* Real Schur form by the shifted double QR iteration and the eigenvectors by back-substitution (hqr2).
 * d + i e are the eigenvalues; a complex pair is (d[k] + i e[k], d[k+1] + i e[k+1]) with e[k] > 0,
 * its vectors in columns k and k + 1 of V (real and imaginary parts, one of the two conjugates). */
static int sq_tr_hqr2(double H[N6][N6], double V[N6][N6], double d[N6], double e[N6]) {
    const int nn = N6, low = 0, high = N6 - 1;
    const double eps = 2.220446049250313e-16;
    int n = nn - 1, i, j, k, l, m, iter = 0, total = 0;
    double exshift = 0.0, p = 0, q = 0, r = 0, s = 0, z = 0, t, w, x, y, norm = 0.0;
    for (i = 0; i < nn; i++) {
        for (j = (i > 0 ? i - 1 : 0); j < nn; j++) norm += fabs(H[i][j]);
    }
    while (n >= low) {
        l = n;
        while (l > low) {
            s = fabs(H[l - 1][l - 1]) + fabs(H[l][l]);
            if (s == 0.0) s = norm;
            if (fabs(H[l][l - 1]) < eps * s) break;
            l--;
        }
        if (l == n) { /* one root */
            H[n][n] = H[n][n] + exshift;
            d[n] = H[n][n];
            e[n] = 0.0;
            n--;
            iter = 0;
        } else if (l == n - 1) { /* two roots */
            w = H[n][n - 1] * H[n - 1][n];
            p = (H[n - 1][n - 1] - H[n][n]) / 2.0;
            q = p * p + w;
            z = sqrt(fabs(q));
            H[n][n] = H[n][n] + exshift;
            H[n - 1][n - 1] = H[n - 1][n - 1] + exshift;
            x = H[n][n];
            if (q >= 0) { /* real pair */
                z = (p >= 0) ? p + z : p - z;
                d[n - 1] = x + z;
                d[n] = d[n - 1];
                if (z != 0.0) d[n] = x - w / z;
                e[n - 1] = 0.0;
                e[n] = 0.0;
                x = H[n][n - 1];
                s = fabs(x) + fabs(z);
                p = x / s;
                q = z / s;
                r = sqrt(p * p + q * q);
                p = p / r;
                q = q / r;
                for (j = n - 1; j < nn; j++) {
                    z = H[n - 1][j];
                    H[n - 1][j] = q * z + p * H[n][j];
                    H[n][j] = q * H[n][j] - p * z;
                }
                for (i = 0; i <= n; i++) {
                    z = H[i][n - 1];
                    H[i][n - 1] = q * z + p * H[i][n];
                    H[i][n] = q * H[i][n] - p * z;
                }
                for (i = low; i <= high; i++) {
                    z = V[i][n - 1];
                    V[i][n - 1] = q * z + p * V[i][n];
                    V[i][n] = q * V[i][n] - p * z;
                }
            } else { /* complex pair */
                d[n - 1] = x + p;
                d[n] = x + p;
                e[n - 1] = z;
                e[n] = -z;
            }
            n = n - 2;
            iter = 0;
        } else { /* no convergence yet */
            if (++total > 60 * nn) return 1;
            x = H[n][n];
            y = 0.0;
            w = 0.0;
            if (l < n) {
                y = H[n - 1][n - 1];
                w = H[n][n - 1] * H[n - 1][n];
            }
            if (iter == 10) { /* Wilkinson's original ad hoc shift */
                exshift += x;
                for (i = low; i <= n; i++) H[i][i] -= x;
                s = fabs(H[n][n - 1]) + fabs(H[n - 1][n - 2]);
                x = y = 0.75 * s;
                w = -0.4375 * s * s;
            }
            if (iter == 30) { /* MATLAB's ad hoc shift */
                s = (y - x) / 2.0;
                s = s * s + w;
                if (s > 0) {
                    s = sqrt(s);
                    if (y < x) s = -s;
                    s = x - w / ((y - x) / 2.0 + s);
                    for (i = low; i <= n; i++) H[i][i] -= s;
                    exshift += s;
                    x = y = w = 0.964;
                }
            }
            iter = iter + 1;
            m = n - 2;
            while (m >= l) { /* two consecutive small sub-diagonal elements */
                z = H[m][m];
                r = x - z;
                s = y - z;
                p = (r * s - w) / H[m + 1][m] + H[m][m + 1];
                q = H[m + 1][m + 1] - z - r - s;
                r = H[m + 2][m + 1];
                s = fabs(p) + fabs(q) + fabs(r);
                p = p / s;
                q = q / s;
                r = r / s;
                if (m == l) break;
                if (fabs(H[m][m - 1]) * (fabs(q) + fabs(r)) <
                    eps * (fabs(p) * (fabs(H[m - 1][m - 1]) + fabs(z) + fabs(H[m + 1][m + 1]))))
                    break;
                m--;
            }
            for (i = m + 2; i <= n; i++) {
                H[i][i - 2] = 0.0;
                if (i > m + 2) H[i][i - 3] = 0.0;
            }
            for (k = m; k <= n - 1; k++) { /* double QR step, rows l..n, columns m..n */
                int notlast = (k != n - 1);
                if (k != m) {
                    p = H[k][k - 1];
                    q = H[k + 1][k - 1];
                    r = notlast ? H[k + 2][k - 1] : 0.0;
                    x = fabs(p) + fabs(q) + fabs(r);
                    if (x == 0.0) continue;
                    p = p / x;
                    q = q / x;
                    r = r / x;
                }
                s = sqrt(p * p + q * q + r * r);
                if (p < 0) s = -s;
                if (s != 0) {
                    if (k != m)
                        H[k][k - 1] = -s * x;
                    else if (l != m)
                        H[k][k - 1] = -H[k][k - 1];
                    p = p + s;
                    x = p / s;
                    y = q / s;
                    z = r / s;
                    q = q / p;
                    r = r / p;
                    for (j = k; j < nn; j++) {
                        p = H[k][j] + q * H[k + 1][j];
                        if (notlast) {
                            p = p + r * H[k + 2][j];
                            H[k + 2][j] = H[k + 2][j] - p * z;
                        }
                        H[k][j] = H[k][j] - p * x;
                        H[k + 1][j] = H[k + 1][j] - p * y;
                    }
                    for (i = 0; i <= (n < k + 3 ? n : k + 3); i++) {
                        p = x * H[i][k] + y * H[i][k + 1];
                        if (notlast) {
                            p = p + z * H[i][k + 2];
                            H[i][k + 2] = H[i][k + 2] - p * r;
                        }
                        H[i][k] = H[i][k] - p;
                        H[i][k + 1] = H[i][k + 1] - p * q;
                    }
                    for (i = low; i <= high; i++) {
                        p = x * V[i][k] + y * V[i][k + 1];
                        if (notlast) {
                            p = p + z * V[i][k + 2];
                            V[i][k + 2] = V[i][k + 2] - p * r;
                        }
                        V[i][k] = V[i][k] - p;
                        V[i][k + 1] = V[i][k + 1] - p * q;
                    }
                }
            }
        }
    }
    if (norm == 0.0) return 0;
    /* back-substitute to find the vectors of the upper triangular form */
    for (n = nn - 1; n >= 0; n--) {
        p = d[n];
        q = e[n];
        if (q == 0) { /* real vector */
            l = n;
            H[n][n] = 1.0;
            for (i = n - 1; i >= 0; i--) {
                w = H[i][i] - p;
                r = 0.0;
                for (j = l; j <= n; j++) r = r + H[i][j] * H[j][n];
                if (e[i] < 0.0) {
                    z = w;
                    s = r;
                } else {
                    l = i;
                    if (e[i] == 0.0) {
                        H[i][n] = (w != 0.0) ? -r / w : -r / (eps * norm);
                    } else { /* real equations */
                        x = H[i][i + 1];
                        y = H[i + 1][i];
                        q = (d[i] - p) * (d[i] - p) + e[i] * e[i];
                        t = (x * s - z * r) / q;
                        H[i][n] = t;
                        H[i + 1][n] = (fabs(x) > fabs(z)) ? (-r - w * t) / x : (-s - y * t) / z;
                    }
                    t = fabs(H[i][n]); /* overflow control */
                    if ((eps * t) * t > 1)
                        for (j = i; j <= n; j++) H[j][n] = H[j][n] / t;
                }
            }
        } else if (q < 0) { /* complex vector */
            l = n - 1;
            if (fabs(H[n][n - 1]) > fabs(H[n - 1][n])) {
                H[n - 1][n - 1] = q / H[n][n - 1];
                H[n - 1][n] = -(H[n][n] - p) / H[n][n - 1];
            } else {
                sq_tr_cdiv(0.0, -H[n - 1][n], H[n - 1][n - 1] - p, q, &H[n - 1][n - 1], &H[n - 1][n]);
            }
            H[n][n - 1] = 0.0;
            H[n][n] = 1.0;
            for (i = n - 2; i >= 0; i--) {
                double ra = 0.0, sa = 0.0, vr, vi;
                for (j = l; j <= n; j++) {
                    ra = ra + H[i][j] * H[j][n - 1];
                    sa = sa + H[i][j] * H[j][n];
                }
                w = H[i][i] - p;
                if (e[i] < 0.0) {
                    z = w;
                    r = ra;
                    s = sa;
                } else {
                    l = i;
                    if (e[i] == 0) {
                        sq_tr_cdiv(-ra, -sa, w, q, &H[i][n - 1], &H[i][n]);
                    } else { /* complex equations */
                        x = H[i][i + 1];
                        y = H[i + 1][i];
                        vr = (d[i] - p) * (d[i] - p) + e[i] * e[i] - q * q;
                        vi = (d[i] - p) * 2.0 * q;
                        if (vr == 0.0 && vi == 0.0)
                            vr = eps * norm * (fabs(w) + fabs(q) + fabs(x) + fabs(y) + fabs(z));
                        sq_tr_cdiv(x * r - z * ra + q * sa, x * s - z * sa - q * ra, vr, vi, &H[i][n - 1], &H[i][n]);
                        if (fabs(x) > (fabs(z) + fabs(q))) {
                            H[i + 1][n - 1] = (-ra - w * H[i][n - 1] + q * H[i][n]) / x;
                            H[i + 1][n] = (-sa - w * H[i][n] - q * H[i][n - 1]) / x;
                        } else {
                            sq_tr_cdiv(-r - y * H[i][n - 1], -s - y * H[i][n], z, q, &H[i + 1][n - 1], &H[i + 1][n]);
                        }
                    }
                    t = fmax(fabs(H[i][n - 1]), fabs(H[i][n])); /* overflow control */
                    if ((eps * t) * t > 1)
                        for (j = i; j <= n; j++) {
                            H[j][n - 1] = H[j][n - 1] / t;
                            H[j][n] = H[j][n] / t;
                        }
                }
            }
        }
    }
    /* back-transformation: the eigenvectors of the original matrix */
    for (j = nn - 1; j >= low; j--)
        for (i = low; i <= high; i++) {
            z = 0.0;
            for (k = low; k <= (j < high ? j : high); k++) z = z + V[i][k] * H[k][j];
            V[i][j] = z;
        }
    return 0;
}

/* |A v - lambda v|_1 of a complex vector v (A real). */
static double sq_tr_residual(const double A[N6][N6], double lr, double li, const double *vr, const double *vi) {
    double res = 0.0;
    int i, j;
    for (i = 0; i < N6; i++) {
        double ar = 0.0, ai = 0.0;
        for (j = 0; j < N6; j++) {
            ar += A[i][j] * vr[j];
            ai += A[i][j] * vi[j];
        }
        ar -= lr * vr[i] - li * vi[i];
        ai -= lr * vi[i] + li * vr[i];
        res += fabs(ar) + fabs(ai);
    }
    return res;
}

int sq_eig6(const double A[36], double lam_re[6], double lam_im[6], double V_re[36], double V_im[36]) {
    double B[N6][N6], H[N6][N6], V[N6][N6], d[N6], e[N6], scale[N6];
    int i, k;
    for (i = 0; i < N6; i++)
        for (k = 0; k < N6; k++) B[i][k] = A[N6 * i + k];
    for (i = 0; i < N6; i++)
        if (!isfinite(B[i][0]) || !isfinite(B[i][1]) || !isfinite(B[i][2]) || !isfinite(B[i][3]) ||
            !isfinite(B[i][4]) || !isfinite(B[i][5]))
            return 1;
    sq_tr_balance(B, scale);
    memcpy(H, B, sizeof H);
    sq_tr_orthes(H, V);
    if (sq_tr_hqr2(H, V, d, e)) return 1;
    for (k = 0; k < N6; k++) {
        double vr[N6], vi[N6];
        if (e[k] == 0.0) {
            for (i = 0; i < N6; i++) {
                vr[i] = V[i][k];
                vi[i] = 0.0;
            }
            lam_re[k] = d[k];
            lam_im[k] = 0.0;
        } else if (e[k] > 0.0 && k + 1 < N6) {
            /* the pair's vector is column k +- i column k + 1: take the sign that solves A v = lambda v */
            double ur[N6], ui[N6], wr[N6], wi[N6], plus, minus;
            for (i = 0; i < N6; i++) {
                ur[i] = V[i][k];
                ui[i] = V[i][k + 1];
                wr[i] = V[i][k];
                wi[i] = -V[i][k + 1];
            }
            plus = sq_tr_residual((const double(*)[N6])B, d[k], e[k], ur, ui);
            minus = sq_tr_residual((const double(*)[N6])B, d[k], e[k], wr, wi);
            for (i = 0; i < N6; i++) {
                vr[i] = ur[i];
                vi[i] = plus <= minus ? ui[i] : wi[i];
            }
            lam_re[k] = d[k];
            lam_im[k] = e[k];
            lam_re[k + 1] = d[k];
            lam_im[k + 1] = -e[k];
            for (i = 0; i < N6; i++) {
                V_re[N6 * i + k + 1] = vr[i] * scale[i];
                V_im[N6 * i + k + 1] = -vi[i] * scale[i];
            }
        } else {
            continue; /* the second of a pair: written with the first */
        }
        for (i = 0; i < N6; i++) {
            V_re[N6 * i + k] = vr[i] * scale[i];
            V_im[N6 * i + k] = vi[i] * scale[i];
        }
    }
    for (k = 0; k < N6; k++) { /* unit columns, as LAPACK's */
        double norm = 0.0;
        for (i = 0; i < N6; i++) norm += V_re[N6 * i + k] * V_re[N6 * i + k] + V_im[N6 * i + k] * V_im[N6 * i + k];
        norm = sqrt(norm);
        if (!(norm > 0.0) || !isfinite(norm)) return 1;
        for (i = 0; i < N6; i++) {
            V_re[N6 * i + k] /= norm;
            V_im[N6 * i + k] /= norm;
        }
    }
    return 0;
}

/* Inverse of a complex n x n matrix, n <= 6 (row-major, Gauss-Jordan, partial pivoting); non-zero when singular. */
static int sq_tr_cinv(int n, const double *Ar, const double *Ai, double *Xr, double *Xi) {
    double ar[N6][2 * N6], ai[N6][2 * N6];
    int r, c, i;
    for (r = 0; r < n; r++)
        for (c = 0; c < n; c++) {
            ar[r][c] = Ar[n * r + c];
            ai[r][c] = Ai[n * r + c];
            ar[r][n + c] = (r == c) ? 1.0 : 0.0;
            ai[r][n + c] = 0.0;
        }
    for (c = 0; c < n; c++) {
        int piv = c; /* pivots by |re| + |im|: within a factor sqrt(2) of the modulus, without hypot's cost */
        double best = fabs(ar[c][c]) + fabs(ai[c][c]), pr, pi;
        for (r = c + 1; r < n; r++) {
            double v = fabs(ar[r][c]) + fabs(ai[r][c]);
            if (v > best) {
                best = v;
                piv = r;
            }
        }
        if (!(best > 0.0)) return 1;
        if (piv != c)
            for (i = 0; i < 2 * n; i++) {
                double tr = ar[c][i], ti = ai[c][i];
                ar[c][i] = ar[piv][i];
                ai[c][i] = ai[piv][i];
                ar[piv][i] = tr;
                ai[piv][i] = ti;
            }
        pr = ar[c][c];
        pi = ai[c][c];
        for (i = 0; i < 2 * n; i++) sq_tr_cdiv(ar[c][i], ai[c][i], pr, pi, &ar[c][i], &ai[c][i]);
        for (r = 0; r < n; r++) {
            double lr, li;
            if (r == c) continue;
            lr = ar[r][c];
            li = ai[r][c];
            if (lr == 0.0 && li == 0.0) continue;
            for (i = 0; i < 2 * n; i++) {
                ar[r][i] -= lr * ar[c][i] - li * ai[c][i];
                ai[r][i] -= lr * ai[c][i] + li * ar[c][i];
            }
        }
    }
    for (r = 0; r < n; r++)
        for (c = 0; c < n; c++) {
            Xr[n * r + c] = ar[r][n + c];
            Xi[n * r + c] = ai[r][n + c];
        }
    return 0;
}

/* The modes of an undamped piece (F = [[0, I], [-A, 0]], A = M^-1 K) from the 3 x 3 A: for each eigenvalue
 * mu_k of A (sq_eig3, in closed form) the pair lambda = +-sqrt(-mu_k) with the eigenvectors (w_k, lambda w_k),
 * A w_k = mu_k w_k (sq_eigvec3), and V^-1 in closed form from W^-1 (rows 1/2 (W^-1_k, +-W^-1_k / lambda)).
 * Non-zero when it cannot or when F V = V diag(lambda) does not hold to round-off (the general path decides). */
static int sq_tr_undamped_modes(const double A[9], sq_piece *P) {
    sq_complex mu[3], w[3][3], s[3];
    double Wr[9], Wi[9], Xr[9], Xi[9], cn[3];
    int k, i, j;
    sq_eig3(A, mu);
    for (k = 0; k < 3; k++) {
        double norm = 0.0;
        s[k] = sq_csqrt(sq_c(-mu[k].re, -mu[k].im));
        if (!(fabs(s[k].re) + fabs(s[k].im) > 0.0)) return 1;
        sq_eigvec3(A, mu[k], w[k]);
        for (i = 0; i < 3; i++) norm += w[k][i].re * w[k][i].re + w[k][i].im * w[k][i].im;
        norm = sqrt(norm);
        if (!(norm > 0.0) || !isfinite(norm)) return 1;
        for (i = 0; i < 3; i++) {
            w[k][i].re /= norm;
            w[k][i].im /= norm;
            Wr[3 * i + k] = w[k][i].re;
            Wi[3 * i + k] = w[k][i].im;
        }
        cn[k] = 1.0 / sqrt(1.0 + s[k].re * s[k].re + s[k].im * s[k].im); /* unit columns of V */
    }
    if (sq_tr_cinv(3, Wr, Wi, Xr, Xi)) return 1;
    for (k = 0; k < 3; k++) {
        double ir, ii; /* 1 / s_k */
        sq_tr_cdiv(1.0, 0.0, s[k].re, s[k].im, &ir, &ii);
        for (j = 0; j < 2; j++) {
            int col = 2 * k + j;
            double sg = j == 0 ? 1.0 : -1.0, half = 0.5 / cn[k];
            P->lam_re[col] = sg * s[k].re;
            P->lam_im[col] = sg * s[k].im;
            for (i = 0; i < 3; i++) {
                double xr = Xr[3 * k + i], xi = Xi[3 * k + i];
                P->V_re[N6 * i + col] = cn[k] * w[k][i].re;
                P->V_im[N6 * i + col] = cn[k] * w[k][i].im;
                P->V_re[N6 * (3 + i) + col] = sg * cn[k] * (s[k].re * w[k][i].re - s[k].im * w[k][i].im);
                P->V_im[N6 * (3 + i) + col] = sg * cn[k] * (s[k].re * w[k][i].im + s[k].im * w[k][i].re);
                P->Vi_re[N6 * col + i] = half * xr;
                P->Vi_im[N6 * col + i] = half * xi;
                P->Vi_re[N6 * col + 3 + i] = sg * half * (xr * ir - xi * ii);
                P->Vi_im[N6 * col + 3 + i] = sg * half * (xr * ii + xi * ir);
            }
        }
    }
    /* F V = V diag(lambda): v_high = lambda v_low and -A v_low = lambda v_high, to round-off of |F v| = |lambda| */
    for (j = 0; j < N6; j++) {
        double res = 0.0;
        for (i = 0; i < 3; i++) {
            double ar = 0.0, ai = 0.0, lr = P->lam_re[j], li = P->lam_im[j];
            double vr = P->V_re[N6 * i + j], vi = P->V_im[N6 * i + j];
            double hr = P->V_re[N6 * (3 + i) + j], hi = P->V_im[N6 * (3 + i) + j];
            res += fabs(hr - (lr * vr - li * vi)) + fabs(hi - (lr * vi + li * vr));
            for (k = 0; k < 3; k++) {
                ar -= A[3 * i + k] * P->V_re[N6 * k + j];
                ai -= A[3 * i + k] * P->V_im[N6 * k + j];
            }
            res += fabs(ar - (lr * hr - li * hi)) + fabs(ai - (lr * hi + li * hr));
        }
        if (!(res <= 1e-10 * hypot(P->lam_re[j], P->lam_im[j]))) return 1;
    }
    return 0;
}

/* max column sum of |re| + |im| (complex, row-major): the 1-norm within a factor sqrt(2) */
static double sq_tr_norm1(const double *Ar, const double *Ai) {
    double best = 0.0;
    int r, c;
    for (c = 0; c < N6; c++) {
        double s = 0.0;
        for (r = 0; r < N6; r++) s += fabs(Ar[N6 * r + c]) + fabs(Ai[N6 * r + c]);
        if (s > best) best = s;
    }
    return best;
}

/* Solve K q = f (3 x 3, partial pivoting) and the 1-norm condition number of K; non-zero when singular. */
static int sq_tr_solve3(const double K[9], const double f[3], double q[3], double *cond) {
    double a[3][7];
    double knorm = 0.0, inorm = 0.0;
    int r, c, i;
    for (c = 0; c < 3; c++) {
        double s = fabs(K[c]) + fabs(K[3 + c]) + fabs(K[6 + c]);
        if (s > knorm) knorm = s;
    }
    for (r = 0; r < 3; r++) {
        for (c = 0; c < 3; c++) {
            a[r][c] = K[3 * r + c];
            a[r][3 + c] = (r == c) ? 1.0 : 0.0;
        }
        a[r][6] = f[r];
    }
    for (c = 0; c < 3; c++) {
        int piv = c;
        for (r = c + 1; r < 3; r++)
            if (fabs(a[r][c]) > fabs(a[piv][c])) piv = r;
        if (!(a[piv][c] != 0.0)) return 1;
        if (piv != c)
            for (i = 0; i < 7; i++) {
                double t = a[c][i];
                a[c][i] = a[piv][i];
                a[piv][i] = t;
            }
        for (r = c + 1; r < 3; r++) {
            double l = a[r][c] / a[c][c];
            for (i = c; i < 7; i++) a[r][i] -= l * a[c][i];
        }
    }
    {
        double X[3][4];
        for (c = 3; c < 7; c++)
            for (r = 2; r >= 0; r--) {
                double s = a[r][c];
                for (i = r + 1; i < 3; i++) s -= a[r][i] * X[i][c - 3];
                X[r][c - 3] = s / a[r][r];
            }
        for (c = 0; c < 3; c++) {
            double s = fabs(X[0][c]) + fabs(X[1][c]) + fabs(X[2][c]);
            if (s > inorm) inorm = s;
        }
        for (r = 0; r < 3; r++) q[r] = X[r][3];
    }
    *cond = knorm * inorm;
    return !isfinite(*cond);
}

/* -- the pad --------------------------------------------------------------------------- */
void sq_transient_free(sq_transient *tr) {
    free(tr->x);
    free(tr->c0);
    free(tr->cache);
    tr->x = tr->c0 = tr->c1 = tr->c2 = NULL;
    tr->cache = NULL;
    tr->m = 0;
    tr->gen = 0;
}

int sq_transient_init(sq_transient *tr, const sq_model *m, const sq_params *p, char *msg) {
    int j, n = 0, i;
    sq_transient_free(tr);
    for (j = 0; j < m->nx; j++)
        if (m->k[j] > 0) n++;
    if (n == 0) {
        if (msg) snprintf(msg, SQ_MSG, "column_stiffness: no column carries a spring");
        return SQ_EPARAM;
    }
    tr->x = (double *)malloc((size_t)n * sizeof(double));
    tr->c0 = (double *)malloc(3 * ((size_t)n + 1) * sizeof(double));
    tr->cache = (sq_piece *)malloc(SQ_TR_CACHE * sizeof(sq_piece));
    if (tr->x == NULL || tr->c0 == NULL || tr->cache == NULL) {
        sq_transient_free(tr);
        if (msg) snprintf(msg, SQ_MSG, "out of memory for the transient of %d spring columns", n);
        return SQ_ENOMEM;
    }
    tr->c1 = tr->c0 + n + 1;
    tr->c2 = tr->c1 + n + 1;
    tr->m = n;
    tr->c0[0] = tr->c1[0] = tr->c2[0] = 0.0;
    n = 0;
    for (j = 0; j < m->nx; j++)
        if (m->k[j] > 0) {
            double k = m->k[j], x = m->x[j];
            tr->x[n] = x;
            tr->c0[n + 1] = tr->c0[n] + k; /* numpy.cumsum: sequential */
            tr->c1[n + 1] = tr->c1[n] + k * x;
            tr->c2[n + 1] = tr->c2[n] + k * (x * x);
            n++;
        }
    tr->kd = p->disc_stiffness_n_per_m;
    tr->ks = m->ks;
    tr->ksx = m->ksx;
    tr->ksxx = m->ksxx;
    tr->harm = p->friction_arm_m;
    for (i = 0; i < 3; i++) {
        tr->mass[i] = m->mass[i];
        tr->damping[i] = m->damping[i];
    }
    for (i = 0; i < SQ_TR_CACHE; i++) tr->cache[i].gen = 0;
    tr->gen = 0;
    tr->mu = tr->u = 0.0;
    return SQ_OK;
}

int sq_transient_start(const sq_transient *tr, const double q_eq[3], double perturbation_m, sq_transient_state *st,
                       char *msg) {
    int j, lo = -1, hi = -1;
    double z0 = q_eq[0] + perturbation_m, big = -HUGE_VAL;
    for (j = 0; j < tr->m; j++) {
        double delta = z0 - q_eq[1] - tr->x[j] * q_eq[2];
        double d_eq = q_eq[0] - q_eq[1] - tr->x[j] * q_eq[2];
        if (d_eq > big) big = d_eq;
        if (delta > 0) {
            if (lo < 0) lo = j;
            hi = j + 1;
        }
    }
    if (lo < 0) {
        if (msg)
            snprintf(msg, SQ_MSG,
                     "perturbation_m: %g m opens every column at t = 0 (the largest compression at equilibrium is "
                     "%.3g m); use a smaller disc perturbation",
                     perturbation_m, big);
        return SQ_EPARAM;
    }
    st->t = 0.0;
    st->z[0] = z0;
    st->z[1] = q_eq[1];
    st->z[2] = q_eq[2];
    st->z[3] = st->z[4] = st->z[5] = 0.0;
    st->lo = lo;
    st->hi = hi;
    return SQ_OK;
}

/* _build: the piece of run lo..hi at (mu, u) into P; non-zero when it is singular or defective. */
static int sq_tr_build(const sq_transient *tr, long idx, int lo, int hi, double mu, double u, sq_piece *P) {
    double s0 = tr->c0[hi] - tr->c0[lo], s1 = tr->c1[hi] - tr->c1[lo], s2 = tr->c2[hi] - tr->c2[lo];
    double muh = mu * tr->harm, K[9], A[9], f[3], qp[3], cond, F[36], big = 0.0;
    int r, c, k;
    K[0] = tr->kd + s0;
    K[1] = -s0;
    K[2] = -s1;
    K[3] = -s0;
    K[4] = tr->ks + s0;
    K[5] = tr->ksx + s1;
    K[6] = -(s1 + muh * s0);
    K[7] = tr->ksx + s1 + muh * s0;
    K[8] = tr->ksxx + s2 + muh * s1;
    f[0] = 0.0;
    f[1] = -tr->ks * u;
    f[2] = -tr->ksx * u;
    if (sq_tr_solve3(K, f, qp, &cond) || cond > 1e14) return 1;
    memset(F, 0, sizeof F);
    for (r = 0; r < 3; r++) {
        F[6 * r + 3 + r] = 1.0;
        for (c = 0; c < 3; c++) {
            A[3 * r + c] = K[3 * r + c] / tr->mass[r];
            F[6 * (3 + r) + c] = -A[3 * r + c];
        }
        F[6 * (3 + r) + 3 + r] = -tr->damping[r] / tr->mass[r];
    }
    if (tr->damping[0] != 0.0 || tr->damping[1] != 0.0 || tr->damping[2] != 0.0 || sq_tr_undamped_modes(A, P)) {
        if (sq_eig6(F, P->lam_re, P->lam_im, P->V_re, P->V_im)) return 1;
        if (sq_tr_cinv(N6, P->V_re, P->V_im, P->Vi_re, P->Vi_im)) return 1;
    }
    cond = sq_tr_norm1(P->V_re, P->V_im) * sq_tr_norm1(P->Vi_re, P->Vi_im);
    if (!(cond <= 1e12)) return 1;
    for (r = 0; r < 3; r++) {
        P->zp[r] = qp[r];
        P->zp[3 + r] = 0.0;
    }
    P->s0 = s0;
    P->s1 = s1;
    for (k = 0; k < 6; k++) {
        double a = hypot(P->lam_re[k], P->lam_im[k]);
        if (a > big) big = a;
    }
    P->h = SQ_TR_TWO_PI / fmax(big, 1e-300) / SQ_TR_GRID_PER_PERIOD;
    P->idx = idx;
    P->gen = tr->gen;
    return 0;
}

/* _candidates: the (at most two) columns that may change state next, the signs of their switching
 * functions and the runs after they do. */
static int sq_tr_candidates(int lo, int hi, int m, int col[2], double sign[2], int nlo[2], int nhi[2]) {
    int n = 0, i;
    if (hi > lo) { /* a column that may open */
        if (lo == 0 && hi == m) {
            col[n] = 0, sign[n] = 1.0, nlo[n] = 1, nhi[n] = m;
            n++;
            if (m > 1) {
                col[n] = m - 1, sign[n] = 1.0, nlo[n] = 0, nhi[n] = m - 1;
                n++;
            }
        } else if (lo == 0) {
            col[n] = hi - 1, sign[n] = 1.0, nlo[n] = 0, nhi[n] = hi - 1;
            n++;
        } else {
            col[n] = lo, sign[n] = 1.0, nlo[n] = lo + 1, nhi[n] = m;
            n++;
        }
    }
    if (hi - lo < m) { /* a column that may close */
        if (hi == lo) {
            col[n] = 0, sign[n] = -1.0, nlo[n] = 0, nhi[n] = 1;
            n++;
            if (m > 1) {
                col[n] = m - 1, sign[n] = -1.0, nlo[n] = m - 1, nhi[n] = m;
                n++;
            }
        } else if (lo == 0) {
            col[n] = hi, sign[n] = -1.0, nlo[n] = 0, nhi[n] = hi + 1;
            n++;
        } else {
            col[n] = lo - 1, sign[n] = -1.0, nlo[n] = lo - 1, nhi[n] = m;
            n++;
        }
    }
    for (i = 0; i < n; i++)
        if (nlo[i] == nhi[i]) nlo[i] = nhi[i] = 0;
    return n;
}

/* _value: Re(sum a_k exp(lam_k tau)) and its derivative. */
static void sq_tr_value(const double *ar, const double *ai, const double *lr, const double *li, double tau,
                        double *f, double *d) {
    double fs = 0.0, ds = 0.0;
    int k;
    for (k = 0; k < 6; k++) {
        double er, ei, tr_, ti;
        sq_tr_cexp(lr[k] * tau, li[k] * tau, &er, &ei);
        tr_ = ar[k] * er - ai[k] * ei;
        ti = ar[k] * ei + ai[k] * er;
        fs += tr_;
        ds += tr_ * lr[k] - ti * li[k];
    }
    *f = fs;
    *d = ds;
}

/* _root: a root of Re(sum a_k exp(lam_k tau)) + beta in [lo, hi] (the signs of flo, fhi differ). */
static double sq_tr_root(const double *ar, const double *ai, double beta, const double *lr, const double *li,
                         double lo, double flo, double hi, double fhi) {
    double t = (fhi != flo) ? lo - flo * (hi - lo) / (fhi - flo) : 0.5 * (lo + hi);
    int it;
    if (!(lo < t && t < hi)) t = 0.5 * (lo + hi);
    for (it = 0; it < 100; it++) {
        double f, d, tn;
        sq_tr_value(ar, ai, lr, li, t, &f, &d);
        f += beta;
        if (f == 0.0) return t;
        if ((f > 0.0) == (flo > 0.0)) {
            lo = t;
            flo = f;
        } else {
            hi = t;
        }
        tn = (d != 0.0) ? t - f / d : 0.5 * (lo + hi);
        if (!(lo < tn && tn < hi)) tn = 0.5 * (lo + hi);
        if (fabs(tn - t) <= 1e-15 * (fabs(t) + (hi - lo))) return tn;
        if (hi - lo <= 4e-16 * fmax(fabs(hi), 1e-300)) return hi;
        t = tn;
    }
    return t;
}

/* _first_root: the first time in (ta, tb] where a switching function (fa >= 0) reaches zero, or -1. */
static double sq_tr_first_root(const double *ar, const double *ai, double beta, const double *lr, const double *li,
                               double ta, double fa, double da, double tb, double fb, double db) {
    double alr[6], ali[6], tm, fm, dm, dummy;
    int k;
    for (k = 0; k < 6; k++) {
        alr[k] = ar[k] * lr[k] - ai[k] * li[k];
        ali[k] = ar[k] * li[k] + ai[k] * lr[k];
    }
    if (fb > 0.0) { /* both ends positive: a dip below zero needs a minimum inside */
        if (!(da < 0.0 && 0.0 < db)) return -1.0;
        tm = sq_tr_root(alr, ali, 0.0, lr, li, ta, da, tb, db);
        sq_tr_value(ar, ai, lr, li, tm, &fm, &dummy);
        fm += beta;
        if (fm > 0.0) return -1.0;
        tb = tm;
        fb = fm;
    }
    if (fb == 0.0) return tb;
    if (fa == 0.0) { /* it left zero upwards and came back below within the sub-interval */
        tm = ta;
        if (da > 0.0) {
            sq_tr_value(ar, ai, lr, li, tb, &dummy, &dm);
            tm = (dm < 0.0) ? sq_tr_root(alr, ali, 0.0, lr, li, ta, da, tb, dm) : 0.5 * (ta + tb);
        }
        sq_tr_value(ar, ai, lr, li, tm, &fm, &dummy);
        fm += beta;
        if (fm <= 0.0) return tm;
        ta = tm;
        fa = fm;
    }
    return sq_tr_root(ar, ai, beta, lr, li, ta, fa, tb, fb);
}

/* _state_at: z(tau) of a piece with modal coordinates c. */
static void sq_tr_state_at(const sq_piece *P, const double *cr, const double *ci, double tau, double out[6]) {
    double er[6], ei[6];
    int r, k;
    for (k = 0; k < 6; k++) {
        double xr, xi;
        sq_tr_cexp(P->lam_re[k] * tau, P->lam_im[k] * tau, &xr, &xi);
        er[k] = xr * cr[k] - xi * ci[k];
        ei[k] = xr * ci[k] + xi * cr[k];
    }
    for (r = 0; r < 6; r++) {
        double acc = 0.0;
        for (k = 0; k < 6; k++) acc += P->V_re[6 * r + k] * er[k] - P->V_im[6 * r + k] * ei[k];
        out[r] = P->zp[r] + acc;
    }
}

int sq_transient_hold(sq_transient *tr, sq_transient_state *st, double mu, double u, double t_end) {
    const int m = tr->m;
    int col[2], nlo[2], nhi[2], lo = st->lo, hi = st->hi, stalls = 0;
    double sign[2], t = st->t, z[6];
    double rr[2][6], ri[2][6], sr[2][6], si[2][6], beta[2], fa[2], da[2], fb[2], db[2];
    if (tr->gen == 0 || !(tr->mu == mu) || !(tr->u == u)) { /* a new hold: its own pieces */
        tr->gen++;
        tr->mu = mu;
        tr->u = u;
    }
    memcpy(z, st->z, sizeof z);
    for (;;) {
        long idx = (lo == 0) ? hi : (long)m + lo;
        sq_piece *P = &tr->cache[idx % SQ_TR_CACHE];
        double w[6], cr[6], ci[6], Er[6], Ei[6], Sr[6], Si[6], T, event_tau, h;
        int nc, i, k, r, event = -1, immediate = -1;
        if (P->gen != tr->gen || P->idx != idx) {
            if (sq_tr_build(tr, idx, lo, hi, mu, u, P)) {
                P->gen = 0;
                memcpy(st->z, z, sizeof z);
                st->lo = lo;
                st->hi = hi;
                st->t = t;
                return SQ_TR_SINGULAR;
            }
        }
        h = P->h;
        for (r = 0; r < 6; r++) w[r] = z[r] - P->zp[r];
        for (k = 0; k < 6; k++) {
            double ar = 0.0, ai = 0.0;
            for (r = 0; r < 6; r++) {
                ar += P->Vi_re[6 * k + r] * w[r];
                ai += P->Vi_im[6 * k + r] * w[r];
            }
            cr[k] = ar;
            ci[k] = ai;
        }
        nc = sq_tr_candidates(lo, hi, m, col, sign, nlo, nhi);
        for (i = 0; i < nc; i++) {
            int j = col[i];
            double sg = sign[i], fs = 0.0, ds = 0.0;
            for (k = 0; k < 6; k++) {
                double gr = sg * (P->V_re[k] - P->V_re[6 + k] - tr->x[j] * P->V_re[12 + k]);
                double gi = sg * (P->V_im[k] - P->V_im[6 + k] - tr->x[j] * P->V_im[12 + k]);
                rr[i][k] = gr * cr[k] - gi * ci[k];
                ri[i][k] = gr * ci[k] + gi * cr[k];
                sr[i][k] = rr[i][k] * P->lam_re[k] - ri[i][k] * P->lam_im[k];
                si[i][k] = rr[i][k] * P->lam_im[k] + ri[i][k] * P->lam_re[k];
                fs += rr[i][k];
                ds += sr[i][k];
            }
            beta[i] = sg * (P->zp[0] - P->zp[1] - tr->x[j] * P->zp[2]);
            fa[i] = fs + beta[i];
            da[i] = ds;
        }
        T = t_end - t;
        event_tau = T;
        for (i = 0; i < nc; i++) {
            if (fa[i] <= 0.0) {
                double dd = 0.0;
                for (k = 0; k < 6; k++) dd += sr[i][k] * P->lam_re[k] - si[i][k] * P->lam_im[k];
                if (da[i] > 0.0 || (da[i] == 0.0 && dd >= 0.0)) {
                    fa[i] = 0.0; /* it has just crossed and moves away: on its new side */
                } else {
                    immediate = i;
                    break;
                }
            }
        }
        if (immediate >= 0) {
            event = immediate;
            event_tau = 0.0;
            if (++stalls > SQ_TR_MAX_STALLS) {
                memcpy(st->z, z, sizeof z);
                st->lo = lo;
                st->hi = hi;
                st->t = t;
                return SQ_TR_STUCK;
            }
        } else if (T > 0.0) {
            double ta = 0.0;
            long n = 0;
            int found = 0;
            stalls = 0;
            for (k = 0; k < 6; k++) {
                Er[k] = 1.0;
                Ei[k] = 0.0;
                sq_tr_cexp(P->lam_re[k] * h, P->lam_im[k] * h, &Sr[k], &Si[k]);
            }
            while (ta < T && !found) {
                double tb = ta + h, best = HUGE_VAL;
                n++;
                if (tb >= T || n % 64 == 0) {
                    if (tb > T) tb = T;
                    for (k = 0; k < 6; k++) sq_tr_cexp(P->lam_re[k] * tb, P->lam_im[k] * tb, &Er[k], &Ei[k]);
                } else {
                    for (k = 0; k < 6; k++) {
                        double xr = Er[k] * Sr[k] - Ei[k] * Si[k];
                        Ei[k] = Er[k] * Si[k] + Ei[k] * Sr[k];
                        Er[k] = xr;
                    }
                }
                for (i = 0; i < nc; i++) {
                    double fs = 0.0, ds = 0.0;
                    for (k = 0; k < 6; k++) {
                        fs += rr[i][k] * Er[k] - ri[i][k] * Ei[k];
                        ds += sr[i][k] * Er[k] - si[i][k] * Ei[k];
                    }
                    fb[i] = fs + beta[i];
                    db[i] = ds;
                }
                for (i = 0; i < nc; i++) {
                    if (fb[i] <= 0.0 || (da[i] < 0.0 && 0.0 < db[i] && fa[i] > 0.0)) {
                        double root = sq_tr_first_root(rr[i], ri[i], beta[i], P->lam_re, P->lam_im, ta, fa[i], da[i],
                                                       tb, fb[i], db[i]);
                        if (root >= 0.0 && root < best) {
                            best = root;
                            event = i;
                        }
                    }
                }
                if (event >= 0) {
                    event_tau = best;
                    found = 1;
                }
                for (i = 0; i < nc; i++) {
                    fa[i] = fb[i];
                    da[i] = db[i];
                }
                ta = tb;
            }
        }
        if (event_tau > 0.0) {
            double zs[6];
            sq_tr_state_at(P, cr, ci, event_tau, zs);
            memcpy(z, zs, sizeof z);
        }
        t = t + event_tau;
        if (event < 0) {
            memcpy(st->z, z, sizeof z);
            st->lo = lo;
            st->hi = hi;
            st->t = t_end;
            return SQ_TR_DONE;
        }
        lo = nlo[event];
        hi = nhi[event];
    }
}

int sq_transient_advance(sq_transient *tr, sq_transient_state *st, double mu, double u, double dt, char *msg) {
    sq_transient_state next = *st;
    int status, r;
    if (!isfinite(dt) || dt < 0) {
        if (msg) snprintf(msg, SQ_MSG, "dt_s: time step must be finite and >= 0, got %g", dt);
        return SQ_EPARAM;
    }
    if (!isfinite(mu) || mu < 0 || mu > 2.0) { /* squeal_model._checks.real's words, MAX_MU = 2 */
        if (msg)
            snprintf(msg, SQ_MSG, "mu: friction coefficient must be %s>= 0 and <= 2, got %g",
                     isfinite(mu) ? "" : "finite and ", mu);
        return SQ_EPARAM;
    }
    if (!isfinite(u)) {
        if (msg) snprintf(msg, SQ_MSG, "support_displacement_m: support displacement must be finite, got %g", u);
        return SQ_EPARAM;
    }
    status = sq_transient_hold(tr, &next, mu, u, st->t + dt);
    if (status == SQ_TR_SINGULAR) {
        if (msg)
            snprintf(msg, SQ_MSG,
                     "the linear piece with spring columns %d..%d of %d in contact is singular or defective at mu = %g "
                     "(t = %g s): a transient needs both supports stiff where the pad may separate, and no two modes "
                     "exactly at their exceptional point (move mu or a damping ratio a little)",
                     next.lo, next.hi, tr->m, mu, next.t);
        return SQ_ESINGULAR;
    }
    if (status == SQ_TR_STUCK) {
        if (msg) snprintf(msg, SQ_MSG, "the transient is stuck at t = %g s: a column cannot settle", next.t);
        return SQ_ESINGULAR;
    }
    for (r = 0; r < 6; r++)
        if (!isfinite(next.z[r])) break;
    if (r < 6 || !isfinite(next.t)) {
        if (msg)
            snprintf(msg, SQ_MSG,
                     "the nonlinear transient is not finite after a step of %g s from t = %g s (mu = %g): the step was "
                     "discarded, the state is the one before it",
                     dt, st->t, mu);
        return SQ_EOVERFLOW;
    }
    *st = next;
    return SQ_OK;
}

void sq_transient_run_of(const sq_transient *tr, const double q[3], int *lo, int *hi) {
    int j;
    *lo = *hi = 0;
    for (j = 0; j < tr->m; j++)
        if (q[0] - q[1] - tr->x[j] * q[2] > 0) {
            if (*hi == 0) *lo = j;
            *hi = j + 1;
        }
}

void sq_transient_output(const sq_transient *tr, const sq_transient_state *st, const double q_eq[3], double dx,
                         sq_transient_outputs *out) {
    double s0 = tr->c0[st->hi] - tr->c0[st->lo], s1 = tr->c1[st->hi] - tr->c1[st->lo];
    const double *q = st->z;
    out->disc_displacement_m = q[0] - q_eq[0];
    out->pad_displacement_m = q[1] - q_eq[1];
    out->pad_rotation_rad = q[2] - q_eq[2];
    out->disc_velocity_m_per_s = q[3];
    out->normal_force_n = s0 * (q[0] - q[1]) - s1 * q[2];
    out->contact_columns = st->hi - st->lo;
    out->contact_length_m = (double)(st->hi - st->lo) * dx;
}
