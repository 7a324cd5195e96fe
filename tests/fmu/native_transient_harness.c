/* Test entry points of the native transient (fmu/native/transient.c) for tests/fmu/test_native_transient.py:
 * the C physics and the transient in one translation unit, compiled with -DSQUEAL_NATIVE_TEST_API. */
#include "squeal_fmu.c"
#include "transient.c"

/* Eigen-decomposition of a real 6 x 6 matrix (row-major): lam (re, im) and V (re, im, row-major). */
SQ_TEST_EXPORT int squeal_native_eig6(const double *A, double *lam_re, double *lam_im, double *V_re, double *V_im) {
    return sq_eig6(A, lam_re, lam_im, V_re, V_im);
}

/* A transient from the perturbed static equilibrium at mu_steps[0] (support displacement of the
 * parameters), advanced n steps of dt, step i with mu_steps[i] held. out[10 (n + 1)]: per point
 * t, z[6], lo, hi, the contact force. Returns an SQ_ code (msg[SQ_MSG]); *done = the steps made. */
SQ_TEST_EXPORT int squeal_native_transient(const double *param_values, const double *field, const double *mu_steps,
                                           double perturbation_m, double dt, int n, double *out, int *done,
                                           char *msg) {
    sq_params p;
    sq_model m;
    sq_analysis a;
    sq_transient tr;
    sq_transient_state st;
    int rc, i;
    memset(&m, 0, sizeof m);
    memset(&tr, 0, sizeof tr);
    *done = 0;
    sq_test_params(param_values, &p);
    rc = sq_check_params(&p, msg);
    if (rc == SQ_OK && field != NULL) rc = sq_check_field(field, p.nz, p.nx, msg);
    if (rc == SQ_OK) rc = sq_model_build(&m, &p, field, msg);
    if (rc == SQ_OK) rc = sq_analyse(&m, &p, mu_steps[0], 1e-6, &a, msg);
    if (rc == SQ_OK) rc = sq_transient_init(&tr, &m, &p, msg);
    if (rc == SQ_OK) rc = sq_transient_start(&tr, a.q, perturbation_m, &st, msg);
    for (i = 0; rc == SQ_OK && i <= n; i++) {
        double *o = out + 10 * i;
        int r;
        if (i > 0) {
            rc = sq_transient_advance(&tr, &st, mu_steps[i - 1], p.support_displacement_m, dt, msg);
            if (rc != SQ_OK) break;
            *done = i;
        }
        o[0] = st.t;
        for (r = 0; r < 6; r++) o[1 + r] = st.z[r];
        o[7] = st.lo;
        o[8] = st.hi;
        o[9] = (tr.c0[st.hi] - tr.c0[st.lo]) * (st.z[0] - st.z[1]) - (tr.c1[st.hi] - tr.c1[st.lo]) * st.z[2];
    }
    sq_transient_free(&tr);
    sq_model_free(&m);
    return rc;
}
