/* squeal native FMU, the instance layer (instance.h): values, life cycle and FMU state of one instance,
 * shared by the FMI 2.0 and FMI 3.0 entry points. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "field.h"
#include "instance.h"
#include "model.h"

char *sq_strdup(const char *s) {
    size_t n = strlen(s ? s : "");
    char *d = (char *)malloc(n + 1);
    if (d != NULL) memcpy(d, s ? s : "", n + 1);
    return d;
}

void sq_log(sq_instance *in, int status, const char *fmt, ...) {
    char buf[2 * SQ_MSG];
    va_list ap;
    if (in->log == NULL) return;
    if (status == SQ_LOG_OK && !in->logging_on) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    in->log(in, status, buf);
}

void sq_defaults(sq_instance *in) {
    int k;
    memcpy(in->r, SQ_REAL_START, sizeof in->r);
    memcpy(in->i, SQ_INT_START, sizeof in->i);
    memcpy(in->b, SQ_BOOL_START, sizeof in->b);
    for (k = 0; k < SQ_N_STRING; k++) {
        free(in->s[k]);
        in->s[k] = sq_strdup(SQ_STRING_START[k]);
    }
    memset(in->set, 0, sizeof in->set);
    free(in->field);
    in->field = NULL;
    in->field_n = 0;
    in->time = 0.0;
    memset(in->x, 0, sizeof in->x);
    in->phase = SQ_PHASE_INSTANTIATED;
    in->initialised = 0;
    in->built = 0;
    in->failure[0] = '\0';
    sq_model_free(&in->model);
    sq_transient_free(&in->tr);
    in->have_key = 0;
    in->have_phi = 0;
    in->nonlinear = 1;
    memset(&in->st, 0, sizeof in->st);
    memset(in->q_eq, 0, sizeof in->q_eq);
}

void sq_free_instance(sq_instance *in) {
    int k;
    if (in == NULL) return;
    for (k = 0; k < SQ_N_STRING; k++) free(in->s[k]);
    free(in->field);
    sq_model_free(&in->model);
    sq_transient_free(&in->tr);
    free(in->name);
    free(in);
}

sq_instance *sq_new_instance(const char *name) {
    sq_instance *in = (sq_instance *)calloc(1, sizeof(sq_instance));
    int k;
    if (in == NULL) return NULL;
    in->name = sq_strdup(name ? name : "");
    for (k = 0; k < SQ_N_STRING; k++) in->s[k] = NULL;
    sq_defaults(in);
    for (k = 0; k < SQ_N_STRING; k++)
        if (in->s[k] == NULL) {
            sq_free_instance(in);
            return NULL;
        }
    if (in->name == NULL) {
        sq_free_instance(in);
        return NULL;
    }
    return in;
}

/* -- values ---------------------------------------------------------------------------- */
static int sq_preset_index(const sq_instance *in) {
    int p;
    for (p = 0; p < SQ_N_PRESETS; p++)
        if (strcmp(in->s[SQ_SLOT_preset], SQ_PRESET_NAMES[p]) == 0) return p;
    return -1;
}

/* Value of model parameter m: the importer's, else the chosen preset's ('paper' if unknown). */
static double sq_model_value(const sq_instance *in, int m) {
    int v = SQ_MODEL_VAR[m], p = sq_preset_index(in);
    if (v >= 0 && in->set[v]) {
        const sq_var *var = &SQ_VARS[v];
        return var->kind == SQ_KIND_REAL ? in->r[var->slot] : (double)in->i[var->slot];
    }
    return SQ_PRESET_VALUES[p < 0 ? 0 : p][m];
}

double sq_get_real(const sq_instance *in, int v) {
    const sq_var *var = &SQ_VARS[v];
    if (var->causality == SQ_CAUS_INDEPENDENT) return in->time;
#if SQ_FMI_VERSION == 3
    if (v == SQ_VR_young_modulus_pa && in->field != NULL && in->built)
        return in->params.young_modulus_pa; /* E0 of a field given as cell_young_modulus_pa: its mean */
#endif
    if (var->model >= 0) return sq_model_value(in, var->model);
    return in->r[var->slot];
}

long long sq_get_int(const sq_instance *in, int v) {
    const sq_var *var = &SQ_VARS[v];
    if (var->model >= 0) return (long long)sq_model_value(in, var->model);
    return in->i[var->slot];
}

#if SQ_FMI_VERSION == 3
static long long sq_nx(const sq_instance *in) { return (long long)sq_model_value(in, SQ_M_nx); }
static long long sq_nz(const sq_instance *in) { return (long long)sq_model_value(in, SQ_M_nz); }

/* Number of values a variable holds now (arrays: the product of their current dimensions). */
size_t sq_var_size(const sq_instance *in, int v) {
    const sq_var *var = &SQ_VARS[v];
    long long nx = sq_nx(in), nz = sq_nz(in);
    if (var->dims == 0) return 1;
    if (nx < 0) nx = 0;
    if (nz < 0) nz = 0;
    return var->dims == 2 ? (size_t)(nz * nx) : (size_t)nx;
}
#endif

/* Check that a value reference may be set now; returns the variable index or -1 with a message. */
int sq_settable(sq_instance *in, unsigned int vr, int kind, const char *fn) {
    const sq_var *var;
    if (vr >= SQ_NVARS) {
        sq_log(in, SQ_LOG_ERROR, "%s: %s: unknown value reference %u", in->name, fn, vr);
        return -1;
    }
    var = &SQ_VARS[vr];
    if (var->kind != kind) {
        sq_log(in, SQ_LOG_ERROR, "%s: %s: value reference %u (%s) is not a variable of this type", in->name, fn, vr,
               var->name);
        return -1;
    }
    if (var->causality == SQ_CAUS_OUTPUT || var->causality == SQ_CAUS_CALCULATED ||
        var->causality == SQ_CAUS_INDEPENDENT) {
        sq_log(in, SQ_LOG_ERROR, "%s: %s: %s is %s and cannot be set", in->name, fn, var->name,
               var->causality == SQ_CAUS_INDEPENDENT ? "the independent variable" : "an output");
        return -1;
    }
    if (in->phase == SQ_PHASE_CONFIGURATION && var->causality != SQ_CAUS_STRUCTURAL) {
        sq_log(in, SQ_LOG_ERROR,
               "%s: %s: only structural parameters can be set in Configuration Mode (%s is not one)", in->name, fn,
               var->name);
        return -1;
    }
    if ((var->causality == SQ_CAUS_PARAMETER || var->causality == SQ_CAUS_STRUCTURAL) &&
        in->phase != SQ_PHASE_INSTANTIATED && in->phase != SQ_PHASE_INIT && in->phase != SQ_PHASE_CONFIGURATION) {
        sq_log(in, SQ_LOG_ERROR,
               "%s: %s: %s is a fixed parameter; it can be set only before initialisation ends (the value is unchanged)",
               in->name, fn, var->name);
        return -1;
    }
    if (in->phase == SQ_PHASE_TERMINATED) {
        sq_log(in, SQ_LOG_ERROR, "%s: %s: the instance is terminated; %s cannot be set", in->name, fn, var->name);
        return -1;
    }
    return (int)vr;
}

int sq_gettable(sq_instance *in, unsigned int vr, int kind, const char *fn) {
    if (vr >= SQ_NVARS) {
        sq_log(in, SQ_LOG_ERROR, "%s: %s: unknown value reference %u", in->name, fn, vr);
        return -1;
    }
    if (SQ_VARS[vr].kind != kind) {
        sq_log(in, SQ_LOG_ERROR, "%s: %s: value reference %u (%s) is not a variable of this type", in->name, fn, vr,
               SQ_VARS[vr].name);
        return -1;
    }
    return (int)vr;
}

/* -- life cycle ------------------------------------------------------------------------ */
static void sq_write_analysis(sq_instance *in, const sq_analysis *a) {
    double *r = in->r;
    int k, fastest = -1;
    double max_growth = a->growth_rate_per_s[0];
    r[SQ_SLOT_mode1_frequency_hz] = a->frequency_hz[0];
    r[SQ_SLOT_mode1_growth_rate_per_s] = a->growth_rate_per_s[0];
    r[SQ_SLOT_mode1_damping_ratio] = a->damping_ratio[0];
    r[SQ_SLOT_mode2_frequency_hz] = a->frequency_hz[1];
    r[SQ_SLOT_mode2_growth_rate_per_s] = a->growth_rate_per_s[1];
    r[SQ_SLOT_mode2_damping_ratio] = a->damping_ratio[1];
    r[SQ_SLOT_mode3_frequency_hz] = a->frequency_hz[2];
    r[SQ_SLOT_mode3_growth_rate_per_s] = a->growth_rate_per_s[2];
    r[SQ_SLOT_mode3_damping_ratio] = a->damping_ratio[2];
    for (k = 0; k < 3; k++) {
        if (a->growth_rate_per_s[k] > max_growth) max_growth = a->growth_rate_per_s[k];
        if (a->unstable[k] && (fastest < 0 || a->growth_rate_per_s[k] > a->growth_rate_per_s[fastest])) fastest = k;
    }
    in->b[SQ_SLOT_unstable] = fastest >= 0;
    r[SQ_SLOT_max_growth_rate_per_s] = max_growth;
    r[SQ_SLOT_unstable_frequency_hz] = fastest >= 0 ? a->frequency_hz[fastest] : 0.0;
    r[SQ_SLOT_normal_force_n] = a->normal_force_n;
    r[SQ_SLOT_contact_length_m] = a->contact_length_m;
    r[SQ_SLOT_max_pressure_pa] = a->max_pressure_pa;
}

/* The time response's outputs (adapter._write_response). */
static void sq_write_response(sq_instance *in) {
    sq_transient_outputs o;
    if (in->nonlinear) { /* the absolute state, shown about the current equilibrium */
        sq_transient_output(&in->tr, &in->st, in->q_eq, in->model.dx, &o);
    } else { /* linear: about the equilibrium, whose active set it keeps */
        sq_transient_state lin;
        int k;
        for (k = 0; k < 3; k++) {
            lin.z[k] = in->q_eq[k] + in->x[k];
            lin.z[3 + k] = in->x[3 + k];
        }
        sq_transient_run_of(&in->tr, in->q_eq, &lin.lo, &lin.hi);
        sq_transient_output(&in->tr, &lin, in->q_eq, in->model.dx, &o);
        o.disc_displacement_m = in->x[0];
        o.pad_displacement_m = in->x[1];
        o.pad_rotation_rad = in->x[2];
    }
    in->r[SQ_SLOT_disc_displacement_m] = o.disc_displacement_m;
    in->r[SQ_SLOT_pad_displacement_m] = o.pad_displacement_m;
    in->r[SQ_SLOT_pad_rotation_rad] = o.pad_rotation_rad;
    in->r[SQ_SLOT_disc_velocity_m_per_s] = o.disc_velocity_m_per_s;
    in->r[SQ_SLOT_dynamic_normal_force_n] = o.normal_force_n;
    in->i[SQ_SLOT_contact_columns] = o.contact_columns;
    in->r[SQ_SLOT_dynamic_contact_length_m] = o.contact_length_m;
}

/* Analyse the current inputs when they changed since the last analysis (adapter._relinearise). */
static int sq_relinearise(sq_instance *in, char *msg) {
    double mu = sq_get_real(in, SQ_VR_mu), u = sq_get_real(in, SQ_VR_support_displacement_m);
    sq_analysis a;
    sq_params p;
    int rc;
    if (in->have_key && mu == in->key_mu && u == in->key_u) return SQ_OK;
    if (!isfinite(u)) {
        snprintf(msg, SQ_MSG, "support_displacement_m: must be finite, got %g", u);
        return SQ_EPARAM;
    }
    if (!isfinite(mu) || mu < 0) {
        snprintf(msg, SQ_MSG, "mu: friction coefficient must be finite and >= 0, got %g", mu);
        return SQ_EPARAM;
    }
    p = in->params;
    p.support_displacement_m = u;
    sq_model_loads(&in->model, &p);
    rc = sq_analyse(&in->model, &p, mu, in->tolerance, &a, msg);
    if (rc != SQ_OK) {
        /* keep the loads of the last good analysis */
        p.support_displacement_m = in->key_u;
        if (in->have_key) sq_model_loads(&in->model, &p);
        return rc;
    }
    in->params.support_displacement_m = u;
    memcpy(in->K, a.K, sizeof in->K);
    memcpy(in->q_eq, a.q, sizeof in->q_eq);
    in->key_mu = mu;
    in->key_u = u;
    in->have_key = 1;
    in->have_phi = 0;
    sq_write_analysis(in, &a);
    return SQ_OK;
}


/* Parameters, field and tolerance from the stored values (adapter._build). */
static int sq_build(sq_instance *in, char *msg) {
    int m, pi = sq_preset_index(in), rc;
    sq_params p;
    double values[SQ_N_MODEL], sigma, d0, tol, limit;
    int nonlinear;
    const char *path = in->s[SQ_SLOT_field_file];
    char stripped[4096];
    const char *sources[4];
    int nsources = 0;
    double *E = NULL;
    if (pi < 0) {
        size_t used = (size_t)snprintf(msg, SQ_MSG, "preset: unknown preset '%s'; known: ", in->s[SQ_SLOT_preset]);
        for (m = 0; m < SQ_N_PRESETS && used < SQ_MSG; m++)
            used += (size_t)snprintf(msg + used, SQ_MSG - used, "%s%s", m ? ", " : "", SQ_PRESET_NAMES[m]);
        return SQ_EPARAM;
    }
    for (m = 0; m < SQ_N_MODEL; m++) values[m] = sq_model_value(in, m);
    /* each parameter named once, so that no field can take another's value */
#define SQ_TAKE(name) p.name = values[SQ_M_##name]
    SQ_TAKE(disc_mass_kg);
    SQ_TAKE(disc_stiffness_n_per_m);
    SQ_TAKE(pad_mass_kg);
    SQ_TAKE(pad_inertia_kg_m2);
    SQ_TAKE(support_stiffness_1_n_per_m);
    SQ_TAKE(support_stiffness_2_n_per_m);
    SQ_TAKE(support_spacing_m);
    /* the input u is applied at each analysis; the preset's value is what make_params checks */
    p.support_displacement_m = SQ_PRESET_VALUES[pi][SQ_M_support_displacement_m];
    SQ_TAKE(pad_length_m);
    SQ_TAKE(pad_width_m);
    SQ_TAKE(pad_thickness_m);
    SQ_TAKE(young_modulus_pa);
    p.nx = (long long)values[SQ_M_nx];
    p.nz = (long long)values[SQ_M_nz];
    SQ_TAKE(friction_arm_m);
    SQ_TAKE(pad_offset_m);
    SQ_TAKE(disc_damping_ratio);
    SQ_TAKE(pad_damping_ratio);
    SQ_TAKE(tilt_damping_ratio);
    SQ_TAKE(chamfer_leading_m);
    SQ_TAKE(chamfer_trailing_m);
    SQ_TAKE(slot_width_m);
    SQ_TAKE(slot_position_m);
#undef SQ_TAKE
    rc = sq_check_params(&p, msg);
    if (rc != SQ_OK) return rc;
    if (p.nx * p.nz > SQ_MAX_CELLS) { /* adapter._build: each cell field must fit in memory */
        snprintf(msg, SQ_MSG,
                 "nx: nx * nz = %lld * %lld = %lld cells exceed the FMUs' maximum of %lld (each cell field must fit in "
                 "memory); choose a coarser grid",
                 p.nx, p.nz, p.nx * p.nz, (long long)SQ_MAX_CELLS);
        return SQ_EPARAM;
    }
    tol = in->r[SQ_SLOT_instability_tolerance];
    if (!isfinite(tol) || tol < 0) {
        snprintf(msg, SQ_MSG, "instability_tolerance: must be finite and >= 0, got %g", tol);
        return SQ_EPARAM;
    }
    d0 = in->r[SQ_SLOT_initial_disc_displacement_m];
    if (!isfinite(d0)) {
        snprintf(msg, SQ_MSG, "initial_disc_displacement_m: must be finite, got %g", d0);
        return SQ_EPARAM;
    }
    limit = in->r[SQ_SLOT_response_limit_m];
    if (!(isfinite(limit) && limit > 0.0)) {
        snprintf(msg, SQ_MSG, "response_limit_m: must be %spositive, got %g", isfinite(limit) ? "" : "finite and ",
                 limit);
        return SQ_EPARAM;
    }
    if (fabs(d0) > limit) {
        snprintf(msg, SQ_MSG, "initial_disc_displacement_m: %g m exceeds response_limit_m = %g m", d0, limit);
        return SQ_EPARAM;
    }
    if (strcmp(in->s[SQ_SLOT_response_model], "nonlinear") == 0) {
        nonlinear = 1;
    } else if (strcmp(in->s[SQ_SLOT_response_model], "linear") == 0) {
        nonlinear = 0;
    } else {
        char shown[64];
        snprintf(shown, sizeof shown, "%.60s", in->s[SQ_SLOT_response_model]);
        snprintf(msg, SQ_MSG, "response_model: must be one of 'linear', 'nonlinear', got '%s'", shown);
        return SQ_EPARAM;
    }
    sigma = in->r[SQ_SLOT_field_sigma_pa];
    while (*path == ' ' || (*path >= '\t' && *path <= '\r')) path++; /* str.strip() of the adapter */
    {
        size_t len = strlen(path);
        while (len > 0 && (path[len - 1] == ' ' || (path[len - 1] >= '\t' && path[len - 1] <= '\r'))) len--;
        if (len >= sizeof stripped) {
            snprintf(msg, SQ_MSG, "field_file: the path is longer than %u characters", (unsigned)sizeof stripped - 1);
            return SQ_EPARAM;
        }
        memcpy(stripped, path, len);
        stripped[len] = '\0';
        path = stripped;
    }
    if (*path) sources[nsources++] = "field_file";
    if (sigma != 0.0) sources[nsources++] = "field_sigma_pa";
    if (in->field != NULL) sources[nsources++] = "cell_young_modulus_pa";
    /* a field from a file or an array has its own E0 (its mean): E0 set too is a second source (adapter) */
    if ((*path || in->field != NULL) && SQ_MODEL_VAR[SQ_M_young_modulus_pa] >= 0 &&
        in->set[SQ_MODEL_VAR[SQ_M_young_modulus_pa]])
        sources[nsources++] = "young_modulus_pa";
    if (nsources > 1) {
        size_t used = (size_t)snprintf(msg, SQ_MSG, "%s: cannot be combined with %s", sources[0], sources[1]);
        for (m = 2; m < nsources && used < SQ_MSG; m++)
            used += (size_t)snprintf(msg + used, SQ_MSG - used, " and %s", sources[m]);
        if (used < SQ_MSG) snprintf(msg + used, SQ_MSG - used, "; give the field one way only");
        return SQ_EPARAM;
    }
    if (sigma != 0.0) {
        snprintf(msg, SQ_MSG,
                 "field_sigma_pa: the native FMU does not generate random fields (it does not reproduce numpy's "
                 "random stream); give the field as field_file%s, or use the pythonfmu FMU",
                 SQ_FMI_VERSION == 3 ? " or the array cell_young_modulus_pa" : "");
        return SQ_EPARAM;
    }
    if (*path) {
        rc = sq_read_field_file(path, &p, &E, msg);
        if (rc != SQ_OK) return rc;
    } else if (in->field != NULL) {
        size_t expected = (size_t)(p.nz * p.nx), k;
        double sum = 0.0;
        if (in->field_n != expected) {
            snprintf(msg, SQ_MSG,
                     "cell_young_modulus_pa has %zu values, expected nz * nx = %lld * %lld = %zu (Pa, row-major: nz rows "
                     "along z of nx columns along x)",
                     in->field_n, p.nz, p.nx, expected);
            return SQ_EFIELD;
        }
        rc = sq_check_field(in->field, p.nz, p.nx, msg);
        if (rc != SQ_OK) return rc;
        for (k = 0; k < expected; k++) sum += in->field[k];
        p.young_modulus_pa = sum / (double)expected;
        E = in->field;
    }
    rc = sq_model_build(&in->model, &p, E, msg);
    if (E != NULL && E != in->field) free(E);
    if (rc != SQ_OK) return rc;
    rc = sq_transient_init(&in->tr, &in->model, &p, msg); /* both responses: the outputs need its columns */
    if (rc != SQ_OK) return rc;
    in->params = p;
    in->tolerance = tol;
    in->limit = limit;
    in->nonlinear = nonlinear;
    in->built = 1;
    in->have_key = 0;
    in->have_phi = 0;
    return SQ_OK;
}

/* End of initialisation (adapter.initialise). */
int sq_initialise(sq_instance *in) {
    int rc;
    in->initialised = 0;
    in->failure[0] = '\0';
    rc = sq_build(in, in->msg);
    if (rc == SQ_OK) {
        memset(in->x, 0, sizeof in->x);
        in->x[0] = in->r[SQ_SLOT_initial_disc_displacement_m];
        in->b[SQ_SLOT_response_saturated] = 0;
        rc = sq_relinearise(in, in->msg);
        /* the nonlinear transient starts at the equilibrium plus the disc displacement, at rest */
        if (rc == SQ_OK && in->nonlinear) rc = sq_transient_start(&in->tr, in->q_eq, in->x[0], &in->st, in->msg);
    }
    if (rc != SQ_OK) {
        memcpy(in->failure, in->msg, SQ_MSG);
        return rc;
    }
    in->initialised = 1;
    sq_write_response(in);
    return SQ_OK;
}

/* One step of the nonlinear transient with the current inputs held (adapter._step_nonlinear, spec section
 * 15); a step that fails changes nothing (the outputs of the analysis included). */
static int sq_step_nonlinear(sq_instance *in, double current_time, double step_size) {
    double r[SQ_N_REAL];
    int b[SQ_N_BOOL], rc;
    memcpy(r, in->r, sizeof r);
    memcpy(b, in->b, sizeof b);
    rc = sq_relinearise(in, in->msg);
    if (rc == SQ_OK)
        rc = sq_transient_advance(&in->tr, &in->st, in->key_mu, in->key_u, step_size, in->msg);
    if (rc != SQ_OK) {
        memcpy(in->r, r, sizeof r);
        memcpy(in->b, b, sizeof b);
        return rc;
    }
    in->time = current_time + step_size;
    sq_write_response(in);
    return SQ_OK;
}

/* One communication step (adapter.step); the state is unchanged when it fails. */
int sq_step(sq_instance *in, double current_time, double step_size) {
    double xn[6];
    int i, j, rc;
    if (in->failure[0]) {
        snprintf(in->msg, SQ_MSG, "the instance did not initialise: %.400s", in->failure);
        return SQ_EPARAM;
    }
    if (!in->initialised) {
        snprintf(in->msg, SQ_MSG, "doStep before initialisation ended (call exitInitializationMode first)");
        return SQ_ECALL;
    }
    /* adapter.check_step: a step size that is finite and > 0, from the FMU's own time (relative 1e-9) */
    if (!(isfinite(step_size) && step_size > 0)) {
        snprintf(in->msg, SQ_MSG, "communication step size must be finite and > 0, got %g s", step_size);
        return SQ_ECALL;
    }
    if (!(fabs(current_time - in->time) <= SQ_TIME_TOLERANCE * fmax(fabs(in->time), fabs(current_time)))) {
        snprintf(in->msg, SQ_MSG,
                 "currentCommunicationPoint %.17g s is not the FMU's current time %g s (the end of the last successful "
                 "step; a discarded or failed step does not advance it)",
                 current_time, in->time);
        return SQ_ECALL;
    }
    if (in->nonlinear) return sq_step_nonlinear(in, current_time, step_size);
    rc = sq_relinearise(in, in->msg);
    if (rc != SQ_OK) return rc;
    if (!in->have_phi || in->phi_dt != step_size) {
        /* into a scratch matrix: a failed exponential must leave the cached one (and its flags) intact */
        double Phi[36];
        if (sq_transition(&in->model, in->K, step_size, Phi)) {
            snprintf(in->msg, SQ_MSG,
                     "the time response overflows within one step of %g s (growth rate %g 1/s): the transition "
                     "matrix is not finite; use shorter communication steps",
                     step_size, in->r[SQ_SLOT_max_growth_rate_per_s]);
            return SQ_EOVERFLOW;
        }
        memcpy(in->Phi, Phi, sizeof Phi);
        in->have_phi = 1;
        in->phi_dt = step_size;
    }
    for (i = 0; i < 6; i++) {
        double s = 0.0;
        for (j = 0; j < 6; j++) s += in->Phi[6 * i + j] * in->x[j];
        xn[i] = s;
    }
    for (i = 0; i < 6; i++)
        if (!isfinite(xn[i])) {
            snprintf(in->msg, SQ_MSG,
                     "the time response overflows at t = %g s (the system is unstable: growth rate %g 1/s); the "
                     "state is kept at t = %g s",
                     current_time + step_size, in->r[SQ_SLOT_max_growth_rate_per_s], in->time);
            return SQ_EOVERFLOW;
        }
    {
        /* the linear response scaled down to response_limit_m: same shape and phase (adapter.step) */
        double amplitude = fabs(xn[0]) > fabs(xn[1]) ? fabs(xn[0]) : fabs(xn[1]);
        if (amplitude > in->limit) {
            double scale = in->limit / amplitude;
            for (i = 0; i < 6; i++) xn[i] = xn[i] * scale;
            in->b[SQ_SLOT_response_saturated] = 1;
        }
    }
    memcpy(in->x, xn, sizeof xn);
    in->time = current_time + step_size;
    sq_write_response(in);
    return SQ_OK;
}

/* -- FMU state: one byte format for get/set and serialisation -------------------------- */
/* Layout: magic, format version, FMI version, number of variables, the fields below, and last a 64-bit
 * FNV-1a checksum of every byte before it: a corrupted, truncated or foreign state is refused. */
#define SQ_STATE_MAGIC 0x53514e31u /* "SQN1" */
#define SQ_STATE_VERSION 3u /* 3: the nonlinear transient's state */
#define SQ_CHECKSUM_SIZE 8

static unsigned long long sq_fnv1a(const unsigned char *p, size_t n) {
    unsigned long long h = 1469598103934665603ull;
    size_t k;
    for (k = 0; k < n; k++) {
        h ^= p[k];
        h *= 1099511628211ull;
    }
    return h;
}

/* The reason a serialised state is not one this FMU can restore, or NULL. */
static const char *sq_state_problem(const unsigned char *src, size_t size) {
    unsigned int head[4];
    unsigned long long sum;
    if (src == NULL || size < sizeof head + SQ_CHECKSUM_SIZE) return "not a state of this FMU (too short)";
    memcpy(head, src, sizeof head);
    if (head[0] != SQ_STATE_MAGIC) return "not a state of this FMU (wrong header)";
    if (head[1] != SQ_STATE_VERSION) return "the state has another format version than this FMU reads";
    if (head[2] != (unsigned int)SQ_FMI_VERSION || head[3] != (unsigned int)SQ_NVARS)
        return "the state is one of another FMU (FMI version or variables differ)";
    memcpy(&sum, src + size - SQ_CHECKSUM_SIZE, SQ_CHECKSUM_SIZE);
    if (sum != sq_fnv1a(src, size - SQ_CHECKSUM_SIZE))
        return "the state is corrupted (its checksum does not match its contents)";
    return NULL;
}

typedef struct {
    unsigned char *p;
    size_t n, cap;
    int fail;
} sq_buf;

static void sq_put(sq_buf *b, const void *src, size_t n) {
    if (b->fail) return;
    if (b->n + n > b->cap) {
        size_t cap = b->cap ? b->cap : 1024;
        unsigned char *q;
        while (cap < b->n + n) cap *= 2;
        q = (unsigned char *)realloc(b->p, cap);
        if (q == NULL) {
            b->fail = 1;
            return;
        }
        b->p = q;
        b->cap = cap;
    }
    memcpy(b->p + b->n, src, n);
    b->n += n;
}

static int sq_get(const unsigned char *src, size_t size, size_t *pos, void *dst, size_t n) {
    if (*pos + n > size) return 1;
    memcpy(dst, src + *pos, n);
    *pos += n;
    return 0;
}

static unsigned char *sq_serialize(const sq_instance *in, size_t *size) {
    sq_buf b = {NULL, 0, 0, 0};
    unsigned int head[4] = {SQ_STATE_MAGIC, SQ_STATE_VERSION, (unsigned int)SQ_FMI_VERSION, (unsigned int)SQ_NVARS};
    unsigned long long sum;
    int k;
    sq_put(&b, head, sizeof head);
    sq_put(&b, in->r, sizeof in->r);
    sq_put(&b, in->i, sizeof in->i);
    sq_put(&b, in->b, sizeof in->b);
    sq_put(&b, in->set, sizeof in->set);
    for (k = 0; k < SQ_N_STRING; k++) {
        size_t len = strlen(in->s[k]);
        sq_put(&b, &len, sizeof len);
        sq_put(&b, in->s[k], len);
    }
    sq_put(&b, &in->field_n, sizeof in->field_n);
    if (in->field != NULL) sq_put(&b, in->field, in->field_n * sizeof(double));
    sq_put(&b, &in->time, sizeof in->time);
    sq_put(&b, in->x, sizeof in->x);
    sq_put(&b, &in->phase, sizeof in->phase);
    sq_put(&b, &in->initialised, sizeof in->initialised);
    sq_put(&b, in->failure, sizeof in->failure);
    sq_put(&b, &in->st.t, sizeof in->st.t); /* the nonlinear transient's state (format version 3) */
    sq_put(&b, in->st.z, sizeof in->st.z);
    sq_put(&b, &in->st.lo, sizeof in->st.lo);
    sq_put(&b, &in->st.hi, sizeof in->st.hi);
    if (!b.fail) {
        sum = sq_fnv1a(b.p, b.n);
        sq_put(&b, &sum, sizeof sum);
    }
    if (b.fail) {
        free(b.p);
        return NULL;
    }
    *size = b.n;
    return b.p;
}

/* Restore a serialised state; the model is rebuilt from the parameters (deterministic). */
static int sq_deserialize(sq_instance *in, const unsigned char *src, size_t size, char *msg) {
    size_t pos = 4 * sizeof(unsigned int), field_n = 0;
    sq_instance tmp;
    char *strings[SQ_N_STRING];
    double *field = NULL;
    int k, bad = 0;
    const char *problem = sq_state_problem(src, size);
    memset(strings, 0, sizeof strings);
    if (problem != NULL) {
        snprintf(msg, SQ_MSG, "%s", problem);
        return SQ_EPARAM;
    }
    size -= SQ_CHECKSUM_SIZE;
    memset(&tmp, 0, sizeof tmp);
    bad |= sq_get(src, size, &pos, tmp.r, sizeof tmp.r);
    bad |= sq_get(src, size, &pos, tmp.i, sizeof tmp.i);
    bad |= sq_get(src, size, &pos, tmp.b, sizeof tmp.b);
    bad |= sq_get(src, size, &pos, tmp.set, sizeof tmp.set);
    for (k = 0; k < SQ_N_STRING && !bad; k++) {
        size_t len = 0;
        bad |= sq_get(src, size, &pos, &len, sizeof len);
        if (bad || len > size - pos) {
            bad = 1;
            break;
        }
        strings[k] = (char *)malloc(len + 1);
        if (strings[k] == NULL) {
            bad = 1;
            break;
        }
        memcpy(strings[k], src + pos, len);
        strings[k][len] = '\0';
        pos += len;
    }
    bad |= sq_get(src, size, &pos, &field_n, sizeof field_n);
    if (!bad && field_n > 0) {
        if (field_n > (size - pos) / sizeof(double)) bad = 1;
        else {
            field = (double *)malloc(field_n * sizeof(double));
            bad |= field == NULL || sq_get(src, size, &pos, field, field_n * sizeof(double));
        }
    }
    bad |= sq_get(src, size, &pos, &tmp.time, sizeof tmp.time);
    bad |= sq_get(src, size, &pos, tmp.x, sizeof tmp.x);
    bad |= sq_get(src, size, &pos, &tmp.phase, sizeof tmp.phase);
    bad |= sq_get(src, size, &pos, &tmp.initialised, sizeof tmp.initialised);
    bad |= sq_get(src, size, &pos, tmp.failure, sizeof tmp.failure);
    bad |= sq_get(src, size, &pos, &tmp.st.t, sizeof tmp.st.t);
    bad |= sq_get(src, size, &pos, tmp.st.z, sizeof tmp.st.z);
    bad |= sq_get(src, size, &pos, &tmp.st.lo, sizeof tmp.st.lo);
    bad |= sq_get(src, size, &pos, &tmp.st.hi, sizeof tmp.st.hi);
    if (!bad) { /* a transient state that is not finite or not a run from one edge is never restored */
        int finite = isfinite(tmp.st.t);
        for (k = 0; k < 6; k++) finite = finite && isfinite(tmp.st.z[k]);
        if (!finite) {
            for (k = 0; k < SQ_N_STRING; k++) free(strings[k]);
            free(field);
            snprintf(msg, SQ_MSG, "the state is corrupt (the nonlinear transient's state is not finite)");
            return SQ_EPARAM;
        }
        if (tmp.st.lo < 0 || tmp.st.hi < tmp.st.lo || (tmp.st.lo == tmp.st.hi && tmp.st.lo != 0)) bad = 1;
    }
    if (bad || pos != size || tmp.phase < SQ_PHASE_INSTANTIATED || tmp.phase > SQ_PHASE_CONFIGURATION ||
        (tmp.initialised != 0 && tmp.initialised != 1)) {
        for (k = 0; k < SQ_N_STRING; k++) free(strings[k]);
        free(field);
        snprintf(msg, SQ_MSG, "the state is truncated or corrupt");
        return SQ_EPARAM;
    }
    memcpy(in->r, tmp.r, sizeof tmp.r);
    memcpy(in->i, tmp.i, sizeof tmp.i);
    memcpy(in->b, tmp.b, sizeof tmp.b);
    memcpy(in->set, tmp.set, sizeof tmp.set);
    for (k = 0; k < SQ_N_STRING; k++) {
        free(in->s[k]);
        in->s[k] = strings[k];
    }
    free(in->field);
    in->field = field;
    in->field_n = field_n;
    in->time = tmp.time;
    memcpy(in->x, tmp.x, sizeof tmp.x);
    in->phase = tmp.phase;
    in->initialised = tmp.initialised;
    memcpy(in->failure, tmp.failure, sizeof tmp.failure);
    in->st = tmp.st;
    in->failure[SQ_MSG - 1] = '\0';
    in->have_key = 0;
    in->have_phi = 0;
    if (in->initialised) {
        double outputs[SQ_N_REAL];
        int bools[SQ_N_BOOL], rc;
        memcpy(outputs, in->r, sizeof outputs);
        memcpy(bools, in->b, sizeof bools);
        rc = sq_build(in, msg);
        if (rc == SQ_OK && in->nonlinear && (in->st.hi > in->tr.m || (in->st.lo != 0 && in->st.hi != in->tr.m))) {
            snprintf(msg, SQ_MSG, "the state is corrupt (its columns in contact %d..%d are not a run of the %d)",
                     in->st.lo, in->st.hi, in->tr.m);
            rc = SQ_EPARAM;
        }
        if (rc != SQ_OK) {
            in->initialised = 0;
            memcpy(in->failure, msg, SQ_MSG);
            return rc;
        }
        memcpy(in->r, outputs, sizeof outputs); /* the restored outputs stay as they were */
        memcpy(in->b, bools, sizeof bools);
    }
    return SQ_OK;
}

/* Get the instance's state into *state (allocated when NULL); the SQ_ code. */
int sq_state_get(sq_instance *in, void **state, const char *fn) {
    sq_state *st = *state != NULL ? (sq_state *)*state : (sq_state *)calloc(1, sizeof(sq_state));
    if (st == NULL) return SQ_ENOMEM;
    free(st->bytes);
    st->bytes = sq_serialize(in, &st->size);
    if (st->bytes == NULL) {
        free(st);
        *state = NULL;
        sq_log(in, SQ_LOG_ERROR, "%s: %s: out of memory", in->name, fn);
        return SQ_ENOMEM;
    }
    *state = st;
    return SQ_OK;
}

int sq_state_set(sq_instance *in, const void *state, const char *fn) {
    const sq_state *st = (const sq_state *)state;
    if (st == NULL) return SQ_EPARAM;
    if (sq_deserialize(in, st->bytes, st->size, in->msg) != SQ_OK) {
        sq_log(in, SQ_LOG_ERROR, "%s: %s: %s", in->name, fn, in->msg);
        return SQ_EPARAM;
    }
    return SQ_OK;
}

void sq_state_free(void **state) {
    if (state != NULL && *state != NULL) {
        free(((sq_state *)*state)->bytes);
        free(*state);
        *state = NULL;
    }
}

int sq_state_copy_out(sq_instance *in, const void *state, unsigned char *dest, size_t size, const char *fn) {
    const sq_state *st = (const sq_state *)state;
    if (st == NULL) return SQ_EPARAM;
    if (size < st->size) {
        sq_log(in, SQ_LOG_ERROR, "%s: %s: buffer of %zu bytes, the state needs %zu", in->name, fn, size, st->size);
        return SQ_EPARAM;
    }
    memcpy(dest, st->bytes, st->size);
    return SQ_OK;
}

/* A state object holding a copy of serialised bytes (checked to be this FMU's). */
int sq_state_from_bytes(sq_instance *in, const unsigned char *src, size_t size, void **state, const char *fn) {
    sq_state *st;
    const char *problem = sq_state_problem(src, size);
    if (problem != NULL) {
        sq_log(in, SQ_LOG_ERROR, "%s: %s: %s", in->name, fn, problem);
        return SQ_EPARAM;
    }
    st = (sq_state *)calloc(1, sizeof(sq_state));
    if (st == NULL) return SQ_ENOMEM;
    st->bytes = (unsigned char *)malloc(size ? size : 1);
    if (st->bytes == NULL) {
        free(st);
        return SQ_ENOMEM;
    }
    memcpy(st->bytes, src, size);
    st->size = size;
    *state = st;
    return SQ_OK;
}
