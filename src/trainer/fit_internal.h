/*
 * fit_internal.h - the setup fit's internal state, shared by fit.c and
 * fit_sil.c (silhouette landmarks). Not an interface: use fit.h.
 */
#ifndef FM_TRAINER_FIT_INTERNAL_H
#define FM_TRAINER_FIT_INTERNAL_H

#include "face/face.h"
#include "fm.h"

#define FMT_MAX_EXPR_FIT FM_MAX_EXPR
#define FMT_FIT_MAXVAR (FMT_MAX_EXPR_FIT + 7)
#define FMT_FIT_MAX_THREADS 8

struct fmt__scratch; /* per-thread work buffers (fit_par.c) */

typedef struct fmt__cam {
    double f, cx, cy;
} fmt__cam;

typedef struct fmt__shot {
    const float *lm2d;  /* L * 2 observed landmarks */
    int prior_known;
    double *astar;      /* ne: a* (0 when unknown) */
    double *a;          /* ne: current expression */
    double q[4], T[3];  /* current pose */
    fmf_landmark *lm;   /* L: current surface point of each landmark */
    double *gneu, *gid, *gex; /* generic bases at those points (see fit.c) */
    double *ub0;        /* L * 3: user neutral at those points */
} fmt__shot;

/* Silhouette candidates (fit_sil.c). */
typedef struct fmt__sil {
    int n_sil;          /* silhouette landmarks */
    int *sil_k;         /* n_sil landmark indices */
    int *cand_off;      /* n_sil + 1: CSR offsets into cand */
    int *cand;          /* local vertex indices */
    int n_loc;          /* local vertices (candidates and their triangles' corners) */
    int *loc_v;         /* n_loc global vertex ids */
    int n_ltri;
    int *ltri;          /* n_ltri * 3 local vertex indices */
    int n_edges;
    int *edge_v;        /* n_edges * 2 local vertices of each interior edge */
    int *edge_t;        /* n_edges * 2 its two local triangles */
    int *cedge_off;     /* n_sil + 1: CSR offsets into cedge */
    int *cedge;         /* candidate edges (both ends candidates) of each landmark */
    double *loc_ub0;    /* n_loc * 3: user neutral of the local vertices */
    float *loc_ex;      /* n_loc * n_expr * 3: their expression deltas, contiguous */
    double *pos;        /* n_loc * 3: work */
    unsigned char *front; /* n_ltri: work */
    int id_version;     /* identity the loc_ub0 was made for */
} fmt__sil;

typedef struct fmt__ctx {
    const fmf_face *face;
    int L, nid, ne, n_shots;
    fmt__shot *shots;
    double *wid;        /* nid identity weights */
    double *eshot;      /* n_shots per-shot energies (scratch of the parallel loops) */
    double *wbar;       /* nid: centre of the identity prior (0, or the tensor's neutral fit) */
    /* Bilinear core tensor mode (fit_tensor.c): nid = core_n_id. */
    int tensor, cex;
    double *u0, *du;    /* cex neutral weights; ne * cex (u_j - u0) */
    double *Mlm;        /* L * 3 * nid * cex: tensor slices at the model's landmarks */
    double *tscr;       /* scratch */
    double size_ref;    /* landmark spread of the model's neutral (the gauge) */
    int id_version;     /* bumped when wid changes */
    double lam_id, lam_e, lam_r;
    /* centre of the ridge lam_r on shots of unknown expression: 0, or with
     * ridge_to_mean the mean coefficients of those shots (updated by
     * fmt__update_ridge_centre) */
    int ridge_to_mean;
    double abar[FMT_MAX_EXPR_FIT];
    /* per-landmark offsets of the user's neutral (model cm), added to ub0 of the
     * non-silhouette landmarks (0 until the landmark-offset step runs) */
    double lm_off[FM_MAX_LANDMARKS * 3];
    /* work */
    double *J, *H, *H2, *g, *r, *P, *P2, *qpwork;
    fmt__sil sil;
    int n_workers;      /* threads of fmt__par_for (0 or 1: serial) */
    int worker;         /* in a worker's copy: its index (0 in the master) */
    struct fmt__scratch *scr;
} fmt__ctx;

/* Run fn(worker, i, arg) for every shot i, on the context's threads (each
 * with its own scratch; results independent of the thread count). */
/* With ridge_to_mean: abar = the mean expression of the shots of unknown
 * expression (the exact minimizer of the ridge over its centre). */
void fmt__update_ridge_centre(fmt__ctx *c);

typedef void (*fmt__shot_fn)(fmt__ctx *w, int i, void *arg);
void fmt__par_for(fmt__ctx *c, fmt__shot_fn fn, void *arg);
int fmt__workers_init(fmt__ctx *c, int n_threads);
void fmt__workers_free(fmt__ctx *c);
int fmt__default_threads(void);
/* fmt__shot_fn that refreshes a shot's bases (fmt__shot_update_ub0). */
void fmt__refresh_shot(fmt__ctx *w, int i, void *arg);
/* Bring the silhouette's identity-dependent local mesh up to date. */
void fmt__sil_prepare(fmt__ctx *c);

int fmt__ctx_alloc(fmt__ctx *c, const fmf_face *face, int n_shots);
void fmt__ctx_free(fmt__ctx *c);
void fmt__shot_set_point(const fmt__ctx *c, fmt__shot *s, int k, const fmf_landmark *lm);
void fmt__shot_update_ub0(const fmt__ctx *c, fmt__shot *s);
double fmt__shot_energy(const fmt__ctx *c, fmt__shot *s, const fmt__cam *cam);
double fmt__shot_solve(const fmt__ctx *c, fmt__shot *s, const fmt__cam *cam, int do_pose,
                       int do_expr, int iters);
void fmt__init_pose(const fmt__cam *cam, int L, const double *P, const float *lm, double q[4],
                    double T[3]);
void fmt__quat_to_mat_d(const double q[4], double m[9]);
/* The pose columns of one landmark's two Jacobian rows: j0[0..5], j1[0..5]
 * = d(u, v) / d(omega, T) for the rotated point rp = R p (a rotation
 * increment omega moves it by omega x rp; T moves it one for one) under the
 * projection Jacobian Jp (fmt__project_d's J). */
static inline void fmt__jac_pose(const double rp[3], const double Jp[6], double *j0, double *j1)
{
    /* d c / d omega_k = e_k x (R p) */
    double col[3][3] = {{0, -rp[2], rp[1]}, {rp[2], 0, -rp[0]}, {-rp[1], rp[0], 0}};
    for (int k = 0; k < 3; k++) {
        j0[k] = Jp[0] * col[k][0] + Jp[1] * col[k][1] + Jp[2] * col[k][2];
        j1[k] = Jp[3] * col[k][0] + Jp[4] * col[k][1] + Jp[5] * col[k][2];
        j0[3 + k] = Jp[k];
        j1[3 + k] = Jp[3 + k];
    }
}
/* The image-space derivative (*du, *dv) of a camera point moved along the
 * model-space direction d, under rotation R and the projection Jacobian Jp
 * (fmt__project_d's J): Jp * (R d). Every basis column of every fit's
 * Jacobian goes through here. */
static inline void fmt__jac_dir(const double R[9], const double Jp[6], const double d[3], double *du,
                                double *dv)
{
    double rd[3];
    for (int k = 0; k < 3; k++)
        rd[k] = R[3 * k] * d[0] + R[3 * k + 1] * d[1] + R[3 * k + 2] * d[2];
    *du = Jp[0] * rd[0] + Jp[1] * rd[1] + Jp[2] * rd[2];
    *dv = Jp[3] * rd[0] + Jp[4] * rd[1] + Jp[5] * rd[2];
}
void fmt__shot_points(const fmt__shot *s, int L, int ne, const double *a, double *P);
void fmt__project_d(const fmt__cam *cam, const double c[3], double uv[2], double J[6]);
/* Landmark point p of a shot under rotation R and translation T: the rotated
 * point rp = R p, the camera point cc = rp + T, the projection Jacobian Jp
 * (fmt__project_d's J) and the residual r[0..1] = projection - lm2d[0..1].
 * The first step of every fit's Jacobian row pair. */
static inline void fmt__posed_residual(const fmt__cam *cam, const double R[9], const double T[3],
                                       const double p[3], const float lm2d[2], double rp[3],
                                       double cc[3], double Jp[6], double r[2])
{
    double uv[2];
    for (int k = 0; k < 3; k++)
        rp[k] = R[3 * k] * p[0] + R[3 * k + 1] * p[1] + R[3 * k + 2] * p[2];
    for (int k = 0; k < 3; k++)
        cc[k] = rp[k] + T[k];
    fmt__project_d(cam, cc, uv, Jp);
    r[0] = uv[0] - lm2d[0];
    r[1] = uv[1] - lm2d[1];
}
void fmt__quat_rotate_by(double q[4], const double om[3]);
double fmt__shot_data_energy(const fmt__cam *cam, int L, const double *P, const double q[4],
                             const double T[3], const float *lm, double *res);
double fmt__shot_prior_energy(const fmt__ctx *c, const fmt__shot *s, const double *a);
double fmt__total_energy(fmt__ctx *c, const fmt__cam *cam);
/* Joint Levenberg-Marquardt on every unknown of Eq. 1 at once (identity,
 * focal when fit_focal, every shot's pose and expression), the per-shot
 * blocks eliminated by the Schur complement. Returns the energy. */
double fmt__joint_refine(fmt__ctx *c, fmt__cam *cam, int fit_focal, int use_sil, int iters,
                         double rel_tol, int verbose);
int fmt__chol_factor(int n, double *A);
void fmt__chol_solve_factored(int n, const double *A, double *b);
int fmt__chol_solve(int n, double *A, double *b);
int fmt__boxqp(int n, const double *H, const double *g, const double *lo, const double *hi,
               double *x, double *work);

/* Core tensor mode (fit_tensor.c). */
int fmt__tensor_init(fmt__ctx *c);
void fmt__tensor_refresh(const fmt__ctx *c, fmt__shot *s);
/* Fix the tensor's scale freedom (w and every T scaled together). */
void fmt__tensor_gauge(fmt__ctx *c);
/* b0 (3) and ex (ne * 3) of vertex v for the current identity. */
void fmt__tensor_vertex(const fmt__ctx *c, int v, double b0[3], double *ex);
void fmt__tensor_point(const fmt__ctx *c, const fmf_landmark *lm, const double *a, double out[3]);

/* Silhouettes: build the candidates (returns the number of silhouette
 * landmarks with candidates, 0 = sliding unavailable, -1 = out of memory);
 * re-select a shot's silhouette surface points for its current pose. */
int fmt__sil_init(fmt__ctx *c, float radius_cm);
void fmt__sil_update(fmt__ctx *c, fmt__shot *s, const fmt__cam *cam);
void fmt__sil_free(fmt__sil *sil);

#endif /* FM_TRAINER_FIT_INTERNAL_H */
