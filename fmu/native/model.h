/* squeal native FMU, the physics: the pin-on-disc squeal model (Magnier, Brunel & Dufrenoy 2014) of spec
 * sections 2-4, 10 and 12 (consistent active set of the unilateral contact, 3 x 3 complex eigen-analysis,
 * 6 x 6 exact time response), a re-implementation of the Python core squeal_model verified against it by
 * tests/fmu/test_native*.py. No FMI, no I/O, no global state: model.c; the instance layer (instance.c) and
 * the FMI entry points (fmi2.c, fmi3.c) sit on top of it, the field reader (field.c) beside it.
 */
#ifndef SQUEAL_MODEL_H
#define SQUEAL_MODEL_H

#include <stddef.h>

#define SQ_MSG 512
#define SQ_MAX_ITERATIONS 60
#define SQ_SINGULAR_RCOND 1e-13
#define SQ_PI 3.141592653589793

/* Error codes of the physics; the FMI layer maps them to statuses. */
enum {
    SQ_OK = 0,
    SQ_EPARAM = 1,
    SQ_EFIELD = 2,
    SQ_ENOCONTACT = 3,
    SQ_ESINGULAR = 4,
    SQ_ENOMEM = 5,
    SQ_EOVERFLOW = 6,
    SQ_ECALL = 7 /* a call the FMU cannot serve in its state (FMI Error, never Discard) */
};

/* Model parameters, SI units (spec section 7). */
typedef struct {
    double disc_mass_kg, disc_stiffness_n_per_m, pad_mass_kg, pad_inertia_kg_m2;
    double support_stiffness_1_n_per_m, support_stiffness_2_n_per_m, support_spacing_m;
    double support_displacement_m, pad_length_m, pad_width_m, pad_thickness_m, young_modulus_pa;
    long long nx, nz;
    double friction_arm_m, pad_offset_m;
    double disc_damping_ratio, pad_damping_ratio, tilt_damping_ratio; /* spec section 10 */
    double chamfer_leading_m, chamfer_trailing_m, slot_width_m, slot_position_m; /* spec section 12 */
} sq_params;

/* What the equilibrium needs of a field: column stiffness, column centres, column maxima of E. */
typedef struct {
    int nx;
    double dx;
    double *k;    /* k_j = sum_i E_ij dx dz / t (N/m), 0 where a chamfer or the slot removes the column */
    double *kraw; /* k_j of the field alone (the FMI 3.0 column_stiffness_n_per_m) */
    unsigned char *spring; /* whether column j carries springs (spec section 12) */
    double *x;    /* column centres relative to G (m) */
    double *emax; /* max_i E_ij (Pa), for the maximum pressure */
    double ks, ksx, ksxx, f[3];
    double mass[3];
    double damping[3]; /* diag(C) of spec section 10 (N s/m, N s/m, N m s); all 0 when undamped */
    int damped;
    double thickness;
} sq_model;

/* Equilibrium and modes at one mu (sq_analyse). */
typedef struct {
    double q[3];
    int start, stop;
    double K[9];
    double normal_force_n, contact_length_m, max_pressure_pa;
    double frequency_hz[3], growth_rate_per_s[3], damping_ratio[3];
    int unstable[3];
    double participation[9]; /* [mode][dof] */
} sq_analysis;

typedef struct {
    double re, im;
} sq_complex;

/* The test entry points (compiled with -DSQUEAL_NATIVE_TEST_API only; test_api.c) are exported with this. */
#if defined(_WIN32)
#define SQ_TEST_EXPORT __declspec(dllexport)
#else
#define SQ_TEST_EXPORT __attribute__((visibility("default")))
#endif

/* -- parameters and the model of one field ----------------------------------------------- */
/* Whether column j carries springs: not within a chamfer of its edge nor in the slot (ModelParams.spring_columns). */
int sq_has_spring(const sq_params *p, long long j);
/* Parameter checks (squeal_model.params.ModelParams.__post_init__, in declaration order); the SQ_ code. */
int sq_check_params(const sq_params *p, char *msg);
void sq_model_free(sq_model *m);
/* Support terms, load vector and masses for a support displacement u (spec sections 2, 3). */
void sq_model_loads(sq_model *m, const sq_params *p);
/* Validate a (nz, nx) row-major field (squeal_model.fields.validate_field). */
int sq_check_field(const double *E, long long nz, long long nx, char *msg);
/* Build the model: E is the (nz, nx) field, or NULL for the homogeneous pad E0. */
int sq_model_build(sq_model *m, const sq_params *p, const double *E, char *msg);

/* -- 3 x 3 linear algebra ----------------------------------------------------------------- */
/* The static stiffness matrix (row-major) for the run sums s0, s1, s2 of the columns in contact. */
void sq_assemble(const sq_model *m, const sq_params *p, double s0, double s1, double s2, double mu, double K[9]);
/* Determinant relative to the product of the row norms (contact._det3). */
double sq_det3_relative(const double K[9]);
int sq_singular(const double K[9]);
/* Solve K q = f by Gaussian elimination with partial pivoting; q is NaN (and 1 returned) when K is singular. */
int sq_solve3(const double K[9], const double f[3], double q[3]);

/* -- active set (contact.solve_equilibrium_batch for one sample) -------------------------- */
int sq_finite3(const double q[3]);
/* Columns where delta = y_d - y_p - x phi > 0, as a run [start, stop) (contact._active_runs). */
void sq_active_run(const sq_model *m, const double q[3], int *start, int *stop);
/* sum k_j, sum k_j x_j, sum k_j x_j^2 over the columns [start, stop). */
void sq_run_sums(const sq_model *m, int start, int stop, double s[3]);
/* The spring compression delta_j = y_d - y_p - x_j phi of column j. */
double sq_delta(const sq_model *m, const double q[3], int j);
/* delta > 0 exactly on [start, stop), a non-empty run (contact._consistent). */
int sq_consistent(const sq_model *m, const double q[3], int start, int stop);
/* Consistent static equilibrium at mu (spec section 3). */
int sq_equilibrium(const sq_model *m, const sq_params *p, double mu, sq_analysis *out, char *msg);

/* -- complex arithmetic and eigen-analysis ------------------------------------------------- */
sq_complex sq_c(double re, double im);
sq_complex sq_cmul(sq_complex a, sq_complex b);
sq_complex sq_cdiv(sq_complex a, sq_complex b);
sq_complex sq_csub(sq_complex a, sq_complex b);
double sq_cabs(sq_complex z);
/* Principal square root (Re >= 0), as C99 csqrt. */
sq_complex sq_csqrt(sq_complex z);
/* Eigenvalues of the real 3 x 3 matrix A (row-major): roots of its characteristic polynomial,
 * found in closed form (Cardano / trigonometric) and polished by Newton's method on the
 * polynomial; a complex pair is returned exactly conjugate. */
void sq_eig3(const double A[9], sq_complex lam[3]);
/* A null vector of the singular complex 3 x 3 matrix r: the largest cross product of two rows. */
void sq_nullvec3(sq_complex r[3][3], sq_complex v[3]);
/* Right eigenvector of A for lambda. */
void sq_eigvec3(const double A[9], sq_complex lam, sq_complex v[3]);
/* P(s) = s^2 M + s C + K (spec section 10). */
void sq_pencil(const sq_model *m, const double K[9], sq_complex s, sq_complex P[3][3]);
/* Complex modes of (s^2 M + s C + K) v = 0 (spec sections 4, 10; modes.complex_modes_batch). */
void sq_modes(const sq_model *m, const double K[9], double tolerance, sq_analysis *out);
/* Equilibrium and modes at mu (squeal_model.analyse for one configuration). */
int sq_analyse(const sq_model *m, const sq_params *p, double mu, double tolerance, sq_analysis *out, char *msg);

/* -- matrix exponential and the transition matrix ------------------------------------------ */
/* Z = X Y of 6 x 6 row-major matrices (Z may alias X or Y). */
void sq_mat6_mul(const double *X, const double *Y, double *Z);
/* Solve P X = Q for X (6 x 6, partial pivoting); returns non-zero if P is singular. */
int sq_mat6_solve(const double *P, const double *Q, double *X);
/* exp(A) of a 6 x 6 matrix into E (scaling and squaring, Pade 13). Returns non-zero when A or the result is
 * not finite. */
int sq_expm6(const double *A, double *E);
/* Transition matrix exp(A dt) of x' = A x, x = (q, q'), A = [[0, I], [-M^-1 K, -M^-1 C]] (spec sections 4,
 * 10); non-zero when it is not finite. */
int sq_transition(const sq_model *m, const double K[9], double dt, double Phi[36]);

#endif
