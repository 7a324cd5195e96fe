/* squeal native FMU, the test entry points (only with -DSQUEAL_NATIVE_TEST_API): the physics and the field
 * reader without FMI, for the agreement tests of tests/fmu/test_native_agreement.py and test_native_reader.py
 * (fmu.native.build.compile_test_library). Without the macro this file compiles to nothing. */
#include <stdlib.h>
#include <string.h>

#include "field.h"
#include "model.h"
#include "squeal_fmu_vars.h"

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
#endif
