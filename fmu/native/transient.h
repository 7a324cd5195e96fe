/* squeal native FMU: the nonlinear transient of spec section 15 (squeal_model.transient and its
 * compiled loop squeal_model/_transient_kernel.py, ported to C99 with libm only).
 *
 * Between two kinks (a column compression delta_j = y_d - y_p - x_j phi changing sign) the
 * system is linear: the spring columns in contact are a run lo <= j < hi from one edge, and the
 * state z = (q, q') of that piece solves z' = F z + b exactly in its modes,
 *     z(t0 + tau) = z_p + V (exp(lambda tau) * c),   c = V^-1 (z(t0) - z_p).
 * The propagation goes from kink to kink: the only columns that can change state next are the
 * two at the ends of the run, whose compressions are sums of six exponentials; each kink is the
 * first root of those switching functions (a grid of 1/32 of the fastest period brackets it, a
 * bracketing Newton iteration finds it). The pieces of one hold (mu and u fixed) are cached.
 *
 * On the physics types of the model layer (model.h: sq_params, sq_model, SQ_MSG, the SQ_ error codes).
 */
#ifndef SQUEAL_TRANSIENT_H
#define SQUEAL_TRANSIENT_H

#include "model.h"

/* What one hold ended with (the kernel's DONE, STOPPED, FULL, SINGULAR, STUCK; the FMU's holds
 * record nothing, so only DONE, SINGULAR and STUCK occur here). */
enum { SQ_TR_DONE = 0, SQ_TR_STOPPED = 1, SQ_TR_FULL = 2, SQ_TR_SINGULAR = 3, SQ_TR_STUCK = 4 };

/* Slots of the direct-mapped cache of linear pieces (a run that chatters meets a few dozen). */
#define SQ_TR_CACHE 256

/* One linear piece: the modes of the run's state matrix and its particular solution. */
typedef struct {
    double lam_re[6], lam_im[6];
    double V_re[36], V_im[36];   /* eigenvectors, V[6 r + k] (row r of mode k) */
    double Vi_re[36], Vi_im[36]; /* V^-1 */
    double zp[6];                /* F z_p + b = 0 */
    double s0, s1, h;            /* sum k_j, sum k_j x_j over the run; grid step (s) */
    long idx;                    /* the run: hi when lo == 0, m + lo when hi == m */
    unsigned long gen;           /* the hold it belongs to */
} sq_piece;

/* One pad ready for transients: its spring columns (those with k_j > 0, leading edge first),
 * prefix sums of k, k x, k x^2, the constant parts of the equations and the piece cache. */
typedef struct {
    int m;
    double *x, *c0, *c1, *c2; /* x[m]; c*[m + 1] */
    double kd, ks, ksx, ksxx, harm, mass[3], damping[3];
    double mu, u;      /* the hold the cache holds */
    unsigned long gen; /* 0: none yet */
    sq_piece *cache;   /* SQ_TR_CACHE slots */
} sq_transient;

/* The state of a transient: time, (y_d, y_p, phi, y_d', y_p', phi') absolute, and the run
 * lo <= j < hi of spring columns in contact (lo == hi == 0 when none is). */
typedef struct {
    double t;
    double z[6];
    int lo, hi;
} sq_transient_state;

/* What the FMU shows of a state (about the static equilibrium q_eq of the current inputs). */
typedef struct {
    double disc_displacement_m, pad_displacement_m, pad_rotation_rad;
    double disc_velocity_m_per_s;
    double normal_force_n; /* sum over the run of k_j delta_j */
    int contact_columns;
    double contact_length_m;
} sq_transient_outputs;

/* Prepare a pad (allocates; sq_transient_free releases). Returns SQ_OK, SQ_EPARAM (no spring) or SQ_ENOMEM. */
int sq_transient_init(sq_transient *tr, const sq_model *m, const sq_params *p, char *msg);
void sq_transient_free(sq_transient *tr);

/* The static equilibrium q_eq plus a disc displacement, at rest, at t = 0 (TransientSystem.initial_state).
 * SQ_EPARAM when the perturbation opens every column. */
int sq_transient_start(const sq_transient *tr, const double q_eq[3], double perturbation_m, sq_transient_state *st,
                       char *msg);

/* Propagate st to t_end with mu and u held (run_hold without recording): SQ_TR_DONE, SQ_TR_SINGULAR or
 * SQ_TR_STUCK; st is updated to where the run stopped. */
int sq_transient_hold(sq_transient *tr, sq_transient_state *st, double mu, double u, double t_end);

/* advance_transient: st moved by dt with mu and u held. SQ_OK; SQ_EPARAM (bad dt, mu or u), SQ_ESINGULAR
 * (a singular piece, a stuck column) or SQ_EOVERFLOW (a state that is not finite), each with a message
 * and st unchanged. */
int sq_transient_advance(sq_transient *tr, sq_transient_state *st, double mu, double u, double dt, char *msg);

/* The run [lo, hi) of spring columns compressed (delta_j > 0) at q (lo == hi == 0 when none is). */
void sq_transient_run_of(const sq_transient *tr, const double q[3], int *lo, int *hi);

/* The outputs of st about q_eq, dx the column width (m). */
void sq_transient_output(const sq_transient *tr, const sq_transient_state *st, const double q_eq[3], double dx,
                         sq_transient_outputs *out);

/* Eigen-decomposition of a real 6 x 6 matrix A (row-major): eigenvalues and unit eigenvectors
 * (columns of V, row-major). Returns non-zero when the QR iteration does not converge. */
int sq_eig6(const double A[36], double lam_re[6], double lam_im[6], double V_re[36], double V_im[36]);

#endif
