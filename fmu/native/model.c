/* squeal native FMU, the physics (spec sections 2-4, 10, 12): parameter checks, the model of one field,
 * the consistent static equilibrium, the complex modes and the transition matrix of the linearised
 * response. See model.h; no FMI, no I/O, no global state here.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model.h"

static void sq_set_msg(char *msg, const char *fmt, const char *a, double v) {
    if (msg != NULL) snprintf(msg, SQ_MSG, fmt, a, v);
}

/* Whether column j carries springs: not within a chamfer of its edge nor in the slot (ModelParams.spring_columns). */
int sq_has_spring(const sq_params *p, long long j) {
    double dx = p->pad_length_m / (double)p->nx, s = ((double)j + 0.5) * dx, length = p->pad_length_m;
    if (s < p->chamfer_leading_m) return 0;
    if (length - s < p->chamfer_trailing_m) return 0;
    if (fabs(s - length / 2 - p->slot_position_m) < p->slot_width_m / 2) return 0;
    return 1;
}

/* -- parameter checks (squeal_model.params.ModelParams.__post_init__, in declaration order) */
int sq_check_params(const sq_params *p, char *msg) {
    /* rule 0: positive, 1: non-negative, 2: finite, 3: spring count, 4: damping ratio in [0, 1),
     * 5: a length that must not be negative */
    struct {
        const char *name;
        double value;
        int rule;
    } v[] = {
        {"disc_mass_kg", p->disc_mass_kg, 0},
        {"disc_stiffness_n_per_m", p->disc_stiffness_n_per_m, 0},
        {"pad_mass_kg", p->pad_mass_kg, 0},
        {"pad_inertia_kg_m2", p->pad_inertia_kg_m2, 0},
        {"support_stiffness_1_n_per_m", p->support_stiffness_1_n_per_m, 1},
        {"support_stiffness_2_n_per_m", p->support_stiffness_2_n_per_m, 1},
        {"support_spacing_m", p->support_spacing_m, 0},
        {"support_displacement_m", p->support_displacement_m, 2},
        {"pad_length_m", p->pad_length_m, 0},
        {"pad_width_m", p->pad_width_m, 0},
        {"pad_thickness_m", p->pad_thickness_m, 0},
        {"young_modulus_pa", p->young_modulus_pa, 0},
        {"nx", (double)p->nx, 3},
        {"nz", (double)p->nz, 3},
        {"friction_arm_m", p->friction_arm_m, 1},
        {"pad_offset_m", p->pad_offset_m, 2},
        {"disc_damping_ratio", p->disc_damping_ratio, 4},
        {"pad_damping_ratio", p->pad_damping_ratio, 4},
        {"tilt_damping_ratio", p->tilt_damping_ratio, 4},
        {"chamfer_leading_m", p->chamfer_leading_m, 5},
        {"chamfer_trailing_m", p->chamfer_trailing_m, 5},
        {"slot_width_m", p->slot_width_m, 5},
        {"slot_position_m", p->slot_position_m, 2},
    };
    size_t i;
    /* the words of squeal_model._checks.real / whole, so every face says the same */
    for (i = 0; i < sizeof v / sizeof v[0]; i++) {
        const char *name = v[i].name, *label = v[i].rule == 5 ? "length " : "";
        double x = v[i].value;
        if (v[i].rule == 3) {
            if (x < 2 || x > 100000) {
                if (msg)
                    snprintf(msg, SQ_MSG, "%s: number of springs must be a whole number >= 2 and <= 100000, got %.0f",
                             name, x);
                return SQ_EPARAM;
            }
            continue;
        }
        if (!isfinite(x)) {
            const char *rule = v[i].rule == 0 ? " and positive" : (v[i].rule == 1 || v[i].rule == 5) ? " and >= 0" : "";
            if (msg) snprintf(msg, SQ_MSG, "%s: %smust be finite%s, got %g", name, label, rule, x);
            return SQ_EPARAM;
        }
        if (v[i].rule == 0 && x <= 0.0) {
            sq_set_msg(msg, "%s: must be positive, got %g", name, x);
            return SQ_EPARAM;
        }
        if ((v[i].rule == 1 || v[i].rule == 5) && x < 0.0) {
            if (msg) snprintf(msg, SQ_MSG, "%s: %smust be finite and >= 0, got %g", name, label, x);
            return SQ_EPARAM;
        }
        if (v[i].rule == 4 && !(x >= 0.0 && x < 1.0)) {
            sq_set_msg(msg, "%s: must be a damping ratio in [0, 1), got %g", name, x);
            return SQ_EPARAM;
        }
    }
    {
        long long j, kept = 0;
        for (j = 0; j < p->nx; j++) kept += sq_has_spring(p, j);
        if (kept == 0) {
            if (msg)
                snprintf(msg, SQ_MSG,
                         "%s: chamfers %g m + %g m and slot %g m at %g m remove every column of the %g m pad; at least "
                         "one column must keep its springs",
                         p->chamfer_leading_m > 0 ? "chamfer_leading_m" : "slot_width_m", p->chamfer_leading_m,
                         p->chamfer_trailing_m, p->slot_width_m, p->slot_position_m, p->pad_length_m);
            return SQ_EPARAM;
        }
    }
    if (p->support_stiffness_1_n_per_m + p->support_stiffness_2_n_per_m <= 0.0) {
        if (msg)
            snprintf(msg, SQ_MSG,
                     "support_stiffness_1_n_per_m: the two supports cannot both have zero stiffness (the pad would be "
                     "free)");
        return SQ_EPARAM;
    }
    return SQ_OK;
}

/* -- the model of one field ------------------------------------------------------------ */
void sq_model_free(sq_model *m) {
    free(m->k);
    free(m->kraw);
    free(m->x);
    free(m->emax);
    free(m->spring);
    m->k = m->kraw = m->x = m->emax = NULL;
    m->spring = NULL;
    m->nx = 0;
}

/* Support terms, load vector and masses for a support displacement u (spec sections 2, 3). */
void sq_model_loads(sq_model *m, const sq_params *p) {
    double half = p->support_spacing_m / 2;
    double x1 = half - p->pad_offset_m, x2 = half + p->pad_offset_m;
    double k1 = p->support_stiffness_1_n_per_m, k2 = p->support_stiffness_2_n_per_m;
    double u = p->support_displacement_m;
    m->ks = k1 + k2;
    m->ksx = k2 * x2 - k1 * x1;
    m->ksxx = k1 * (x1 * x1) + k2 * (x2 * x2);
    m->f[0] = 0.0;
    m->f[1] = -m->ks * u;
    m->f[2] = -m->ksx * u;
    m->mass[0] = p->disc_mass_kg;
    m->mass[1] = p->pad_mass_kg;
    m->mass[2] = p->pad_inertia_kg_m2;
    {
        /* spec section 10: c = 2 zeta sqrt(k m), k of the homogeneous pad over all columns (modes.damping_diagonal) */
        double dx = p->pad_length_m / (double)p->nx, base = p->pad_offset_m - p->pad_length_m / 2, sxx = 0.0;
        double k_h = p->young_modulus_pa * dx * p->pad_width_m / p->pad_thickness_m, stiffness[3], zeta[3];
        long long j;
        int i;
        for (j = 0; j < p->nx; j++) {
            double x = base + ((double)j + 0.5) * dx;
            sxx += x * x;
        }
        stiffness[0] = p->disc_stiffness_n_per_m;
        stiffness[1] = m->ks + k_h * (double)p->nx;
        stiffness[2] = m->ksxx + k_h * sxx;
        zeta[0] = p->disc_damping_ratio;
        zeta[1] = p->pad_damping_ratio;
        zeta[2] = p->tilt_damping_ratio;
        m->damped = 0;
        for (i = 0; i < 3; i++) {
            m->damping[i] = 2.0 * zeta[i] * sqrt(stiffness[i] * m->mass[i]);
            if (zeta[i] != 0.0) m->damped = 1;
        }
    }
}

/* Validate a (nz, nx) row-major field (squeal_model.fields.validate_field). */
int sq_check_field(const double *E, long long nz, long long nx, char *msg) {
    long long i, j;
    int positive = 0;
    for (i = 0; i < nz; i++)
        for (j = 0; j < nx; j++) {
            double e = E[i * nx + j];
            if (!isfinite(e)) { /* as numpy prints them: nan, inf, -inf */
                if (msg)
                    snprintf(msg, SQ_MSG, "field value at row %lld, column %lld is %s; moduli must be finite (Pa)", i,
                             j, isnan(e) ? "nan" : e > 0 ? "inf" : "-inf");
                return SQ_EFIELD;
            }
            if (e < 0) {
                if (msg)
                    snprintf(msg, SQ_MSG,
                             "field value at row %lld, column %lld is %g Pa; moduli must not be negative", i, j, e);
                return SQ_EFIELD;
            }
            if (e > 0) positive = 1;
        }
    if (!positive) {
        if (msg) snprintf(msg, SQ_MSG, "field is zero everywhere; at least one cell needs a positive modulus (Pa)");
        return SQ_EFIELD;
    }
    return SQ_OK;
}

/* Build the model: E is the (nz, nx) field, or NULL for the homogeneous pad E0. */
int sq_model_build(sq_model *m, const sq_params *p, const double *E, char *msg) {
    int nx = (int)p->nx, j;
    long long nz = p->nz, i;
    double dx = p->pad_length_m / (double)p->nx, dz = p->pad_width_m / (double)p->nz;
    double scale = dx * dz / p->pad_thickness_m;
    double base = p->pad_offset_m - p->pad_length_m / 2;
    sq_model_free(m);
    m->k = (double *)calloc((size_t)nx, sizeof(double));
    m->x = (double *)calloc((size_t)nx, sizeof(double));
    m->emax = (double *)calloc((size_t)nx, sizeof(double));
    m->kraw = (double *)calloc((size_t)nx, sizeof(double));
    m->spring = (unsigned char *)calloc((size_t)nx, 1);
    if (m->k == NULL || m->x == NULL || m->emax == NULL || m->kraw == NULL || m->spring == NULL) {
        sq_model_free(m);
        if (msg) snprintf(msg, SQ_MSG, "out of memory for %d columns", nx);
        return SQ_ENOMEM;
    }
    m->nx = nx;
    m->dx = dx;
    m->thickness = p->pad_thickness_m;
    for (j = 0; j < nx; j++) {
        double sum = 0.0, emax = 0.0;
        if (E == NULL) {
            for (i = 0; i < nz; i++) sum += p->young_modulus_pa;
            emax = p->young_modulus_pa;
        } else {
            for (i = 0; i < nz; i++) {
                double e = E[i * nx + j];
                sum += e;
                if (e > emax) emax = e;
            }
        }
        m->spring[j] = (unsigned char)sq_has_spring(p, j);
        m->kraw[j] = sum * scale;
        m->k[j] = m->spring[j] ? m->kraw[j] : 0.0; /* no springs, no pressure (spec section 12) */
        m->emax[j] = m->spring[j] ? emax : 0.0;
        m->x[j] = base + ((double)j + 0.5) * dx;
    }
    sq_model_loads(m, p);
    return SQ_OK;
}

/* -- 3 x 3 linear algebra -------------------------------------------------------------- */
void sq_assemble(const sq_model *m, const sq_params *p, double s0, double s1, double s2, double mu,
                 double K[9]) {
    double muh = mu * p->friction_arm_m;
    K[0] = p->disc_stiffness_n_per_m + s0;
    K[1] = -s0;
    K[2] = -s1;
    K[3] = -s0;
    K[4] = m->ks + s0;
    K[5] = m->ksx + s1;
    K[6] = -(s1 + muh * s0);
    K[7] = m->ksx + s1 + muh * s0;
    K[8] = m->ksxx + s2 + muh * s1;
}

/* Determinant relative to the product of the row norms (contact._det3). */
double sq_det3_relative(const double K[9]) {
    double det = K[0] * (K[4] * K[8] - K[5] * K[7]) - K[1] * (K[3] * K[8] - K[5] * K[6]) +
                 K[2] * (K[3] * K[7] - K[4] * K[6]);
    double norms = 1.0;
    int r;
    for (r = 0; r < 3; r++) norms *= sqrt(K[3 * r] * K[3 * r] + K[3 * r + 1] * K[3 * r + 1] + K[3 * r + 2] * K[3 * r + 2]);
    return det / (norms > 0 ? norms : 1.0);
}

int sq_singular(const double K[9]) { return !(fabs(sq_det3_relative(K)) > SQ_SINGULAR_RCOND); }

/* Solve K q = f by Gaussian elimination with partial pivoting; q is NaN when K is singular. */
int sq_solve3(const double K[9], const double f[3], double q[3]) {
    double a[3][4];
    int r, c, i;
    if (sq_singular(K)) {
        q[0] = q[1] = q[2] = NAN;
        return 1;
    }
    for (r = 0; r < 3; r++) {
        for (c = 0; c < 3; c++) a[r][c] = K[3 * r + c];
        a[r][3] = f[r];
    }
    for (c = 0; c < 3; c++) {
        int piv = c;
        for (r = c + 1; r < 3; r++)
            if (fabs(a[r][c]) > fabs(a[piv][c])) piv = r;
        if (piv != c)
            for (i = 0; i < 4; i++) {
                double t = a[c][i];
                a[c][i] = a[piv][i];
                a[piv][i] = t;
            }
        for (r = c + 1; r < 3; r++) {
            double l = a[r][c] / a[c][c];
            for (i = c; i < 4; i++) a[r][i] -= l * a[c][i];
        }
    }
    for (r = 2; r >= 0; r--) {
        double s = a[r][3];
        for (c = r + 1; c < 3; c++) s -= a[r][c] * q[c];
        q[r] = s / a[r][r];
    }
    return 0;
}

/* -- active set (contact.solve_equilibrium_batch for one sample) ----------------------- */
int sq_finite3(const double q[3]) { return isfinite(q[0]) && isfinite(q[1]) && isfinite(q[2]); }

/* Number of x_j < t (side="left") or <= t (side="right") in the sorted column centres. */
static int sq_searchsorted(const double *x, int n, double t, int right) {
    int lo = 0, hi = n;
    while (lo < hi) {
        int mid = lo + (hi - lo) / 2;
        if (right ? (x[mid] <= t) : (x[mid] < t))
            lo = mid + 1;
        else
            hi = mid;
    }
    return lo;
}

/* Columns where delta = y_d - y_p - x phi > 0, as a run [start, stop) (contact._active_runs). */
void sq_active_run(const sq_model *m, const double q[3], int *start, int *stop) {
    double a = q[0] - q[1], phi = q[2];
    *start = 0;
    *stop = m->nx;
    if (!sq_finite3(q)) {
        *stop = 0;
        return;
    }
    if (phi > 0)
        *stop = sq_searchsorted(m->x, m->nx, a / phi, 0);
    else if (phi < 0)
        *start = sq_searchsorted(m->x, m->nx, a / phi, 1);
    else if (!(a > 0))
        *stop = 0;
}

void sq_run_sums(const sq_model *m, int start, int stop, double s[3]) {
    int j;
    s[0] = s[1] = s[2] = 0.0;
    for (j = start; j < stop; j++) {
        double k = m->k[j], x = m->x[j];
        s[0] += k;
        s[1] += k * x;
        s[2] += k * (x * x);
    }
}

double sq_delta(const sq_model *m, const double q[3], int j) { return q[0] - q[1] - m->x[j] * q[2]; }

/* delta > 0 exactly on [start, stop), a non-empty run (contact._consistent). */
int sq_consistent(const sq_model *m, const double q[3], int start, int stop) {
    int nx = m->nx;
    if (!(stop > start) || !sq_finite3(q)) return 0;
    if (!(sq_delta(m, q, start) > 0) || !(sq_delta(m, q, stop - 1) > 0)) return 0;
    if (start != 0 && sq_delta(m, q, start - 1) > 0) return 0;
    if (stop != nx && sq_delta(m, q, stop) > 0) return 0;
    return 1;
}

static void sq_solve_run(const sq_model *m, const sq_params *p, double mu, int start, int stop, double q[3],
                         double K[9], double s[3]) {
    sq_run_sums(m, start, stop, s);
    sq_assemble(m, p, s[0], s[1], s[2], mu, K);
    sq_solve3(K, m->f, q);
}

/* Try every run (leading runs of 1..nx columns, then trailing runs of 1..nx-1), as the core. */
static int sq_enumerate_runs(const sq_model *m, const sq_params *p, double mu, int *start, int *stop) {
    int nx = m->nx, r, j;
    double *p0 = (double *)malloc(3 * ((size_t)nx + 1) * sizeof(double));
    double *p1, *p2;
    int found = 0;
    if (p0 == NULL) return -1;
    p1 = p0 + nx + 1;
    p2 = p1 + nx + 1;
    p0[0] = p1[0] = p2[0] = 0.0;
    for (j = 0; j < nx; j++) {
        double k = m->k[j], x = m->x[j];
        p0[j + 1] = p0[j] + k;
        p1[j + 1] = p1[j] + k * x;
        p2[j + 1] = p2[j] + k * x * x;
    }
    for (r = 0; r < 2 * nx - 1 && !found; r++) {
        int a = r < nx ? 0 : nx - (r - nx + 1);
        int b = r < nx ? r + 1 : nx;
        double K[9], q[3];
        int ok = 1;
        sq_assemble(m, p, p0[b] - p0[a], p1[b] - p1[a], p2[b] - p2[a], mu, K);
        if (sq_solve3(K, m->f, q)) continue;
        for (j = 0; j < nx && ok; j++) {
            int active = j >= a && j < b;
            ok = ((sq_delta(m, q, j) > 0) == active);
        }
        if (ok) {
            *start = a;
            *stop = b;
            found = 1;
        }
    }
    free(p0);
    return found;
}

/* Consistent static equilibrium at mu (spec section 3). */
int sq_equilibrium(const sq_model *m, const sq_params *p, double mu, sq_analysis *out, char *msg) {
    int nx = m->nx, start = 0, stop = nx, g0 = 0, g1 = nx, it, settled = 0;
    double q[3], K[9], s[3];
    /* Phase 1 of the core: iterate from the whole pad while the run changes and stays non-empty. */
    for (it = 0; it < SQ_MAX_ITERATIONS; it++) {
        int n0, n1;
        sq_solve_run(m, p, mu, g0, g1, q, K, s);
        sq_active_run(m, q, &n0, &n1);
        if (n1 <= n0 || (n0 == g0 && n1 == g1)) break;
        g0 = n0;
        g1 = n1;
    }
    if (g1 > g0) {
        start = g0;
        stop = g1;
    }
    /* Phase 2: iterate from there until the run no longer moves. */
    for (it = 0; it < SQ_MAX_ITERATIONS; it++) {
        int n0, n1;
        sq_solve_run(m, p, mu, start, stop, q, K, s);
        sq_active_run(m, q, &n0, &n1);
        settled = (n0 == start && n1 == stop);
        start = n0;
        stop = n1;
        if (settled) break;
    }
    if (!settled || !sq_consistent(m, q, start, stop)) {
        int found = sq_enumerate_runs(m, p, mu, &start, &stop);
        if (found < 0) {
            if (msg) snprintf(msg, SQ_MSG, "out of memory");
            return SQ_ENOMEM;
        }
        if (!found) {
            double Kall[9], sall[3];
            sq_run_sums(m, 0, nx, sall);
            sq_assemble(m, p, sall[0], sall[1], sall[2], mu, Kall);
            if (sq_singular(Kall)) {
                if (msg)
                    snprintf(msg, SQ_MSG,
                             "the static stiffness matrix is singular at mu = %g; check the support stiffnesses "
                             "and the disc stiffness",
                             mu);
                return SQ_ESINGULAR;
            }
            if (msg)
                snprintf(msg, SQ_MSG,
                         "no consistent contact at mu = %g (support displacement %g m): the pad lifts off the disc "
                         "completely; push the supports towards the disc (support_displacement_m > 0) or lower the "
                         "friction coefficient",
                         mu, p->support_displacement_m);
            return SQ_ENOCONTACT;
        }
        sq_solve_run(m, p, mu, start, stop, q, K, s);
    }
    if (sq_singular(K)) {
        if (msg)
            snprintf(msg, SQ_MSG,
                     "the static stiffness matrix is singular at mu = %g; check the support stiffnesses and the disc "
                     "stiffness",
                     mu);
        return SQ_ESINGULAR;
    }
    memcpy(out->q, q, sizeof q);
    memcpy(out->K, K, sizeof K);
    out->start = start;
    out->stop = stop;
    out->normal_force_n = s[0] * (q[0] - q[1]) - s[1] * q[2];
    {
        /* contact length counts only the columns in contact that carry springs (spec section 12) */
        int j, count = 0;
        for (j = start; j < stop; j++) count += m->spring[j];
        out->contact_length_m = (double)count * m->dx;
    }
    {
        /* max over the cells of E_ij delta_j / t; rounding is monotone, so the column maximum of E decides */
        double pmax = 0.0;
        int j;
        for (j = start; j < stop; j++) {
            double pj = m->emax[j] * sq_delta(m, q, j) / m->thickness;
            if (pj > pmax) pmax = pj;
        }
        out->max_pressure_pa = pmax;
    }
    return SQ_OK;
}

/* -- complex eigenvalues of a real 3 x 3 matrix ---------------------------------------- */

sq_complex sq_c(double re, double im) {
    sq_complex z;
    z.re = re;
    z.im = im;
    return z;
}
sq_complex sq_cmul(sq_complex a, sq_complex b) {
    return sq_c(a.re * b.re - a.im * b.im, a.re * b.im + a.im * b.re);
}
sq_complex sq_cdiv(sq_complex a, sq_complex b) {
    /* Smith's algorithm */
    if (fabs(b.re) >= fabs(b.im)) {
        double r = b.im / b.re, d = b.re + b.im * r;
        return sq_c((a.re + a.im * r) / d, (a.im - a.re * r) / d);
    } else {
        double r = b.re / b.im, d = b.re * r + b.im;
        return sq_c((a.re * r + a.im) / d, (a.im * r - a.re) / d);
    }
}
double sq_cabs(sq_complex z) { return hypot(z.re, z.im); }

/* Principal square root (Re >= 0), as C99 csqrt. */
sq_complex sq_csqrt(sq_complex z) {
    double t;
    if (z.re == 0.0 && z.im == 0.0) return sq_c(0.0, z.im);
    t = sqrt((fabs(z.re) + hypot(z.re, z.im)) / 2);
    if (z.re >= 0.0) return sq_c(t, z.im / (2 * t));
    return sq_c(fabs(z.im) / (2 * t), copysign(t, z.im));
}

/* Newton's method on p(z) = z^3 + a z^2 + b z + c from z; keeps the best iterate. */
static sq_complex sq_newton_cubic(double a, double b, double c, sq_complex z) {
    sq_complex best = z;
    double best_res = HUGE_VAL;
    int it;
    for (it = 0; it < 12; it++) {
        sq_complex pz = sq_c(z.re + a, z.im), dp = sq_c(3 * z.re + 2 * a, 3 * z.im), step;
        double res;
        pz = sq_cmul(pz, z);
        pz.re += b;
        pz = sq_cmul(pz, z);
        pz.re += c;
        dp = sq_cmul(dp, z);
        dp.re += b;
        res = sq_cabs(pz);
        if (res < best_res) {
            best_res = res;
            best = z;
        }
        if (res == 0.0 || sq_cabs(dp) == 0.0) break;
        step = sq_cdiv(pz, dp);
        if (!(sq_cabs(step) > 1e-17 * sq_cabs(z))) {
            z = sq_c(z.re - step.re, z.im - step.im);
            break;
        }
        z = sq_c(z.re - step.re, z.im - step.im);
    }
    {
        /* the last update may be better than the best residual seen */
        sq_complex pz = sq_c(z.re + a, z.im);
        pz = sq_cmul(pz, z);
        pz.re += b;
        pz = sq_cmul(pz, z);
        pz.re += c;
        if (sq_cabs(pz) <= best_res) best = z;
    }
    return best;
}

/* Eigenvalues of the real 3 x 3 matrix A (row-major): roots of its characteristic polynomial,
 * found in closed form (Cardano / trigonometric) and polished by Newton's method on the
 * polynomial; a complex pair is returned exactly conjugate. */
void sq_eig3(const double A[9], sq_complex lam[3]) {
    double c2 = A[0] + A[4] + A[8];
    double c1 = (A[0] * A[4] - A[1] * A[3]) + (A[0] * A[8] - A[2] * A[6]) + (A[4] * A[8] - A[5] * A[7]);
    double c0 = A[0] * (A[4] * A[8] - A[5] * A[7]) - A[1] * (A[3] * A[8] - A[5] * A[6]) +
                A[2] * (A[3] * A[7] - A[4] * A[6]);
    /* p(z) = z^3 + a z^2 + b z + c */
    double a = -c2, b = c1, c = -c0;
    double shift = a / 3, P = b - a * a / 3, Q = 2 * a * a * a / 27 - a * b / 3 + c;
    double D = (Q / 2) * (Q / 2) + (P / 3) * (P / 3) * (P / 3);
    int k;
    if (D > 0) {
        double sd = sqrt(D);
        double u = cbrt(-Q / 2 + sd), v = cbrt(-Q / 2 - sd);
        sq_complex r = sq_newton_cubic(a, b, c, sq_c(u + v - shift, 0.0));
        double rr = r.re, qb = a + rr, qc = b + rr * qb; /* z^2 + qb z + qc */
        double disc = qb * qb - 4 * qc;
        lam[0] = sq_c(rr, 0.0);
        if (disc < 0) {
            sq_complex z = sq_newton_cubic(a, b, c, sq_c(-qb / 2, sqrt(-disc) / 2));
            if (z.im == 0.0) {
                lam[1] = z;
                lam[2] = sq_newton_cubic(a, b, c, sq_c(-qb / 2, -sqrt(-disc) / 2));
            } else {
                lam[1] = sq_c(z.re, fabs(z.im));
                lam[2] = sq_c(z.re, -fabs(z.im));
            }
        } else {
            double sq = sqrt(disc), t = -(qb + copysign(sq, qb)) / 2;
            double z1 = t, z2 = t != 0.0 ? qc / t : 0.0;
            lam[1] = sq_newton_cubic(a, b, c, sq_c(z1, 0.0));
            lam[2] = sq_newton_cubic(a, b, c, sq_c(z2, 0.0));
        }
    } else {
        double m = P < 0 ? 2 * sqrt(-P / 3) : 0.0;
        double arg = (P < 0) ? (3 * Q / (P * m)) : 0.0; /* cos(3 theta) */
        double theta;
        if (arg > 1) arg = 1;
        if (arg < -1) arg = -1;
        theta = acos(arg) / 3;
        for (k = 0; k < 3; k++)
            lam[k] = sq_newton_cubic(a, b, c, sq_c(m * cos(theta - 2 * SQ_PI * k / 3) - shift, 0.0));
    }
}

/* A null vector of the singular complex 3 x 3 matrix r: the largest cross product of two rows. */
void sq_nullvec3(sq_complex r[3][3], sq_complex v[3]) {
    sq_complex best[3];
    double best_norm = -1.0;
    int i, pair;
    for (pair = 0; pair < 3; pair++) {
        int p = pair == 2 ? 1 : 0, q = pair == 0 ? 1 : 2;
        sq_complex w[3];
        double norm;
        for (i = 0; i < 3; i++) {
            int i1 = (i + 1) % 3, i2 = (i + 2) % 3;
            sq_complex t1 = sq_cmul(r[p][i1], r[q][i2]), t2 = sq_cmul(r[p][i2], r[q][i1]);
            w[i] = sq_c(t1.re - t2.re, t1.im - t2.im);
        }
        norm = sq_cabs(w[0]) + sq_cabs(w[1]) + sq_cabs(w[2]);
        if (norm > best_norm) {
            best_norm = norm;
            memcpy(best, w, sizeof w);
        }
    }
    memcpy(v, best, sizeof best);
}

/* Right eigenvector of A for lambda. */
void sq_eigvec3(const double A[9], sq_complex lam, sq_complex v[3]) {
    sq_complex r[3][3];
    int i, j;
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) r[i][j] = sq_c(A[3 * i + j] - (i == j ? lam.re : 0.0), i == j ? -lam.im : 0.0);
    sq_nullvec3(r, v);
}

/* P(s) = s^2 M + s C + K (spec section 10). */
void sq_pencil(const sq_model *m, const double K[9], sq_complex s, sq_complex P[3][3]) {
    sq_complex s2 = sq_cmul(s, s);
    int i, j;
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) P[i][j] = sq_c(K[3 * i + j], 0.0);
    for (i = 0; i < 3; i++) {
        P[i][i].re += s2.re * m->mass[i] + s.re * m->damping[i];
        P[i][i].im += s2.im * m->mass[i] + s.im * m->damping[i];
    }
}

sq_complex sq_csub(sq_complex a, sq_complex b) { return sq_c(a.re - b.re, a.im - b.im); }

/* det P(s) and its derivative (Jacobi: sum of the diagonal cofactors times 2 s M_ii + C_ii). */
static void sq_pencil_det(const sq_model *m, const double K[9], sq_complex s, sq_complex *f, sq_complex *df) {
    sq_complex P[3][3], cof[3], d = sq_c(0.0, 0.0);
    int i;
    sq_pencil(m, K, s, P);
    for (i = 0; i < 3; i++) {
        int j = (i + 1) % 3, k = (i + 2) % 3;
        cof[i] = sq_csub(sq_cmul(P[j][j], P[k][k]), sq_cmul(P[j][k], P[k][j]));
    }
    *f = sq_c(0.0, 0.0);
    {
        sq_complex t0 = sq_cmul(P[0][0], cof[0]);
        sq_complex t1 = sq_cmul(P[0][1], sq_csub(sq_cmul(P[1][0], P[2][2]), sq_cmul(P[1][2], P[2][0])));
        sq_complex t2 = sq_cmul(P[0][2], sq_csub(sq_cmul(P[1][0], P[2][1]), sq_cmul(P[1][1], P[2][0])));
        *f = sq_c(t0.re - t1.re + t2.re, t0.im - t1.im + t2.im);
    }
    for (i = 0; i < 3; i++) {
        sq_complex w = sq_c(2 * s.re * m->mass[i] + m->damping[i], 2 * s.im * m->mass[i]);
        sq_complex t = sq_cmul(cof[i], w);
        d.re += t.re;
        d.im += t.im;
    }
    *df = d;
}

/* The six roots of det(s^2 M + s C + K) = 0 by the Aberth-Ehrlich iteration, started from the
 * undamped roots (distinct perturbations), then the upper root of each conjugate pair: the
 * three with the largest Im s (ties: largest Re s), as modes._damped_roots keeps them. */
static void sq_damped_roots(const sq_model *m, const double K[9], sq_complex keep[3]) {
    double A[9];
    sq_complex lam[3], z[6];
    int i, j, k, it, used[6] = {0, 0, 0, 0, 0, 0};
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) A[3 * i + j] = K[3 * i + j] / m->mass[i];
    sq_eig3(A, lam);
    for (k = 0; k < 3; k++) {
        sq_complex root = sq_csqrt(lam[k]);
        double mag = sq_cabs(root) > 0 ? sq_cabs(root) : 1.0;
        double decay = -(m->damping[0] / m->mass[0] + m->damping[1] / m->mass[1] + m->damping[2] / m->mass[2]) / 6;
        sq_complex up = sq_c(-root.im, root.re);
        z[2 * k] = sq_c(up.re + decay + 1e-3 * mag * cos(1.0 + k), up.im + 1e-3 * mag * sin(1.0 + k));
        z[2 * k + 1] = sq_c(-up.re + decay + 1e-3 * mag * cos(2.0 + 2 * k), -up.im + 1e-3 * mag * sin(2.0 + 2 * k));
    }
    for (it = 0; it < 500; it++) {
        double worst = 0.0;
        for (k = 0; k < 6; k++) {
            sq_complex f, df, ratio, sum = sq_c(0.0, 0.0), w, denom;
            sq_pencil_det(m, K, z[k], &f, &df);
            if (f.re == 0.0 && f.im == 0.0) continue;
            ratio = sq_cdiv(f, df);
            for (j = 0; j < 6; j++)
                if (j != k) {
                    sq_complex inv = sq_cdiv(sq_c(1.0, 0.0), sq_csub(z[k], z[j]));
                    sum.re += inv.re;
                    sum.im += inv.im;
                }
            denom = sq_csub(sq_c(1.0, 0.0), sq_cmul(ratio, sum));
            w = sq_cdiv(ratio, denom);
            z[k] = sq_csub(z[k], w);
            if (sq_cabs(w) > worst * sq_cabs(z[k])) worst = sq_cabs(w) / sq_cabs(z[k]);
        }
        if (worst < 1e-17) break;
    }
    /* round-off imaginary parts of real roots */
    for (k = 0; k < 6; k++)
        if (fabs(z[k].im) <= 1e-12 * sq_cabs(z[k])) z[k].im = 0.0;
    for (i = 0; i < 3; i++) {
        int best = -1;
        for (k = 0; k < 6; k++) {
            if (used[k]) continue;
            if (best < 0 || z[k].im > z[best].im || (z[k].im == z[best].im && z[k].re > z[best].re)) best = k;
        }
        used[best] = 1;
        keep[i] = z[best];
    }
}

/* Complex modes of (s^2 M + s C + K) v = 0 (spec sections 4, 10; modes.complex_modes_batch). */
void sq_modes(const sq_model *m, const double K[9], double tolerance, sq_analysis *out) {
    double A[9], omega[3], a[3];
    sq_complex lam[3], v[3][3];
    int i, j, order[3] = {0, 1, 2};
    if (m->damped) {
        sq_complex s[3], P[3][3];
        sq_damped_roots(m, K, s);
        for (i = 0; i < 3; i++) {
            omega[i] = s[i].im;
            a[i] = s[i].re;
            sq_pencil(m, K, s[i], P);
            sq_nullvec3(P, v[i]);
        }
    } else {
        for (i = 0; i < 3; i++)
            for (j = 0; j < 3; j++) A[3 * i + j] = K[3 * i + j] / m->mass[i];
        sq_eig3(A, lam);
        for (i = 0; i < 3; i++) {
            sq_complex root = sq_csqrt(lam[i]);
            omega[i] = root.re;
            a[i] = -root.im;
            if (omega[i] == 0.0) a[i] = fabs(a[i]);
            sq_eigvec3(A, lam[i], v[i]);
        }
    }
    /* sort by frequency, then growth rate (stable, as numpy.lexsort) */
    for (i = 1; i < 3; i++)
        for (j = i; j > 0; j--) {
            int x = order[j - 1], y = order[j];
            if (omega[y] < omega[x] || (omega[y] == omega[x] && a[y] < a[x])) {
                order[j - 1] = y;
                order[j] = x;
            } else
                break;
        }
    for (i = 0; i < 3; i++) {
        int o = order[i];
        double modulus = hypot(a[o], omega[o]), energy[3], total = 0.0;
        out->frequency_hz[i] = omega[o] / (2 * SQ_PI);
        out->growth_rate_per_s[i] = a[o];
        out->damping_ratio[i] = modulus > 0 ? -a[o] / modulus : 0.0;
        out->unstable[i] = a[o] > tolerance * modulus;
        for (j = 0; j < 3; j++) {
            double r = sq_cabs(v[o][j]);
            energy[j] = m->mass[j] * (r * r);
            total += energy[j];
        }
        for (j = 0; j < 3; j++) out->participation[3 * i + j] = energy[j] / total;
    }
}

/* Equilibrium and modes at mu (squeal_model.analyse for one configuration). */
int sq_analyse(const sq_model *m, const sq_params *p, double mu, double tolerance, sq_analysis *out,
               char *msg) {
    int rc;
    if (!isfinite(mu) || mu < 0) {
        if (msg) snprintf(msg, SQ_MSG, "mu: friction coefficient must be finite and >= 0, got %g", mu);
        return SQ_EPARAM;
    }
    rc = sq_equilibrium(m, p, mu, out, msg);
    if (rc != SQ_OK) return rc;
    sq_modes(m, out->K, tolerance, out);
    return SQ_OK;
}

/* -- matrix exponential (scaling and squaring, Pade 13; Higham 2005) ------------------- */
#define SQ_N6 6
void sq_mat6_mul(const double *X, const double *Y, double *Z) {
    double T[36];
    int i, j, k;
    for (i = 0; i < 6; i++)
        for (j = 0; j < 6; j++) {
            double s = 0.0;
            for (k = 0; k < 6; k++) s += X[6 * i + k] * Y[6 * k + j];
            T[6 * i + j] = s;
        }
    memcpy(Z, T, sizeof T);
}

/* Solve P X = Q for X (6 x 6, partial pivoting); returns non-zero if P is singular. */
int sq_mat6_solve(const double *P, const double *Q, double *X) {
    double a[6][12];
    int r, c, i;
    for (r = 0; r < 6; r++)
        for (c = 0; c < 6; c++) {
            a[r][c] = P[6 * r + c];
            a[r][6 + c] = Q[6 * r + c];
        }
    for (c = 0; c < 6; c++) {
        int piv = c;
        for (r = c + 1; r < 6; r++)
            if (fabs(a[r][c]) > fabs(a[piv][c])) piv = r;
        if (a[piv][c] == 0.0) return 1;
        if (piv != c)
            for (i = 0; i < 12; i++) {
                double t = a[c][i];
                a[c][i] = a[piv][i];
                a[piv][i] = t;
            }
        for (r = c + 1; r < 6; r++) {
            double l = a[r][c] / a[c][c];
            for (i = c; i < 12; i++) a[r][i] -= l * a[c][i];
        }
    }
    for (c = 0; c < 6; c++)
        for (r = 5; r >= 0; r--) {
            double s = a[r][6 + c];
            for (i = r + 1; i < 6; i++) s -= a[r][i] * X[6 * i + c];
            X[6 * r + c] = s / a[r][r];
        }
    return 0;
}

/* exp(A) of a 6 x 6 matrix into E. Returns non-zero when A or the result is not finite. */
int sq_expm6(const double *A, double *E) {
    static const double b[14] = {64764752532480000.0, 32382376266240000.0, 7771770303897600.0,
                                 1187353796428800.0,  129060195264000.0,   10559470521600.0,
                                 670442572800.0,      33522128640.0,       1323241920.0,
                                 40840800.0,          960960.0,            16380.0,
                                 182.0,               1.0};
    const double theta13 = 5.371920351148152;
    double As[36], A2[36], A4[36], A6[36], U[36], V[36], T[36], P[36], Q[36], norm = 0.0;
    int i, j, s = 0;
    for (i = 0; i < 6; i++) {
        double row = 0.0;
        for (j = 0; j < 6; j++) row += fabs(A[6 * i + j]);
        if (row > norm) norm = row;
    }
    if (!isfinite(norm)) return 1;
    if (norm > theta13) s = (int)ceil(log2(norm / theta13));
    if (s < 0) s = 0;
    for (i = 0; i < 36; i++) As[i] = ldexp(A[i], -s);
    sq_mat6_mul(As, As, A2);
    sq_mat6_mul(A2, A2, A4);
    sq_mat6_mul(A4, A2, A6);
    /* U = A [A6 (b13 A6 + b11 A4 + b9 A2) + b7 A6 + b5 A4 + b3 A2 + b1 I] */
    for (i = 0; i < 36; i++) T[i] = b[13] * A6[i] + b[11] * A4[i] + b[9] * A2[i];
    sq_mat6_mul(A6, T, T);
    for (i = 0; i < 36; i++) T[i] += b[7] * A6[i] + b[5] * A4[i] + b[3] * A2[i] + (i % 7 == 0 ? b[1] : 0.0);
    sq_mat6_mul(As, T, U);
    /* V = A6 (b12 A6 + b10 A4 + b8 A2) + b6 A6 + b4 A4 + b2 A2 + b0 I */
    for (i = 0; i < 36; i++) T[i] = b[12] * A6[i] + b[10] * A4[i] + b[8] * A2[i];
    sq_mat6_mul(A6, T, V);
    for (i = 0; i < 36; i++) V[i] += b[6] * A6[i] + b[4] * A4[i] + b[2] * A2[i] + (i % 7 == 0 ? b[0] : 0.0);
    for (i = 0; i < 36; i++) {
        P[i] = V[i] + U[i];
        Q[i] = V[i] - U[i];
    }
    if (sq_mat6_solve(Q, P, E)) return 1;
    for (i = 0; i < s; i++) sq_mat6_mul(E, E, E);
    for (i = 0; i < 36; i++)
        if (!isfinite(E[i])) return 1;
    return 0;
}

/* Transition matrix exp(A dt) of x' = A x, x = (q, q'), A = [[0, I], [-M^-1 K, 0]] (spec section 4).
 * With damping A = [[0, I], [-M^-1 K, -M^-1 C]] (spec section 10). The velocity rows are scaled by a
 * power of two w ~ sqrt(|M^-1 K|) before the exponential and back after it (an exact similarity), so that both blocks of A dt have comparable size. */
int sq_transition(const sq_model *m, const double K[9], double dt, double Phi[36]) {
    double A[36], B[36], knorm = 0.0, w;
    int i, j, e;
    memset(A, 0, sizeof A);
    for (i = 0; i < 3; i++) {
        A[6 * i + 3 + i] = 1.0;
        for (j = 0; j < 3; j++) {
            A[6 * (3 + i) + j] = -K[3 * i + j] / m->mass[i];
            if (fabs(A[6 * (3 + i) + j]) > knorm) knorm = fabs(A[6 * (3 + i) + j]);
        }
    }
    for (i = 0; i < 3; i++) A[6 * (3 + i) + 3 + i] = -(m->damping[i] / m->mass[i]);
    w = knorm > 0 ? sqrt(knorm) : 1.0;
    (void)frexp(w, &e);
    /* D = diag(1, 1, 1, 2^e, 2^e, 2^e): B = D^-1 A D dt */
    for (i = 0; i < 6; i++)
        for (j = 0; j < 6; j++) {
            int sc = (j >= 3 ? e : 0) - (i >= 3 ? e : 0);
            B[6 * i + j] = ldexp(A[6 * i + j], sc) * dt;
        }
    if (sq_expm6(B, Phi)) return 1;
    for (i = 0; i < 6; i++)
        for (j = 0; j < 6; j++) {
            int sc = (i >= 3 ? e : 0) - (j >= 3 ? e : 0);
            Phi[6 * i + j] = ldexp(Phi[6 * i + j], sc);
        }
    return 0;
}
