/* squeal native FMU, the test entry points (only with -DSQUEAL_NATIVE_TEST_API): the physics, the field
 * reader and the transient without FMI, for the agreement tests of tests/fmu/test_native_agreement.py,
 * test_native_reader.py and test_native_transient.py (fmu.native.build.compile_test_library). Without the macro this file compiles to nothing. */
#include <stdlib.h>
#include <string.h>

#include "field.h"
#include "model.h"
#include "squeal_fmu_vars.h"
#include "transient.h"

#ifdef SQUEAL_NATIVE_TEST_API

static void sq_test_params(const double *v, sq_params *p) {
    p->disc_mass_kg = v[SQ_M_disc_mass_kg];
    p->disc_stiffness_n_per_m = v[SQ_M_disc_stiffness_n_per_m];
    p->pad_mass_kg = v[SQ_M_pad_mass_kg];
    p->pad_inertia_kg_m2 = v[SQ_M_pad_inertia_kg_m2];
    p->support_stiffness_1_n_per_m = v[SQ_M_support_stiffness_1_n_per_m];
    p->support_stiffness_2_n_per_m = v[SQ_M_support_stiffness_2_n_per_m];
    p->support_spacing_m = v[SQ_M_support_spacing_m];
    p->support_displacement_m = v[SQ_M_support_displacement_m];
    p->pad_length_m = v[SQ_M_pad_length_m];
    p->pad_width_m = v[SQ_M_pad_width_m];
    p->pad_thickness_m = v[SQ_M_pad_thickness_m];
    p->young_modulus_pa = v[SQ_M_young_modulus_pa];
    p->nx = (long long)v[SQ_M_nx];
    p->nz = (long long)v[SQ_M_nz];
    p->friction_arm_m = v[SQ_M_friction_arm_m];
    p->pad_offset_m = v[SQ_M_pad_offset_m];
    p->disc_damping_ratio = v[SQ_M_disc_damping_ratio];
    p->pad_damping_ratio = v[SQ_M_pad_damping_ratio];
    p->tilt_damping_ratio = v[SQ_M_tilt_damping_ratio];
    p->chamfer_leading_m = v[SQ_M_chamfer_leading_m];
    p->chamfer_trailing_m = v[SQ_M_chamfer_trailing_m];
    p->slot_width_m = v[SQ_M_slot_width_m];
    p->slot_position_m = v[SQ_M_slot_position_m];
}

/* out: q[3], start, stop, N, contact length, max pressure, f[3], a[3], zeta[3], unstable[3],
 * participation[9] ([mode][dof]), K[9] -> 40 values. Returns an SQ_ error code, msg[SQ_MSG]. */
SQ_TEST_EXPORT int squeal_native_analyse(const double *param_values, const double *field, double mu,
                                         double tolerance, double *out, char *msg) {
    sq_params p;
    sq_model m;
    sq_analysis a;
    int rc, k;
    memset(&m, 0, sizeof m);
    sq_test_params(param_values, &p);
    rc = sq_check_params(&p, msg);
    if (rc == SQ_OK && field != NULL) rc = sq_check_field(field, p.nz, p.nx, msg);
    if (rc == SQ_OK) rc = sq_model_build(&m, &p, field, msg);
    if (rc == SQ_OK) rc = sq_analyse(&m, &p, mu, tolerance, &a, msg);
    if (rc == SQ_OK) {
        double *o = out;
        for (k = 0; k < 3; k++) *o++ = a.q[k];
        *o++ = a.start;
        *o++ = a.stop;
        *o++ = a.normal_force_n;
        *o++ = a.contact_length_m;
        *o++ = a.max_pressure_pa;
        for (k = 0; k < 3; k++) *o++ = a.frequency_hz[k];
        for (k = 0; k < 3; k++) *o++ = a.growth_rate_per_s[k];
        for (k = 0; k < 3; k++) *o++ = a.damping_ratio[k];
        for (k = 0; k < 3; k++) *o++ = a.unstable[k];
        for (k = 0; k < 9; k++) *o++ = a.participation[k];
        for (k = 0; k < 9; k++) *o++ = a.K[k];
    }
    sq_model_free(&m);
    return rc;
}

/* exp(A dt) of the linearised system with stiffness K (row-major 3 x 3), masses and damping (3 each). */
SQ_TEST_EXPORT int squeal_native_transition(const double *K, const double *mass, const double *damping, double dt,
                                            double *phi) {
    sq_model m;
    memset(&m, 0, sizeof m);
    memcpy(m.mass, mass, sizeof m.mass);
    memcpy(m.damping, damping, sizeof m.damping);
    return sq_transition(&m, K, dt, phi);
}

/* The field reader on the bytes of a file (parse_field of the core, named "field"): the SQ_ code, the
 * nz * nx values (row-major) into out when it succeeds, the message into msg[SQ_MSG] when not. */
SQ_TEST_EXPORT int squeal_native_parse_field(const unsigned char *data, size_t size, const double *param_values,
                                             double *out, char *msg) {
    sq_params p;
    double *E = NULL;
    int rc;
    sq_test_params(param_values, &p);
    rc = sq_parse_field(data, size, &p, &E, "field", msg);
    if (rc == SQ_OK) {
        memcpy(out, E, (size_t)(p.nz * p.nx) * sizeof(double));
        free(E);
    }
    return rc;
}

/* diag(C) of the damping ratios (spec section 10) into damping[3]. */
SQ_TEST_EXPORT int squeal_native_damping(const double *param_values, double *damping) {
    sq_params p;
    sq_model m;
    memset(&m, 0, sizeof m);
    sq_test_params(param_values, &p);
    sq_model_loads(&m, &p);
    memcpy(damping, m.damping, sizeof m.damping);
    return 0;
}

/* Eigen-decomposition of a real 6 x 6 matrix (row-major): lam (re, im) and V (re, im, row-major). */
SQ_TEST_EXPORT int squeal_native_eig6(const double *A, double *lam_re, double *lam_im, double *V_re, double *V_im) {
    return sq_eig6(A, lam_re, lam_im, V_re, V_im);
}

/* A transient from the perturbed static equilibrium at mu_steps[0] (support displacement of the
 * parameters) with a disc velocity, advanced n steps of dt, step i with mu_steps[i] held. out[10 (n + 1)]: per point
 * t, z[6], lo, hi, the contact force. Returns an SQ_ code (msg[SQ_MSG]); *done = the steps made. */
SQ_TEST_EXPORT int squeal_native_transient(const double *param_values, const double *field, const double *mu_steps,
                                           double perturbation_m, double disc_velocity_m_per_s, double dt, int n,
                                           double *out, int *done, char *msg) {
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
    if (rc == SQ_OK) st.z[3] = disc_velocity_m_per_s;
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
#endif
