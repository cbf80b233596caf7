/*
 * procedural.c - the head libfm makes itself (fmf_face_synth).
 *
 * Geometry: the skin is the outer surface of a smooth signed-distance field
 * (cranium, mid-face, jaw, chin, malar eminences and zygomatic arches, brow
 * ridge, nose, alae, lips, neck; eye sockets and a mouth slot carved out;
 * eyelids as a thin shell on each eyeball), sampled by rays from the head centre through a latitude /
 * longitude grid whose rows and columns are dense over the face. The grid
 * has three slits (one row of duplicated vertices): the two eye fissures and
 * the mouth line. The eye slits are opened into almonds by moving the rows
 * around them apart and re-projecting onto the surface; the mouth slit stays
 * closed at rest and opens when the lower copies move with the jaw. Separate
 * meshes: two eyeballs (ellipsoids, sclera + iris + pupil) inside the lid
 * shells, and a curved mouth-interior sheet with teeth behind the lips.
 *
 * Identity modes and most expressions are smooth displacement fields with
 * compact support on the neutral vertices; blink / wide / squint re-run the
 * lid opening with other lid heights so closed lids follow the eyeball.
 * Every blendshape is stored as a delta from the neutral.
 *
 * The texture (512 x 512 RGB) is painted texel by texel from the neutral 3D
 * point each texel maps to, so features line up with the geometry and the
 * landmarks by construction. The seed only changes the texture's small
 * details (skin noise, spots, tint, iris colour); geometry and landmarks do
 * not depend on it. Everything uses double arithmetic on fixed inputs and a
 * private hash, so the same seed gives the same model bit for bit.
 *
 * Docs: docs/procedural-head.md.
 */
#include "procedural.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define PI 3.14159265358979323846

/* ---- mesh resolution ------------------------------------------------------ */
#define NU 90 /* grid columns (longitude); column NU/2 is the face's midline */
#define NR 64 /* grid rows (latitude), crown to neck */
#define EB_RINGS 10
#define EB_SPOKES 16
#define CUP_RING 5 /* the lid cups start at this eyeball ring (59 degrees from the front) */
#define CUP_FIRST (1 + (CUP_RING - 1) * EB_SPOKES)
#define CAV_NX 13
#define CAV_NY 12
#define CAV_HALF 4.4 /* half length of the mouth-interior sheet (a U in plan) */
#define CAV_ARCH 2.2 /* half width of its front arch */
#define TEX_W 512
#define TEX_H 512
#define TEX_HEAD_H 448 /* texel rows 0..447 hold the skin grid, 448..511 eyes and mouth */

/* ---- layout of the features (cm; +X = subject's left, +Y up, +Z forward) -- */
#define EYE_X 3.15     /* eyeball centre |x| (interpupillary distance 6.3) */
#define EYE_Z 7.35     /* eyeball centre z */
#define EB_RX 1.8      /* visible eyeball: an ellipsoid, wider than tall */
#define EB_RY 1.25
#define EB_RZ 1.25
#define LID 0.12       /* eyelid thickness over the eyeball */
#define EYE_IN 1.75    /* |x| of the inner eye corner (canthus) */
#define EYE_OUT 4.55   /* |x| of the outer corner */
#define LID_UP 0.47    /* upper lid height above the eye line at rest */
#define LID_LO 0.48    /* lower lid depth below it */
#define IRIS_R 0.58
#define PUPIL_R 0.25
#define Y_MOUTH (-6.6) /* mouth line (stomion) */
#define MOUTH_HALF 2.5 /* half the mouth width */
#define HINGE_Y (-2.2) /* jaw hinge axis (temporomandibular joint): parallel to X */
#define HINGE_Z (-0.3)
#define NECK_Y (-16.5) /* the neck stub is cut flat here */

/* ---- small vector helpers -------------------------------------------------- */
static double clampd(double v, double lo, double hi) { return v < lo ? lo : v > hi ? hi : v; }
static double smooth01(double t)
{
    t = clampd(t, 0.0, 1.0);
    return t * t * (3.0 - 2.0 * t);
}
/* smoothstep from e0 (0) to e1 (1); e1 < e0 allowed. */
static double sstep(double e0, double e1, double x) { return smooth01((x - e0) / (e1 - e0)); }
/* Compact bump: 1 at d = 0, 0 for d >= 1, smooth. */
static double fall(double d) { return d >= 1.0 ? 0.0 : (1.0 - d * d) * (1.0 - d * d); }
static double len3(const double v[3]) { return sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]); }
/* Ellipsoidal normalised distance of p from c with radii r. */
static double edist(const double p[3], double cx, double cy, double cz, double rx, double ry, double rz)
{
    double a = (p[0] - cx) / rx, b = (p[1] - cy) / ry, c = (p[2] - cz) / rz;
    return sqrt(a * a + b * b + c * c);
}
static double edist2(double x, double y, double cx, double cy, double rx, double ry)
{
    double a = (x - cx) / rx, b = (y - cy) / ry;
    return sqrt(a * a + b * b);
}

/* ---- signed distance field of the skin ------------------------------------ */
static double smin(double a, double b, double k)
{
    double h = k - fabs(a - b);
    if (h < 0.0)
        h = 0.0;
    h /= k;
    return (a < b ? a : b) - h * h * k * 0.25;
}
static double smax(double a, double b, double k) { return -smin(-a, -b, k); }

/* Approximate ellipsoid distance (exact on the surface, a good bound near it). */
static double sd_ell(double x, double y, double z, double cx, double cy, double cz, double rx,
                     double ry, double rz)
{
    double px = (x - cx) / rx, py = (y - cy) / ry, pz = (z - cz) / rz;
    double k0 = sqrt(px * px + py * py + pz * pz);
    double qx = px / rx, qy = py / ry, qz = pz / rz;
    double k1 = sqrt(qx * qx + qy * qy + qz * qz);
    if (k1 < 1e-12)
        return -(rx < ry ? (rx < rz ? rx : rz) : (ry < rz ? ry : rz));
    return k0 * (k0 - 1.0) / k1;
}
/* Capsule from a to b whose radius goes linearly from ra to rb. */
static double sd_cone(double x, double y, double z, const double a[3], const double b[3], double ra,
                      double rb)
{
    double ab[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
    double ap[3] = {x - a[0], y - a[1], z - a[2]};
    double l2 = ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2];
    double t = clampd((ap[0] * ab[0] + ap[1] * ab[1] + ap[2] * ab[2]) / l2, 0.0, 1.0);
    double d[3] = {ap[0] - t * ab[0], ap[1] - t * ab[1], ap[2] - t * ab[2]};
    return len3(d) - (ra + t * (rb - ra));
}

/* The ears' mid-plane: x (of the subject's left ear; mirrored for the right)
 * as a function of z, further out towards the back. */
#define EAR_Y (-1.0)
#define EAR_Z (-1.4)
static double ear_plane_x(double z) { return 7.05 - 0.26 * (z - EAR_Z); }

/* 1 on and near the ears, 0 away from them. */
static double ear_mask(const double *p)
{
    return fall(edist(p, (p[0] >= 0.0 ? 1.0 : -1.0) * ear_plane_x(p[2]), EAR_Y, EAR_Z, 1.1, 3.4, 1.9)) *
           sstep(6.2, 6.8, fabs(p[0]));
}

static double sdf_head(const double p[3])
{
    double x = p[0], y = p[1], z = p[2], ax = fabs(x);
    double d = sd_ell(x, y, z, 0, 2.8, -0.7, 7.3, 9.6, 9.7);              /* cranium */
    d = smin(d, sd_ell(x, y, z, 0, -2.6, 2.3, 6.0, 5.0, 6.6), 2.0);      /* mid-face */
    d = smin(d, sd_ell(ax, y, z, 4.3, -1.8, 5.5, 2.0, 1.3, 1.9), 1.6);   /* malar eminences */
    {
        static const double z0[3] = {5.4, -1.7, 4.0}, z1[3] = {6.3, -1.4, 0.3};
        d = smin(d, sd_cone(ax, y, z, z0, z1, 0.75, 0.65), 1.2); /* zygomatic arches */
    }
    {
        /* lower face: jaw mass and the mandible's borders, cut underneath by
         * a plane rising backwards from the chin (the submental floor) */
        static const double m0[3] = {1.2, -10.1, 6.6}, m1[3] = {4.6, -8.2, 0.8};
        double dl = sd_ell(x, y, z, 0, -6.7, 2.5, 5.4, 4.6, 6.0);
        dl = smin(dl, sd_cone(ax, y, z, m0, m1, 1.15, 1.0), 1.2);
        dl = smin(dl, sd_ell(x, y, z, 0, -9.9, 7.0, 2.2, 1.5, 1.6), 1.0); /* chin */
        double floor_y = -11.35 + 0.12 * (7.2 - z);
        dl = smax(dl, (floor_y - y) / 1.0072, 0.9);
        d = smin(d, dl, 2.4);
    }
    {
        static const double b0[3] = {0.0, 1.75, 8.25}, b1[3] = {4.7, 1.55, 6.6};
        d = smin(d, sd_cone(ax, y, z, b0, b1, 0.95, 0.85), 0.9); /* brow ridge */
    }
    {
        /* neck: a vertical cylinder with a rounded top inside the head, flaring
         * towards the shoulders, cut flat at NECK_Y */
        double dz = z + 1.5, dn, flare = y < -12.5 ? 0.22 * (-12.5 - y) : 0.0;
        if (y > -6.5)
            dn = sqrt(x * x + dz * dz + (y + 6.5) * (y + 6.5)) - 4.5;
        else
            dn = sqrt(x * x + dz * dz) - 4.5 - flare * flare;
        dn = dn > NECK_Y - y ? dn : NECK_Y - y;
        d = smin(d, dn, 1.0);
    }
    d = smax(d, -sd_ell(ax, y, z, 3.2, 0.2, 8.55, 1.95, 1.3, 1.45), 0.8); /* eye sockets */
    {
        static const double n0[3] = {0.0, 0.2, 7.85}, n1[3] = {0.0, -3.45, 10.3};
        d = smin(d, sd_cone(x, y, z, n0, n1, 0.55, 0.72), 0.6); /* nose */
    }
    d = smin(d, sd_ell(x, y, z, 0, -3.95, 9.65, 0.72, 0.5, 1.25), 0.45);        /* lobule, columella */
    d = smin(d, sd_ell(ax, y, z, 1.0, -3.9, 8.85, 0.62, 0.55, 0.75), 0.4);       /* alae */
    d = smax(d, -sd_ell(ax, y, z, 0.55, -4.45, 9.75, 0.3, 0.16, 0.42), 0.1);     /* nostrils */
    d = smin(d, sd_ell(x, y, z, 0, Y_MOUTH + 0.5, 8.5, 2.45, 0.72, 0.95), 0.5);  /* upper lip */
    d = smin(d, sd_ell(x, y, z, 0, Y_MOUTH - 0.52, 8.3, 2.2, 0.7, 0.9), 0.5);    /* lower lip */
    d = smax(d, -sd_ell(x, y, z, 0, Y_MOUTH, 6.6, 2.55, 0.09, 2.62), 0.08);      /* mouth slot */
    d = smax(d, -sd_ell(x, y, z, 0, -8.55, 9.1, 1.7, 0.45, 0.55), 0.4);          /* labiomental fold */
    d = smin(d, sd_ell(ax, y, z, EYE_X, 0, EYE_Z, EB_RX + LID, EB_RY + LID, EB_RZ + LID), 0.25);
    {
        /* ears: flat ovals standing out backwards from the side of the head,
         * with a hollow (the concha) on the outside */
        double xc = ear_plane_x(z);
        double de = sd_ell(ax, y, z, xc, EAR_Y, EAR_Z, 0.42, 3.0, 1.55);
        de = smax(de, -sd_ell(ax, y, z, xc + 0.42, EAR_Y - 0.3, EAR_Z + 0.25, 0.3, 1.05, 0.75), 0.2);
        d = smin(d, de, 0.7);
    }
    return d;
}

/* Outermost crossing of the skin along the ray from the origin through dir
 * (unit): march inwards from outside, then bisect. */
static void trace(const double dir[3], double out[3])
{
    double t = 26.0, t_out = 26.0, p[3];
    for (int it = 0; it < 400 && t > 0.2; it++) {
        p[0] = t * dir[0], p[1] = t * dir[1], p[2] = t * dir[2];
        double d = sdf_head(p);
        if (d < 0.0)
            break;
        t_out = t;
        t -= d * 0.8 > 0.02 ? d * 0.8 : 0.02;
    }
    double lo = t > 0.2 ? t : 0.2, hi = t_out;
    for (int it = 0; it < 30; it++) {
        double m = 0.5 * (lo + hi);
        p[0] = m * dir[0], p[1] = m * dir[1], p[2] = m * dir[2];
        if (sdf_head(p) < 0.0)
            lo = m;
        else
            hi = m;
    }
    double m = 0.5 * (lo + hi);
    out[0] = m * dir[0], out[1] = m * dir[1], out[2] = m * dir[2];
}

/* ---- topology ------------------------------------------------------------- */
enum { SLIT_EYE_R, SLIT_EYE_L, SLIT_MOUTH, N_SLITS };
enum { K_SKIN, K_EYE_R, K_EYE_L, K_CAVITY };

typedef struct lid_state {
    double blink, wide_up, wide_lo; /* blink 0..1; extra upper / lower opening (cm at the middle) */
} lid_state;

typedef struct synth {
    double theta[NU], phi[NR];
    int row_eye, row_mouth;
    int c0[N_SLITS], c1[N_SLITS]; /* slit end columns (shared corner vertices) */
    int dup[N_SLITS];             /* first lower-copy vertex of each slit */
    double corner_x[N_SLITS][2];  /* x of the two corners at rest (pass 1) */
    int n_grid, pole_top, pole_bot, n_skin;
    int eb_base[4], n_eb, n_cup; /* eyeballs 0 right, 1 left (n_eb vertices); lid cups 2, 3 (n_cup) */
    int cav_base;
    int n_verts, n_tris;
    int *vrow, *vcol; /* skin vertices: grid row and column (-1 for poles) */
    unsigned char *vlower, *vkind;
    double *p1;      /* pass-1 positions of the skin vertices */
    double cav_z;    /* front z of the mouth interior sheet */
    double mouth_z;  /* z of the mouth line at the midline */
} synth;

static const double cav_y[CAV_NY] = {0.9, 0.55, 0.25, 0.0, -0.25, -0.5, -0.7, -0.95, -1.25,
                                     -1.6, -2.0, -2.4};

/* Build the row and column angles from a density so the face gets most of
 * them. Column j has longitude theta (0 = facing +Z, increasing to +X); the
 * grid is mirror-symmetric: theta[NU/2 + k] = -theta[NU/2 - k]. */
static double col_density(double th)
{
    double a = fabs(th) * 180.0 / PI;
    double band = 1.0 - sstep(64.0, 80.0, a);
    double eye = exp(-0.5 * ((a - 21.0) / 9.0) * ((a - 21.0) / 9.0));
    double ear = exp(-0.5 * ((a - 101.0) / 8.0) * ((a - 101.0) / 8.0));
    return 1.0 + 4.0 * band + 2.0 * eye + 2.5 * ear;
}
static double row_density(double ph)
{
    double a = ph * 180.0 / PI;
    double band = sstep(28.0, 40.0, a) * (1.0 - sstep(150.0, 162.0, a));
    double eye = exp(-0.5 * ((a - 90.0) / 7.0) * ((a - 90.0) / 7.0));
    double mouth = exp(-0.5 * ((a - 126.0) / 6.0) * ((a - 126.0) / 6.0));
    return 1.0 + 3.0 * band + 2.5 * eye + 1.5 * mouth;
}

#define CDF_N 4096
static void invert_density(double (*dens)(double), double a, double b, int n, double *out)
{
    /* out[0..n-1] with out[0] = a, out[n-1] = b and equal density mass between */
    double cdf[CDF_N + 1];
    cdf[0] = 0.0;
    for (int k = 0; k < CDF_N; k++) {
        double x = a + (b - a) * (k + 0.5) / CDF_N;
        cdf[k + 1] = cdf[k] + dens(x);
    }
    int k = 0;
    for (int i = 0; i < n; i++) {
        double target = cdf[CDF_N] * i / (n - 1);
        while (k < CDF_N - 1 && cdf[k + 1] < target)
            k++;
        double f = (target - cdf[k]) / (cdf[k + 1] - cdf[k]);
        out[i] = a + (b - a) * (k + clampd(f, 0.0, 1.0)) / CDF_N;
    }
    out[0] = a;
    out[n - 1] = b;
}

static void grid_dir(const synth *s, int i, int j, double d[3])
{
    double sp = sin(s->phi[i]);
    d[0] = sp * sin(s->theta[j]);
    d[1] = cos(s->phi[i]);
    d[2] = sp * cos(s->theta[j]);
}

static int in_slit(const synth *s, int sl, int j) { return j > s->c0[sl] && j < s->c1[sl]; }

/* Vertex index of grid node (i, j) as seen from the quad below (lower = 1)
 * or above (lower = 0) the node's row. */
static int gv(const synth *s, int i, int j, int lower)
{
    j = ((j % NU) + NU) % NU;
    if (lower) {
        if (i == s->row_eye) {
            for (int sl = SLIT_EYE_R; sl <= SLIT_EYE_L; sl++)
                if (in_slit(s, sl, j))
                    return s->dup[sl] + (j - s->c0[sl] - 1);
        }
        if (i == s->row_mouth && in_slit(s, SLIT_MOUTH, j))
            return s->dup[SLIT_MOUTH] + (j - s->c0[SLIT_MOUTH] - 1);
    }
    return i * NU + j;
}

/* The column of row whose front vertex is nearest to x, among those with
 * |x| in [lo, hi]. */
static int nearest_col_x(const synth *s, int row, double x, double lo, double hi)
{
    int best = 0;
    double bd = 1e30;
    for (int j = 0; j < NU; j++) {
        const double *p = s->p1 + 3 * (row * NU + j);
        if (p[2] < 0.0 || fabs(p[0]) < lo || fabs(p[0]) > hi)
            continue;
        double dd = fabs(p[0] - x);
        if (dd < bd)
            bd = dd, best = j;
    }
    return best;
}

/* ---- the lid and mouth warps (pass 2) ---------------------------------------- */
static double lid_profile(double s) { return s <= 0.0 || s >= 1.0 ? 0.0 : sin(PI * s); }

/* Place the skin vertices for the given lid states (index 0 right eye,
 * 1 left eye) into pos (n_skin * 3 doubles). */
static void place_skin(const synth *s, const lid_state lid[2], double *pos)
{
    for (int v = 0; v < s->n_skin; v++) {
        const double *p = s->p1 + 3 * v;
        double *o = pos + 3 * v;
        o[0] = p[0], o[1] = p[1], o[2] = p[2];
        int row = s->vrow[v];
        if (row < 0 || p[2] < 2.0)
            continue;
        double dy = 0.0;
        /* eye fissures */
        int e = p[0] > 0.0 ? 1 : 0;
        double ax = fabs(p[0]);
        const double *cx = s->corner_x[SLIT_EYE_R + e];
        double xin = fabs(cx[e == 1 ? 0 : 1]), xout = fabs(cx[e == 1 ? 1 : 0]);
        double sx = (ax - xin) / (xout - xin);
        if (sx > 0.0 && sx < 1.0 && fabs(p[1]) < 1.6) {
            double prof = lid_profile(sx), sq = sin(PI * sx);
            const lid_state *L = &lid[e];
            double up = (1.0 - L->blink) * LID_UP * pow(prof, 0.85) - L->blink * 0.85 * LID_LO * prof +
                        L->wide_up * sq;
            double lo = (1.0 - 0.15 * L->blink) * LID_LO * pow(prof, 1.1) + L->wide_lo * sq;
            int upper = row < s->row_eye || (row == s->row_eye && !s->vlower[v]);
            if (upper) {
                double g = 1.0 - p[1] / 1.35;
                dy = g > 0.0 ? up * g * g : 0.0;
            } else {
                double g = 1.0 - (-p[1]) / 1.2;
                dy = g > 0.0 ? -lo * g * g : 0.0;
            }
        }
        /* mouth line: pull the slit row onto y = Y_MOUTH */
        int dr = row - s->row_mouth;
        if (dr > -6 && dr < 6 && ax < MOUTH_HALF + 2.5) {
            const double *ps = s->p1 + 3 * (s->row_mouth * NU + s->vcol[v]);
            double wl = 1.0 - sstep(MOUTH_HALF + 0.5, MOUTH_HALF + 2.5, ax);
            dy += (Y_MOUTH - ps[1]) * (1.0 - fabs((double)dr) / 6.0) * wl;
        }
        if (dy != 0.0) {
            double t[3] = {p[0], p[1] + dy, p[2]};
            double n = len3(t);
            t[0] /= n, t[1] /= n, t[2] /= n;
            trace(t, o);
        }
    }
}

/* ---- expressions and identity modes as displacement fields ------------------ */
static const char *const expr_names[] = {
    "jawOpen",       "eyeBlink_L",    "eyeBlink_R",     "mouthSmile_L",   "mouthSmile_R",
    "mouthFunnel",   "mouthPucker",   "browInnerUp",    "browDown_L",     "browDown_R",
    "browOuterUp_L", "browOuterUp_R", "cheekPuff",      "mouthFrown_L",   "mouthFrown_R",
    "eyeWide_L",     "eyeWide_R",     "mouthClose",     "jawLeft",        "jawRight",
    "jawForward",    "mouthLeft",     "mouthRight",     "eyeSquint_L",    "eyeSquint_R",
    "mouthStretch_L", "mouthStretch_R",
};
#define N_EXPR ((int)(sizeof expr_names / sizeof expr_names[0]))

enum {
    ID_FACE_WIDTH, ID_FACE_LENGTH, ID_NOSE_SIZE, ID_JAW_WIDTH, ID_EYE_SPACING, ID_LIP_FULLNESS,
    ID_NOSE_WIDTH, ID_CHIN, N_ID
};

/* Which side of the mouth line a skin vertex is on (1 upper, 0 lower). */
static int mouth_upper(const synth *s, int v, const double *p)
{
    if (s->vkind[v] == K_CAVITY)
        return p[1] > Y_MOUTH - 0.6;
    if (s->vrow[v] == s->row_mouth)
        return !s->vlower[v] && in_slit(s, SLIT_MOUTH, s->vcol[v]) ? 1 : (s->vlower[v] ? 0 : p[1] >= Y_MOUTH);
    return p[1] > Y_MOUTH;
}

/* Weight with which vertex v follows the lower jaw; soft widens the band
 * over the cheeks (sideways jaw motions shear the skin less sharply). */
static double jaw_weight_band(const synth *s, int v, const double *p, double soft)
{
    int kind = s->vkind[v];
    if (kind == K_EYE_L || kind == K_EYE_R)
        return 0.0;
    if (kind == K_CAVITY)
        return sstep(Y_MOUTH - 0.5, Y_MOUTH - 0.7, p[1]);
    double ax = fabs(p[0]), w;
    double xc = MOUTH_HALF;
    if (s->vrow[v] == s->row_mouth && in_slit(s, SLIT_MOUTH, s->vcol[v])) {
        w = s->vlower[v] ? 1.0 : 0.0;
    } else {
        double over = ax > xc ? ax - xc : 0.0;
        double yb = Y_MOUTH + over * 1.1;
        double band = 0.12 + soft * over;
        /* the rest of the mouth row counts as lying on the mouth line, so the
         * corners follow the jaw half-way */
        double py = s->vrow[v] == s->row_mouth ? Y_MOUTH : p[1];
        w = sstep(yb + band, yb - band, py);
    }
    w *= sstep(HINGE_Z - 1.0, HINGE_Z + 2.5, p[2]);
    w *= sstep(-14.5, -11.6, p[1]);
    return w;
}

static double jaw_weight(const synth *s, int v, const double *p) { return jaw_weight_band(s, v, p, 0.7); }

/* Rigid jaw motion (rotation about the hinge axis by ang radians, plus a
 * translation), scaled by weight w; delta into d. */
static void jaw_motion(const double *p, double w, double ang, const double tr[3], double d[3])
{
    double a = ang * w, c = cos(a), sn = sin(a);
    double y = p[1] - HINGE_Y, z = p[2] - HINGE_Z;
    /* positive angle opens: the chin (below and in front of the hinge) goes down */
    double ny = c * y + sn * z * -1.0, nz = sn * y + c * z;
    d[0] = w * tr[0];
    d[1] = ny - y + w * tr[1];
    d[2] = nz - z + w * tr[2];
}

#define JAW_OPEN_ANGLE 0.245 /* radians at jawOpen = 1 */

static void jaw_open_delta(const double *p, double w, double d[3])
{
    static const double tr[3] = {0.0, -0.1, 1.05}; /* the condyle glides forward */
    jaw_motion(p, w, JAW_OPEN_ANGLE, tr, d);
}

/* Front-of-face mask (features live at z > 4). */
static double front(const double *p) { return sstep(3.5, 6.0, p[2]); }

static double mouth_mask(const double *p)
{
    return fall(edist2(p[0], p[1], 0.0, Y_MOUTH, MOUTH_HALF + 1.0, 1.7)) * front(p);
}

/* Expression k's displacement of vertex v (neutral position p) into d. The
 * lid expressions (blink, wide, squint) are handled by place_skin. */
static void expr_field(const synth *s, int k, int v, const double *p, double d[3])
{
    const char *name = expr_names[k];
    d[0] = d[1] = d[2] = 0.0;
    int kind = s->vkind[v];
    int side = 0; /* +1: name ends _L (subject's left, +X), -1: _R */
    size_t nl = strlen(name);
    if (nl > 2 && name[nl - 2] == '_')
        side = name[nl - 1] == 'L' ? 1 : -1;
    double sx = side ? side : 1.0;
    double xs = p[0] * sx; /* x mirrored so the feature side is +X */
    double q[3] = {xs, p[1], p[2]};
    double xc = MOUTH_HALF;

    if (kind == K_EYE_L || kind == K_EYE_R)
        return;

    if (!strcmp(name, "jawOpen")) {
        jaw_open_delta(p, jaw_weight(s, v, p), d);
    } else if (!strcmp(name, "jawLeft") || !strcmp(name, "jawRight")) {
        double w = jaw_weight_band(s, v, p, 1.6) * (!strcmp(name, "jawLeft") ? 1.0 : -1.0);
        d[0] = 0.75 * w;
    } else if (!strcmp(name, "jawForward")) {
        d[2] = 0.6 * jaw_weight(s, v, p);
    } else if (!strcmp(name, "mouthClose")) {
        if (kind == K_CAVITY)
            return;
        /* Over an open jaw the lips meet: everything near the mouth ends up
         * following the jaw with weight 0.45 (upper lip down, lower lip up);
         * continuous wherever the jaw weight is. A plateau along x up to the
         * corners, so the whole mouth line closes. */
        double lw = (1.0 - sstep(xc, xc + 2.2, fabs(p[0]))) * fall(fabs(p[1] - Y_MOUTH) / 1.5) * front(p);
        double j[3], k2 = lw * (0.45 - jaw_weight(s, v, p));
        jaw_open_delta(p, 1.0, j);
        d[0] = k2 * j[0], d[1] = k2 * j[1], d[2] = k2 * j[2];
    } else if (!strncmp(name, "mouthSmile", 10)) {
        double w = fall(edist(q, xc, Y_MOUTH, 0, 2.6, 2.2, 1e9)) * front(p);
        double wc = fall(edist(q, 3.3, -4.3, 0, 1.9, 1.5, 1e9)) * front(p);
        d[0] = sx * (0.45 * w + 0.1 * wc), d[1] = 0.65 * w + 0.35 * wc, d[2] = -0.25 * w + 0.25 * wc;
    } else if (!strncmp(name, "mouthFrown", 10)) {
        double w = fall(edist(q, xc, Y_MOUTH, 0, 2.2, 2.0, 1e9)) * front(p);
        d[0] = sx * 0.1 * w, d[1] = -0.55 * w, d[2] = -0.05 * w;
    } else if (!strncmp(name, "mouthStretch", 12)) {
        double w = fall(edist(q, xc, Y_MOUTH, 0, 2.4, 2.1, 1e9)) * front(p);
        d[0] = sx * 0.5 * w, d[1] = -0.25 * w, d[2] = -0.2 * w;
    } else if (!strcmp(name, "mouthFunnel") || !strcmp(name, "mouthPucker")) {
        if (kind == K_CAVITY)
            return;
        int funnel = name[5] == 'F';
        double wx = (1.0 - sstep(xc - 0.3, xc + 1.8, fabs(p[0]))) * front(p);
        double vy = fall(fabs(p[1] - Y_MOUTH) / 1.7);
        double m = wx * vy;
        double open = 1.0 - (p[0] / xc) * (p[0] / xc);
        open = open > 0.0 ? open : 0.0;
        int up = mouth_upper(s, v, p);
        d[0] = -(funnel ? 0.2 : 0.32) * p[0] * m;
        if (funnel)
            d[1] = (up ? 0.2 : -0.28) * open * m;
        else
            d[1] = (up ? -0.04 : 0.1) * open * m;
        d[2] = (funnel ? 0.55 : 0.8) * m * fall(fabs(p[0]) / (xc + 1.8));
    } else if (!strcmp(name, "mouthLeft") || !strcmp(name, "mouthRight")) {
        double m = mouth_mask(p) * (name[5] == 'L' ? 1.0 : -1.0);
        d[0] = 0.6 * m;
    } else if (!strncmp(name, "browInnerUp", 11)) {
        if (p[2] < 3.0)
            return;
        double w = 0.0;
        for (int e = -1; e <= 1; e += 2) {
            double dy = p[1] - 1.9;
            double r = edist2(p[0], p[1], e * 1.6, 1.9, 1.9, dy > 0 ? 3.2 : 1.3);
            w += fall(r);
        }
        w = (w > 1.0 ? 1.0 : w) * front(p);
        d[1] = 0.6 * w, d[2] = 0.05 * w;
    } else if (!strncmp(name, "browOuterUp", 11)) {
        double dy = p[1] - 2.0;
        double w = fall(edist2(xs, p[1], 4.7, 1.9, 2.1, dy > 0 ? 3.2 : 1.3)) * sstep(2.0, 4.0, p[2]);
        d[1] = 0.6 * w;
    } else if (!strncmp(name, "browDown", 8)) {
        double dy = p[1] - 1.9;
        double w = fall(edist2(xs, p[1], 2.9, 1.9, 2.3, dy > 0 ? 2.6 : 1.05)) * front(p);
        d[0] = -sx * 0.2 * w, d[1] = -0.45 * w, d[2] = 0.05 * w;
    } else if (!strcmp(name, "cheekPuff")) {
        if (kind == K_CAVITY)
            return;
        double sg = p[0] >= 0.0 ? 1.0 : -1.0;
        double w = fall(edist(p, sg * 4.1, -5.3, 5.6, 2.8, 2.5, 3.6));
        double m = mouth_mask(p);
        d[0] = sg * 0.6 * w, d[2] = 0.4 * w + 0.15 * m;
    }
}

/* Identity mode k's displacement of vertex v (neutral position p). */
static void id_field(const synth *s, int k, int v, const double *p, double d[3])
{
    int kind = s->vkind[v];
    d[0] = d[1] = d[2] = 0.0;
    switch (k) {
    case ID_FACE_WIDTH:
        d[0] = 0.045 * p[0];
        break;
    case ID_FACE_LENGTH:
        if (p[1] < 0.0)
            d[1] = 0.05 * p[1];
        break;
    case ID_NOSE_SIZE: {
        double w = fall(edist(p, 0, -2.2, 9.6, 2.0, 3.3, 2.6));
        if (kind != K_SKIN)
            w = 0.0;
        d[0] = 0.0, d[1] = 0.12 * (p[1] + 1.5) * w, d[2] = 0.12 * (p[2] - 8.2) * w;
        break;
    }
    case ID_NOSE_WIDTH: {
        double r = edist(p, 0, -3.4, 9.2, 2.2, 1.7, 2.2);
        double w = r < 0.6 ? 1.0 : fall((r - 0.6) / 0.8);
        if (kind != K_SKIN)
            w = 0.0;
        d[0] = 0.14 * p[0] * w;
        break;
    }
    case ID_JAW_WIDTH:
        d[0] = 0.07 * p[0] * sstep(-3.0, -8.0, p[1]) * sstep(-15.0, -12.0, p[1]);
        break;
    case ID_EYE_SPACING: {
        double sg = p[0] >= 0.0 ? 1.0 : -1.0;
        double w;
        if (kind == K_EYE_L || kind == K_EYE_R)
            w = 1.0;
        else {
            double r = edist(p, sg * EYE_X, 0.0, EYE_Z, 1.0, 1.0, 1.0);
            w = r < 1.7 ? 1.0 : fall((r - 1.7) / 1.6);
        }
        d[0] = sg * 0.17 * w;
        break;
    }
    case ID_LIP_FULLNESS: {
        double m = fall(edist2(p[0], p[1], 0.0, Y_MOUTH, MOUTH_HALF + 0.8, 1.5)) * front(p);
        if (kind == K_CAVITY)
            m = 0.0;
        d[1] = 0.15 * (p[1] - Y_MOUTH) * m;
        d[2] = 0.18 * m;
        break;
    }
    case ID_CHIN: {
        double w = fall(edist(p, 0, -10.0, 8.0, 3.0, 2.3, 3.0));
        if (kind == K_CAVITY)
            w = 0.0;
        d[2] = 0.35 * w, d[1] = -0.1 * w;
        break;
    }
    default:
        break;
    }
}

/* ---- building -------------------------------------------------------------- */
static void synth_free(synth *s)
{
    free(s->vrow), free(s->vcol), free(s->vlower), free(s->vkind), free(s->p1);
    memset(s, 0, sizeof *s);
}

static int synth_topology(synth *s)
{
    /* columns: mirror-symmetric about the midline */
    double half[NU / 2 + 1];
    invert_density(col_density, 0.0, PI, NU / 2 + 1, half);
    for (int k = 0; k <= NU / 2; k++) {
        if (NU / 2 + k < NU)
            s->theta[NU / 2 + k] = half[k];
        s->theta[NU / 2 - k] = -half[k];
    }
    invert_density(row_density, 0.05, PI - 0.1, NR, s->phi);
    /* one row exactly on the eye line (phi = 90 deg) and one through the mouth */
    double phm = atan2(9.0, Y_MOUTH); /* polar angle of the stomion */
    int re = 0, rm = 0;
    for (int i = 0; i < NR; i++) {
        if (fabs(s->phi[i] - PI / 2) < fabs(s->phi[re] - PI / 2))
            re = i;
        if (fabs(s->phi[i] - phm) < fabs(s->phi[rm] - phm))
            rm = i;
    }
    s->phi[re] = PI / 2;
    s->phi[rm] = phm;
    s->row_eye = re, s->row_mouth = rm;

    s->n_grid = NR * NU;
    s->pole_top = s->n_grid, s->pole_bot = s->n_grid + 1;
    int n_base = s->n_grid + 2;
    s->p1 = malloc(sizeof(double) * 3 * (size_t)(n_base + 3 * NU));
    if (!s->p1)
        return 0;
    for (int i = 0; i < NR; i++)
        for (int j = 0; j < NU; j++) {
            double d[3];
            grid_dir(s, i, j, d);
            trace(d, s->p1 + 3 * (i * NU + j));
        }
    {
        static const double up[3] = {0, 1, 0}, down[3] = {0, -1, 0};
        trace(up, s->p1 + 3 * s->pole_top);
        trace(down, s->p1 + 3 * s->pole_bot);
    }
    /* slit corners */
    /* eye corners well inside the eyeball's width, so that no line of sight
     * through the fissure passes beside the eyeball */
    double e_lo = EYE_X - EB_RX + 0.25, e_hi = EYE_X + EB_RX - 0.2;
    s->c0[SLIT_EYE_R] = nearest_col_x(s, re, -EYE_OUT, e_lo, e_hi);
    s->c1[SLIT_EYE_R] = nearest_col_x(s, re, -EYE_IN, e_lo, e_hi);
    s->c0[SLIT_EYE_L] = nearest_col_x(s, re, EYE_IN, e_lo, e_hi);
    s->c1[SLIT_EYE_L] = nearest_col_x(s, re, EYE_OUT, e_lo, e_hi);
    s->c0[SLIT_MOUTH] = nearest_col_x(s, rm, -MOUTH_HALF, 0.0, 1e9);
    s->c1[SLIT_MOUTH] = nearest_col_x(s, rm, MOUTH_HALF, 0.0, 1e9);
    int n_dup = 0;
    for (int sl = 0; sl < N_SLITS; sl++) {
        int row = sl == SLIT_MOUTH ? rm : re;
        s->dup[sl] = n_base + n_dup;
        n_dup += s->c1[sl] - s->c0[sl] - 1;
        s->corner_x[sl][0] = s->p1[3 * (row * NU + s->c0[sl])];
        s->corner_x[sl][1] = s->p1[3 * (row * NU + s->c1[sl])];
    }
    s->n_skin = n_base + n_dup;
    s->n_eb = 2 + (EB_RINGS - 1) * EB_SPOKES;
    s->n_cup = s->n_eb - CUP_FIRST;
    s->eb_base[0] = s->n_skin;
    s->eb_base[1] = s->n_skin + s->n_eb;
    s->eb_base[2] = s->n_skin + 2 * s->n_eb;
    s->eb_base[3] = s->eb_base[2] + s->n_cup;
    s->cav_base = s->eb_base[3] + s->n_cup;
    s->n_verts = s->cav_base + 2 * CAV_NX * CAV_NY; /* front layer, then back layer */
    s->n_tris = 2 * (NR - 1) * NU + 2 * NU + 2 * (EB_SPOKES * 2 + (EB_RINGS - 2) * EB_SPOKES * 2) +
                2 * (2 * (EB_RINGS - CUP_RING) - 1) * EB_SPOKES +
                4 * (CAV_NX - 1) * (CAV_NY - 1);

    s->vrow = malloc(sizeof(int) * (size_t)s->n_verts);
    s->vcol = malloc(sizeof(int) * (size_t)s->n_verts);
    s->vlower = calloc((size_t)s->n_verts, 1);
    s->vkind = calloc((size_t)s->n_verts, 1);
    if (!s->vrow || !s->vcol || !s->vlower || !s->vkind)
        return 0;
    for (int v = 0; v < s->n_verts; v++)
        s->vrow[v] = -1, s->vcol[v] = -1;
    for (int i = 0; i < NR; i++)
        for (int j = 0; j < NU; j++)
            s->vrow[i * NU + j] = i, s->vcol[i * NU + j] = j;
    for (int sl = 0; sl < N_SLITS; sl++) {
        int row = sl == SLIT_MOUTH ? rm : re;
        for (int j = s->c0[sl] + 1; j < s->c1[sl]; j++) {
            int v = s->dup[sl] + (j - s->c0[sl] - 1);
            s->vrow[v] = row, s->vcol[v] = j, s->vlower[v] = 1;
            memcpy(s->p1 + 3 * v, s->p1 + 3 * (row * NU + j), 3 * sizeof(double));
        }
    }
    for (int e = 0; e < 4; e++)
        for (int k = 0; k < (e < 2 ? s->n_eb : s->n_cup); k++)
            s->vkind[s->eb_base[e] + k] = (unsigned char)(e & 1 ? K_EYE_L : K_EYE_R);
    for (int k = 0; k < 2 * CAV_NX * CAV_NY; k++)
        s->vkind[s->cav_base + k] = K_CAVITY;
    return 1;
}

/* Eyeball vertex k of eye e: front pole, rings, back pole. Fills the unit
 * sphere direction (front pole at +Z). */
static void eb_dir(int k, double u[3], double *alpha, double *beta)
{
    double a, b = 0.0;
    if (k == 0)
        a = 0.0;
    else if (k == 1 + (EB_RINGS - 1) * EB_SPOKES)
        a = PI;
    else {
        int ring = 1 + (k - 1) / EB_SPOKES, sp = (k - 1) % EB_SPOKES;
        a = PI * ring / EB_RINGS;
        /* denser near the front, where the iris is */
        a = PI * pow((double)ring / EB_RINGS, 1.6);
        b = 2.0 * PI * sp / EB_SPOKES;
    }
    u[0] = sin(a) * cos(b), u[1] = sin(a) * sin(b), u[2] = cos(a);
    if (alpha)
        *alpha = a;
    if (beta)
        *beta = b;
}

/* Vertex index of eyeball-mesh vertex k (numbered as in eb_dir) of mesh e:
 * the eyeballs hold all of them, the lid cups only rings CUP_RING on. */
static int eb_vertex(const synth *s, int e, int k) { return s->eb_base[e] + (e < 2 ? k : k - CUP_FIRST); }

/* All vertex positions for the given lid states (nv * 3 doubles). */
static void place_all(const synth *s, const lid_state lid[2], double *pos)
{
    place_skin(s, lid, pos);
    for (int e = 0; e < 4; e++) {
        /* e >= 2: a cup lining the lid shell from behind the eye corners
         * back, just under the skin: what a grazing look past the eyeball at
         * an eye corner meets (it never covers the part of the eyeball that
         * shows in the fissure) */
        double sg = e & 1 ? 1.0 : -1.0, back = e >= 2 ? 1.0 : 0.0;
        double cx = sg * EYE_X, in = (LID - 0.02) * back;
        double rx = EB_RX + in, ry = EB_RY + in, rz = EB_RZ + in;
        for (int k = e < 2 ? 0 : CUP_FIRST; k < s->n_eb; k++) {
            double u[3];
            eb_dir(k, u, NULL, NULL);
            double *o = pos + 3 * eb_vertex(s, e, k);
            o[0] = cx + rx * u[0], o[1] = ry * u[1], o[2] = EYE_Z + rz * u[2];
        }
    }
    for (int iy = 0; iy < CAV_NY; iy++)
        for (int ix = 0; ix < CAV_NX; ix++) {
            /* a U in plan: the dental arch in front, then walls going back
             * (the insides of the cheeks), so oblique looks into an open
             * mouth meet a surface */
            double u = -CAV_HALF + 2.0 * CAV_HALF * ix / (CAV_NX - 1), yr = cav_y[iy];
            double au = fabs(u), x = u, z = -0.33 * u * u;
            if (au > CAV_ARCH) {
                x = (u > 0.0 ? 1.0 : -1.0) * (CAV_ARCH + 0.3 * (au - CAV_ARCH));
                z = -0.33 * CAV_ARCH * CAV_ARCH - 1.6 * (au - CAV_ARCH);
            }
            double low = -yr - 0.5 > 0.0 ? -yr - 0.5 : 0.0; /* recede under the lower lip */
            double *o = pos + 3 * (s->cav_base + iy * CAV_NX + ix);
            o[0] = x, o[1] = Y_MOUTH + yr, o[2] = s->cav_z + z - 1.0 * low * low;
            /* a back layer facing the other way, so that looking across the
             * mouth at the far side of the arch meets a surface too */
            double *b = o + 3 * CAV_NX * CAV_NY;
            b[0] = o[0], b[1] = o[1], b[2] = o[2] - 0.04;
        }
}

static void put_tri(int32_t *t, float *uv, int *n, int a, int b, int c, const float ua[2],
                    const float ub[2], const float uc[2])
{
    t[3 * *n] = a, t[3 * *n + 1] = b, t[3 * *n + 2] = c;
    memcpy(uv + 6 * *n, ua, 2 * sizeof(float));
    memcpy(uv + 6 * *n + 2, ub, 2 * sizeof(float));
    memcpy(uv + 6 * *n + 4, uc, 2 * sizeof(float));
    (*n)++;
}

static float tex_row_of_grid(int i) { return 2.0f + (float)(TEX_HEAD_H - 4) * (float)i / (float)(NR - 1); }

static void grid_uv(int i, int j, float uv[2])
{
    uv[0] = (float)j / (float)NU;
    uv[1] = 1.0f - tex_row_of_grid(i) / (float)TEX_H;
}

#define EB_TEX_CX 32.0
#define EB_TEX_CY 480.0
#define EB_TEX_R 31.0
#define BACK_TEX_X 288.0 /* texel centre of the lid insides' colour */
#define BACK_TEX_Y 480.0
static void eb_uv(double alpha, double beta, float uv[2])
{
    double rho = sqrt(alpha / PI) * EB_TEX_R;
    uv[0] = (float)((EB_TEX_CX + rho * cos(beta)) / TEX_W);
    uv[1] = (float)(1.0 - (EB_TEX_CY - rho * sin(beta)) / TEX_H);
}
static void cav_uv(int ix, int iy, float uv[2])
{
    uv[0] = (float)((128.0 + 0.5 + 126.0 * ix / (CAV_NX - 1)) / TEX_W);
    uv[1] = (float)(1.0 - (448.0 + 0.5 + 62.0 * iy / (CAV_NY - 1)) / TEX_H);
}

static int build_tris(const synth *s, fmf_face *f)
{
    f->tris = malloc(sizeof(int32_t) * 3 * (size_t)s->n_tris);
    f->tri_uv = malloc(sizeof(float) * 6 * (size_t)s->n_tris);
    if (!f->tris || !f->tri_uv)
        return 0;
    int n = 0;
    float a[2], b[2], c[2], d[2];
    for (int i = 0; i + 1 < NR; i++)
        for (int j = 0; j < NU; j++) {
            int tl = gv(s, i, j, 1), tr = gv(s, i, j + 1, 1);
            int bl = gv(s, i + 1, j, 0), br = gv(s, i + 1, j + 1, 0);
            grid_uv(i, j, a), grid_uv(i, j + 1, b), grid_uv(i + 1, j, c), grid_uv(i + 1, j + 1, d);
            if (j >= NU / 2) {
                put_tri(f->tris, f->tri_uv, &n, tl, bl, br, a, c, d);
                put_tri(f->tris, f->tri_uv, &n, tl, br, tr, a, d, b);
            } else { /* the mirror image of the other side's diagonal */
                put_tri(f->tris, f->tri_uv, &n, tl, bl, tr, a, c, b);
                put_tri(f->tris, f->tri_uv, &n, tr, bl, br, b, c, d);
            }
        }
    for (int j = 0; j < NU; j++) {
        float pu[2] = {((float)j + 0.5f) / (float)NU, 1.0f - 0.5f / (float)TEX_H};
        grid_uv(0, j, a), grid_uv(0, j + 1, b);
        put_tri(f->tris, f->tri_uv, &n, s->pole_top, gv(s, 0, j, 0), gv(s, 0, j + 1, 0), pu, a, b);
        float pb[2] = {((float)j + 0.5f) / (float)NU, 1.0f - ((float)TEX_HEAD_H - 0.5f) / (float)TEX_H};
        grid_uv(NR - 1, j, a), grid_uv(NR - 1, j + 1, b);
        put_tri(f->tris, f->tri_uv, &n, s->pole_bot, gv(s, NR - 1, j + 1, 1), gv(s, NR - 1, j, 1), pb, b,
                a);
    }
    for (int e = 0; e < 4; e++) {
        int back = 1 + (EB_RINGS - 1) * EB_SPOKES;
        for (int r = e < 2 ? 0 : CUP_RING; r < EB_RINGS; r++)
            for (int m = 0; m < EB_SPOKES; m++) {
                int m1 = (m + 1) % EB_SPOKES;
                double b0 = 2.0 * PI * m / EB_SPOKES, b1 = 2.0 * PI * (m + 1) / EB_SPOKES;
                double a0 = PI * pow((double)r / EB_RINGS, 1.6), a1 = PI * pow((double)(r + 1) / EB_RINGS, 1.6);
                int v00 = eb_vertex(s, e, r == 0 ? 0 : 1 + (r - 1) * EB_SPOKES + m);
                int v01 = eb_vertex(s, e, r == 0 ? 0 : 1 + (r - 1) * EB_SPOKES + m1);
                int v10 = eb_vertex(s, e, r == EB_RINGS - 1 ? back : 1 + r * EB_SPOKES + m);
                int v11 = eb_vertex(s, e, r == EB_RINGS - 1 ? back : 1 + r * EB_SPOKES + m1);
                float u00[2], u01[2], u10[2], u11[2];
                eb_uv(a0, r == 0 ? 0.5 * (b0 + b1) : b0, u00);
                eb_uv(a0, r == 0 ? 0.5 * (b0 + b1) : b1, u01);
                eb_uv(a1, r == EB_RINGS - 1 ? 0.5 * (b0 + b1) : b0, u10);
                eb_uv(a1, r == EB_RINGS - 1 ? 0.5 * (b0 + b1) : b1, u11);
                if (e >= 2) { /* lid cups: one flesh-coloured patch */
                    static const float flesh[2] = {(float)(BACK_TEX_X / TEX_W), (float)(1.0 - BACK_TEX_Y / TEX_H)};
                    memcpy(u00, flesh, sizeof flesh), memcpy(u01, flesh, sizeof flesh);
                    memcpy(u10, flesh, sizeof flesh), memcpy(u11, flesh, sizeof flesh);
                }
                /* seen from outside at the front pole, beta increases
                 * counter-clockwise; the lid cups are wound the other way (seen from inside) */
                if (r > 0) {
                    if (e < 2)
                        put_tri(f->tris, f->tri_uv, &n, v00, v10, v01, u00, u10, u01);
                    else
                        put_tri(f->tris, f->tri_uv, &n, v00, v01, v10, u00, u01, u10);
                }
                if (r < EB_RINGS - 1) {
                    if (e < 2)
                        put_tri(f->tris, f->tri_uv, &n, v01, v10, v11, u01, u10, u11);
                    else
                        put_tri(f->tris, f->tri_uv, &n, v01, v11, v10, u01, u11, u10);
                }
            }
    }
    for (int iy = 0; iy + 1 < CAV_NY; iy++)
        for (int ix = 0; ix + 1 < CAV_NX; ix++) {
            int tl = s->cav_base + iy * CAV_NX + ix, tr = tl + 1;
            int bl = tl + CAV_NX, br = bl + 1;
            cav_uv(ix, iy, a), cav_uv(ix + 1, iy, b), cav_uv(ix, iy + 1, c), cav_uv(ix + 1, iy + 1, d);
            int o = CAV_NX * CAV_NY; /* the back layer: the same quads, reversed */
            if (ix >= (CAV_NX - 1) / 2) {
                put_tri(f->tris, f->tri_uv, &n, tl, bl, br, a, c, d);
                put_tri(f->tris, f->tri_uv, &n, tl, br, tr, a, d, b);
                put_tri(f->tris, f->tri_uv, &n, tl + o, br + o, bl + o, a, d, c);
                put_tri(f->tris, f->tri_uv, &n, tl + o, tr + o, br + o, a, b, d);
            } else { /* the mirror image of the other side's diagonal */
                put_tri(f->tris, f->tri_uv, &n, tl, bl, tr, a, c, b);
                put_tri(f->tris, f->tri_uv, &n, tr, bl, br, b, c, d);
                put_tri(f->tris, f->tri_uv, &n, tl + o, tr + o, bl + o, a, b, c);
                put_tri(f->tris, f->tri_uv, &n, tr + o, br + o, bl + o, b, d, c);
            }
        }
    f->n_tris = n;
    return 1;
}

/* ---- landmarks -------------------------------------------------------------- */

/* Heights of the upper and lower vermilion (red lip) borders above and below
 * the mouth line at x: a cupid's bow on top, a fuller lower lip. */
static void lip_heights(double x, double *hu, double *hl)
{
    double ax = fabs(x), t = ax / MOUTH_HALF;
    if (t >= 1.0) {
        *hu = *hl = 0.0;
        return;
    }
    *hu = 0.82 * (1.0 - pow(t, 2.2)) + 0.12 * exp(-((ax - 0.55) / 0.3) * ((ax - 0.55) / 0.3)) -
          0.1 * exp(-(x / 0.25) * (x / 0.25));
    *hl = pow(1.0 - t * t, 0.7);
}

/* Eyebrow centre line, t = 0 at the inner end, 1 at the outer end (x >= 0). */
static void brow_curve(double t, double *x, double *y)
{
    *x = 1.45 + 3.85 * t;
    *y = 1.75 + 0.6 * sin(PI * pow(t, 0.75)) - 0.15 * t;
}

/* The skin point seen at frontal position (x, y): the frontmost front-facing
 * grid triangle containing (x, y), as a barycentric landmark. side: -1 any,
 * 1 / 0 only triangles above / below the mouth line. Returns 0 if none. */
static int visible_point(const fmf_face *f, const double *pos, double x, double y, int side,
                         fmf_landmark *out)
{
    int n_grid_tris = 2 * (NR - 1) * NU, found = 0;
    double bz = -1e30;
    for (int t = 0; t < n_grid_tris; t++) {
        const int32_t *ix = f->tris + 3 * t;
        const double *a = pos + 3 * ix[0], *b = pos + 3 * ix[1], *c = pos + 3 * ix[2];
        if (a[2] < 3.0 || b[2] < 3.0 || c[2] < 3.0)
            continue;
        double area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
        if (area <= 1e-9)
            continue; /* seen edge-on or from behind */
        double w1 = ((x - a[0]) * (c[1] - a[1]) - (y - a[1]) * (c[0] - a[0])) / area;
        double w2 = ((b[0] - a[0]) * (y - a[1]) - (b[1] - a[1]) * (x - a[0])) / area;
        double w0 = 1.0 - w1 - w2;
        if (w0 < 0.0 || w1 < 0.0 || w2 < 0.0)
            continue;
        if (side >= 0 && ((a[1] + b[1] + c[1]) / 3.0 > Y_MOUTH) != side)
            continue;
        double z = w0 * a[2] + w1 * b[2] + w2 * c[2];
        if (z > bz) {
            bz = z, found = 1;
            for (int q = 0; q < 3; q++)
                out->v[q] = ix[q];
            out->w[1] = (float)w1, out->w[2] = (float)w2;
            out->w[0] = 1.0f - out->w[1] - out->w[2];
            if (out->w[0] < 0.0f) /* float rounding on an edge */
                out->w[0] = 0.0f, out->w[1] = 1.0f - out->w[2];
        }
    }
    return found;
}

static void vertex_normals(const fmf_face *f, const double *pos, double *nrm)
{
    memset(nrm, 0, sizeof(double) * 3 * (size_t)f->n_verts);
    for (int t = 0; t < f->n_tris; t++) {
        const int32_t *ix = f->tris + 3 * t;
        const double *a = pos + 3 * ix[0], *b = pos + 3 * ix[1], *c = pos + 3 * ix[2];
        double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]}, w[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
        double n[3] = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]};
        for (int k = 0; k < 3; k++)
            for (int q = 0; q < 3; q++)
                nrm[3 * ix[k] + q] += n[q];
    }
    for (int v = 0; v < f->n_verts; v++) {
        double l = len3(nrm + 3 * v);
        if (l > 0.0)
            nrm[3 * v] /= l, nrm[3 * v + 1] /= l, nrm[3 * v + 2] /= l;
    }
}

/* Mirror image (x -> -x) of a grid vertex: the grid is symmetric. */
static int mirror_grid(int v) { return (v / NU) * NU + (NU - v % NU) % NU; }

/* Jaw contour (landmarks 0..16): the frontal occluding contour of the lower
 * face. The subject's right half is traced from y = -0.5 down to the chin on
 * the midline, sampled at 9 equal arc-length steps (0..8), and mirrored onto
 * the left (9..16). */
#define CONTOUR_N 161
static int contour_vertex(const synth *s, const double *pos, const double *nrm, double ang, int midline)
{
    double cy = -3.0, ca = cos(ang), sa = sin(ang);
    int best = -1;
    double br = -1.0;
    for (int v = 0; v < s->n_grid; v++) {
        const double *p = pos + 3 * v, *n = nrm + 3 * v;
        if (midline && v % NU != NU / 2)
            continue;
        if (fabs(n[2]) > 0.3 || p[1] > 0.0 || p[1] < -12.8)
            continue;
        if (p[1] > -5.0 ? p[2] < -2.5 : p[2] < 0.5)
            continue;
        if (fabs(p[0]) < 5.6 && p[1] > -3.0)
            continue; /* eye sockets, nose */
        if (ear_mask(p) > 0.0)
            continue; /* the face's outline passes in front of the ears */
        double dx = p[0], dy = p[1] - cy;
        double r = dx * ca + dy * sa, perp = -dx * sa + dy * ca;
        if (r <= 0.0 || (!midline && fabs(perp) > 0.025 * r + 0.05))
            continue;
        if (r > br)
            br = r, best = v;
    }
    return best;
}

static int jaw_contour(const synth *s, const double *pos, const double *nrm, int out[17])
{
    int poly[CONTOUR_N + 1], np = 0;
    for (int a = 0; a < CONTOUR_N; a++) {
        double ang = (150.0 + 120.0 * a / CONTOUR_N) * PI / 180.0;
        int v = contour_vertex(s, pos, nrm, ang, 0);
        if (v >= 0 && v % NU < NU / 2 && (np == 0 || poly[np - 1] != v))
            poly[np++] = v;
    }
    int chin = contour_vertex(s, pos, nrm, 1.5 * PI, 1);
    if (chin < 0)
        return 0;
    if (np > 0 && poly[np - 1] == chin)
        np--;
    poly[np++] = chin;
    int lo = 0;
    while (lo < np && pos[3 * poly[lo] + 1] > -0.5)
        lo++;
    if (np - lo < 9)
        return 0;
    double arc[CONTOUR_N + 1];
    arc[lo] = 0.0;
    for (int k = lo + 1; k < np; k++) {
        const double *a = pos + 3 * poly[k - 1], *b = pos + 3 * poly[k];
        arc[k] = arc[k - 1] + hypot(b[0] - a[0], b[1] - a[1]);
    }
    int k = lo;
    for (int m = 0; m <= 8; m++) {
        double target = arc[np - 1] * m / 8.0;
        while (k < np - 1 && arc[k] < target)
            k++;
        int pick = k;
        if (k > lo && target - arc[k - 1] < arc[k] - target)
            pick = k - 1;
        out[m] = poly[pick];
    }
    out[8] = chin;
    for (int m = 0; m < 8; m++)
        out[16 - m] = mirror_grid(out[m]);
    return 1;
}

static void lm_vertex(fmf_landmark *l, int v)
{
    l->v[0] = l->v[1] = l->v[2] = v;
    l->w[0] = 1.0f, l->w[1] = l->w[2] = 0.0f;
}

static int build_landmarks(const synth *s, fmf_face *f, const double *pos)
{
    fmf_landmark L[68];
    int jaw[17], ok = 1;
    memset(L, 0, sizeof L);
    double *nrm = malloc(sizeof(double) * 3 * (size_t)f->n_verts);
    if (!nrm)
        return 0;
    vertex_normals(f, pos, nrm);
    if (!jaw_contour(s, pos, nrm, jaw)) {
        free(nrm);
        return -1;
    }
    free(nrm);
    for (int k = 0; k < 17; k++) {
        lm_vertex(L + k, jaw[k]);
        L[k].silhouette = 1;
    }
    /* brows: 17..21 right (outer to inner), 22..26 left (inner to outer) */
    for (int k = 0; k < 5; k++) {
        double x, y;
        brow_curve(0.97 - 0.235 * k, &x, &y);
        ok &= visible_point(f, pos, -x, y, -1, L + 17 + k);
        brow_curve(0.03 + 0.235 * k, &x, &y);
        ok &= visible_point(f, pos, x, y, -1, L + 22 + k);
    }
    /* nose: bridge 27..29 on the midline column, 30 the tip (frontmost),
     * 31..35 along the base, 33 where the columella meets the lip */
    {
        int j = NU / 2, tip = 0;
        double bz = -1e30;
        for (int i = 0; i < NR; i++) {
            const double *p = pos + 3 * (i * NU + j);
            if (p[1] < -1.0 && p[1] > -5.0 && p[2] > bz)
                bz = p[2], tip = i * NU + j;
        }
        double y0 = 0.25, y3 = pos[3 * tip + 1];
        for (int k = 0; k < 3; k++)
            ok &= visible_point(f, pos, 0.0, y0 + (y3 - y0) * k / 3.0, -1, L + 27 + k);
        lm_vertex(L + 30, tip);
        /* the subnasale is the deepest point of the concave profile between
         * the tip and the top of the upper lip (farthest behind their chord) */
        int sn = tip;
        {
            double ly = Y_MOUTH + 0.7, lz = -1e30;
            for (int i = 0; i < NR; i++) {
                const double *p = pos + 3 * (i * NU + j);
                if (fabs(p[1] - ly) < 0.4 && p[2] > lz)
                    lz = p[2];
            }
            const double *t = pos + 3 * tip;
            double cy = ly - t[1], cz = lz - t[2], cl = hypot(cy, cz), best = -1e30;
            for (int i = tip / NU + 1; i < s->row_mouth; i++) {
                const double *p = pos + 3 * (i * NU + j);
                if (p[1] < ly)
                    break;
                /* signed distance behind the chord (towards -Z) */
                double dpt = ((p[2] - t[2]) * cy - (p[1] - t[1]) * cz) / cl;
                if (dpt > best)
                    best = dpt, sn = i * NU + j;
            }
        }
        double ysn = pos[3 * sn + 1];
        lm_vertex(L + 33, sn);
        ok &= visible_point(f, pos, -0.55, ysn + 0.14, -1, L + 32);
        ok &= visible_point(f, pos, 0.55, ysn + 0.14, -1, L + 34);
        ok &= visible_point(f, pos, -1.0, ysn + 0.38, -1, L + 31);
        ok &= visible_point(f, pos, 1.0, ysn + 0.38, -1, L + 35);
    }
    /* eyes: 36..41 right (outer corner, upper lid x2, inner corner, lower x2),
     * 42..47 left (inner corner, upper x2, outer corner, lower x2): lid
     * vertices of the eye slit, so blinking closes them exactly */
    for (int e = 0; e < 2; e++) {
        int sl = e ? SLIT_EYE_L : SLIT_EYE_R, c0 = s->c0[sl], c1 = s->c1[sl], re = s->row_eye;
        int ja = c0 + (c1 - c0 + 1) / 3, jb = c1 - (c1 - c0 + 1) / 3;
        fmf_landmark *E = L + (e ? 42 : 36);
        lm_vertex(E + 0, gv(s, re, c0, 0));
        lm_vertex(E + 1, gv(s, re, ja, 0));
        lm_vertex(E + 2, gv(s, re, jb, 0));
        lm_vertex(E + 3, gv(s, re, c1, 0));
        lm_vertex(E + 4, gv(s, re, jb, 1));
        lm_vertex(E + 5, gv(s, re, ja, 1));
    }
    /* mouth: corners are the ends of the mouth slit; the outer lip points on
     * the painted vermilion borders; the inner ones on the slit */
    {
        int rm = s->row_mouth, c0 = s->c0[SLIT_MOUTH], c1 = s->c1[SLIT_MOUTH];
        double xl = s->corner_x[SLIT_MOUTH][1];
        lm_vertex(L + 48, gv(s, rm, c0, 0));
        lm_vertex(L + 54, gv(s, rm, c1, 0));
        L[60] = L[48];
        L[64] = L[54];
        static const double ux[5] = {-0.66, -0.27, 0.0, 0.27, 0.66}; /* of the half width */
        for (int k = 0; k < 5; k++) {
            double x = ux[k] * MOUTH_HALF, hu, hl;
            lip_heights(x, &hu, &hl);
            ok &= visible_point(f, pos, x, Y_MOUTH + hu, 1, L + 49 + k);
            ok &= visible_point(f, pos, x, Y_MOUTH - hl, 0, L + 59 - k);
        }
        static const double ix[3] = {-0.45, 0.0, 0.45};
        for (int k = 0; k < 3; k++) {
            double x = ix[k] * xl;
            int best = c0 + 1;
            for (int j = c0 + 1; j < c1; j++)
                if (fabs(pos[3 * (rm * NU + j)] - x) < fabs(pos[3 * (rm * NU + best)] - x))
                    best = j;
            lm_vertex(L + 61 + k, gv(s, rm, best, 0));
            lm_vertex(L + 67 - k, gv(s, rm, best, 1));
        }
    }
    if (!ok)
        return -1;
    f->n_landmarks = 68;
    f->landmarks = malloc(sizeof L);
    if (!f->landmarks)
        return 0;
    memcpy(f->landmarks, L, sizeof L);
    f->ibug68 = 1; /* placed in iBUG order above */
    return 1;
}

/* ---- texture ------------------------------------------------------------------ */
static uint32_t hash32(uint32_t x)
{
    x ^= x >> 16;
    x *= 0x7feb352dU;
    x ^= x >> 15;
    x *= 0x846ca68bU;
    x ^= x >> 16;
    return x;
}
static double hash_unit(uint32_t seed, int32_t a, int32_t b, int32_t c)
{
    uint32_t h = hash32(seed ^ ((uint32_t)a * 0x9E3779B1U) ^ ((uint32_t)b * 0x85EBCA77U) ^
                        ((uint32_t)c * 0xC2B2AE3DU));
    return (h >> 8) * (1.0 / 16777216.0);
}
/* Value noise in [-1, 1] at scale 1. */
static double vnoise(uint32_t seed, double x, double y, double z)
{
    double fx = floor(x), fy = floor(y), fz = floor(z);
    int32_t ix = (int32_t)fx, iy = (int32_t)fy, iz = (int32_t)fz;
    double tx = smooth01(x - fx), ty = smooth01(y - fy), tz = smooth01(z - fz);
    double acc = 0.0;
    for (int c = 0; c < 8; c++) {
        int dx = c & 1, dy = (c >> 1) & 1, dz = (c >> 2) & 1;
        double w = (dx ? tx : 1 - tx) * (dy ? ty : 1 - ty) * (dz ? tz : 1 - tz);
        acc += w * hash_unit(seed, ix + dx, iy + dy, iz + dz);
    }
    return 2.0 * acc - 1.0;
}
static double fbm(uint32_t seed, const double *p, double scale, int oct)
{
    double a = 0.0, amp = 1.0, norm = 0.0;
    for (int o = 0; o < oct; o++) {
        a += amp * vnoise(seed + (uint32_t)o * 101u, p[0] / scale, p[1] / scale, p[2] / scale);
        norm += amp;
        amp *= 0.5;
        scale *= 0.5;
    }
    return a / norm;
}

typedef struct paint_ctx {
    uint32_t seed;
    double eye_in, eye_out; /* |x| of the eye corners (the slit ends) */
    double skin[3], lip[3], brow[3], hair[3], iris[3];
    int n_spots;
    double spot[48][5]; /* x, y, radius, darkness, front-z min */
} paint_ctx;

static void mix3(double *c, const double *t, double a)
{
    for (int k = 0; k < 3; k++)
        c[k] += (t[k] - c[k]) * a;
}

static double brow_dist(double ax, double y, double *t_out)
{
    double best = 1e30, bt = 0.0;
    for (int k = 0; k <= 48; k++) {
        double t = k / 48.0, x, yy;
        brow_curve(t, &x, &yy);
        double d = (ax - x) * (ax - x) + (y - yy) * (y - yy);
        if (d < best)
            best = d, bt = t;
    }
    *t_out = bt;
    return sqrt(best);
}

/* Skin colour at neutral point p. side_eye: 1 upper lid side of the eye
 * line, 0 lower; margin_up: y of the upper lid margin at this x (or a big
 * value), margin_lo likewise. */
static void paint_skin(const paint_ctx *pc, const double *p, int upper_eye, double margin_y, double *c)
{
    double x = p[0], y = p[1], z = p[2], ax = fabs(x);
    for (int k = 0; k < 3; k++)
        c[k] = pc->skin[k];
    /* low and mid frequency mottling, pores */
    double lf = fbm(pc->seed, p, 3.0, 2), mf = fbm(pc->seed + 7u, p, 0.8, 2);
    double pore = vnoise(pc->seed + 13u, x / 0.07, y / 0.07, z / 0.07);
    double shade = 1.0 + 0.09 * lf + 0.06 * mf + 0.03 * pore;
    for (int k = 0; k < 3; k++)
        c[k] *= shade;
    /* reddish cheeks, nose tip and ears */
    double blush = fall(edist2(ax, y, 3.8, -3.6, 2.2, 1.8)) * sstep(3.0, 6.0, z);
    double red[3] = {c[0] * 1.05, c[1] * 0.86, c[2] * 0.86};
    mix3(c, red, 0.55 * blush);
    if (z > 3.0) {
        /* darker periorbital area and upper-lid crease */
        double orb = fall(edist2(ax, y, EYE_X, -0.05, 2.0, 1.35));
        double dark[3] = {c[0] * 0.82, c[1] * 0.76, c[2] * 0.76};
        mix3(c, dark, 0.45 * orb);
        if (upper_eye >= 0 && margin_y < 50.0) {
            double dm = upper_eye ? y - margin_y : margin_y - y;
            double lash[3] = {30, 22, 20};
            /* along the fissure, up to the real corners and not beyond */
            double along = sstep(pc->eye_in - 0.06, pc->eye_in + 0.12, ax) * (1.0 - sstep(pc->eye_out - 0.06, pc->eye_out + 0.06, ax));
            if (upper_eye && dm < 0.11)
                mix3(c, lash, 0.92 * (1.0 - sstep(0.06, 0.11, dm)) * along);
            if (!upper_eye && dm < 0.05 && along > 0.0) {
                double lm[3] = {150, 95, 90};
                mix3(c, lm, 0.6 * along);
            }
            if (upper_eye) {
                double crease = exp(-((dm - 0.55) / 0.09) * ((dm - 0.55) / 0.09));
                double cc[3] = {c[0] * 0.7, c[1] * 0.62, c[2] * 0.6};
                mix3(c, cc, 0.5 * crease * (ax > pc->eye_in && ax < pc->eye_out + 0.2));
            }
        }
        /* eyebrows */
        if (y > 0.8 && y < 3.2 && ax > 1.0 && ax < 5.8) {
            double t, d = brow_dist(ax, y, &t);
            double hw = 0.33 * (1.0 - t) + 0.14 * t + 0.05;
            double hairn = vnoise(pc->seed + 29u, x / 0.04, (y - 0.5 * x) / 0.3, 0.0);
            double a = 1.0 - sstep(hw - 0.08, hw + 0.04, d + 0.04 * hairn);
            a *= 1.0 - sstep(0.9, 1.02, t);
            mix3(c, pc->brow, 0.9 * a);
        }
        /* nasolabial folds */
        {
            double t = clampd((y + 4.0) / -2.8, 0.0, 1.0);
            double fx = 1.65 + 1.25 * t, fy = -4.0 - 2.8 * t;
            double dd = hypot(ax - fx, y - fy);
            double fold = exp(-(dd / 0.16) * (dd / 0.16)) * (y < -3.8 && y > -7.0);
            double dk[3] = {c[0] * 0.8, c[1] * 0.72, c[2] * 0.72};
            mix3(c, dk, 0.5 * fold);
        }
        /* nostrils and alar creases */
        {
            double dn = edist2(ax, y, 0.55, -4.35, 0.3, 0.16);
            if (z > 8.6 && dn < 1.0) {
                double nd[3] = {45, 25, 22};
                mix3(c, nd, 0.95 * (1.0 - sstep(0.7, 1.0, dn)));
            }
            double da = edist2(ax, y, 1.02, -3.85, 0.66, 0.58);
            double ring = exp(-((da - 1.0) / 0.13) * ((da - 1.0) / 0.13)) * (y < -3.5);
            double dk[3] = {c[0] * 0.72, c[1] * 0.62, c[2] * 0.6};
            mix3(c, dk, 0.6 * ring);
        }
        /* lips */
        if (ax < MOUTH_HALF + 0.2 && fabs(y - Y_MOUTH) < 1.3) {
            double t = ax / MOUTH_HALF, hu, hl;
            lip_heights(x, &hu, &hl);
            double dy = y - Y_MOUTH;
            double in = dy >= 0.0 ? 1.0 - sstep(hu - 0.08, hu + 0.08, dy) : 1.0 - sstep(hl - 0.08, hl + 0.08, -dy);
            if (t >= 1.0)
                in = 0.0;
            double lipc[3] = {pc->lip[0], pc->lip[1], pc->lip[2]};
            double ln = 1.0 + 0.06 * vnoise(pc->seed + 41u, x / 0.05, y / 0.25, 0.0);
            for (int k = 0; k < 3; k++)
                lipc[k] *= ln;
            mix3(c, lipc, 0.93 * in);
            /* the dark line where the lips meet */
            double dline = fabs(dy);
            if (t < 1.05) {
                double ml[3] = {55, 22, 25};
                mix3(c, ml, 0.85 * (1.0 - sstep(0.03, 0.09, dline)));
            }
        }
        /* freckles and moles */
        for (int k = 0; k < pc->n_spots; k++) {
            const double *sp = pc->spot[k];
            double dd = hypot(x - sp[0], y - sp[1]);
            if (dd < sp[2] && z > sp[4]) {
                double a = sp[3] * (1.0 - sstep(0.5 * sp[2], sp[2], dd));
                double dk[3] = {c[0] * 0.62, c[1] * 0.5, c[2] * 0.45};
                mix3(c, dk, a);
            }
        }
    }
    /* ears: a little redder, darker in the hollow */
    {
        double em = ear_mask(p);
        if (em > 0.0) {
            double ear_red[3] = {c[0] * 1.02, c[1] * 0.88, c[2] * 0.86};
            mix3(c, ear_red, 0.5 * em);
            double xc = (x >= 0.0 ? 1.0 : -1.0) * ear_plane_x(z);
            double hol = fall(edist(p, xc, EAR_Y - 0.3, EAR_Z + 0.25, 0.9, 1.2, 0.85));
            double dk[3] = {c[0] * 0.7, c[1] * 0.6, c[2] * 0.58};
            mix3(c, dk, 0.6 * hol * em);
        }
    }
    /* hair on the scalp: front hairline, temples, and the back down to the nape */
    {
        double front_line = 7.3 - 0.13 * x * x;
        if (front_line < 2.3)
            front_line = 2.3;
        double line = -5.0 + (front_line + 5.0) * sstep(-2.5, 2.5, z);
        double hn = 0.25 * vnoise(pc->seed + 53u, x / 0.3, y / 0.3, z / 0.3);
        double a = sstep(line - 0.15, line + 0.35, y + hn) * (1.0 - sstep(0.0, 0.3, ear_mask(p)));
        if (a > 0.0) {
            double h[3] = {pc->hair[0], pc->hair[1], pc->hair[2]};
            double strand = 1.0 + 0.25 * vnoise(pc->seed + 59u, x / 0.05, y / 0.6, z / 0.05);
            for (int k = 0; k < 3; k++)
                h[k] *= strand;
            mix3(c, h, a);
        }
    }
}

static void paint_eyeball(const paint_ctx *pc, double tx, double ty, double *c)
{
    double dx = (tx - EB_TEX_CX) / EB_TEX_R, dy = (EB_TEX_CY - ty) / EB_TEX_R;
    double rho = hypot(dx, dy);
    double sclera[3] = {236, 232, 226};
    for (int k = 0; k < 3; k++)
        c[k] = sclera[k];
    if (rho > 1.0)
        return;
    double a = PI * rho * rho, b = atan2(dy, dx);
    double lx = EB_RX * sin(a) * cos(b), ly = EB_RY * sin(a) * sin(b), lz = cos(a);
    double r = hypot(lx, ly);
    if (lz < 0.0)
        r = 10.0;
    /* pinker towards the corners */
    double pink[3] = {222, 190, 185};
    mix3(c, pink, sstep(0.9, 1.45, fabs(lx)));
    if (r < IRIS_R + 0.03) {
        double ic[3] = {pc->iris[0], pc->iris[1], pc->iris[2]};
        double streak = 1.0 + 0.25 * vnoise(pc->seed + 71u, b * 9.0, r * 6.0, 0.0);
        for (int k = 0; k < 3; k++)
            ic[k] *= streak * (1.0 - 0.45 * sstep(0.42, IRIS_R, r));
        mix3(c, ic, 1.0 - sstep(IRIS_R - 0.02, IRIS_R + 0.03, r));
        double pupil[3] = {10, 9, 9};
        mix3(c, pupil, 1.0 - sstep(PUPIL_R - 0.02, PUPIL_R + 0.02, r));
    }
}

static void paint_cavity(double tx, double ty, double *c)
{
    double fx = (tx - 128.5) / 126.0 * (CAV_NX - 1), fy = (ty - 448.5) / 62.0 * (CAV_NY - 1);
    int iy = (int)clampd(floor(fy), 0, CAV_NY - 2);
    double yr = cav_y[iy] + (cav_y[iy + 1] - cav_y[iy]) * clampd(fy - iy, 0.0, 1.0);
    double x = -CAV_HALF + 2.0 * CAV_HALF * fx / (CAV_NX - 1);
    double dark[3] = {60, 24, 28}, deep[3] = {22, 9, 11}, tooth[3] = {222, 214, 196};
    for (int k = 0; k < 3; k++)
        c[k] = dark[k];
    mix3(c, deep, fall(fabs(x) / 2.8));
    int upper_t = yr > -0.48 && yr < 0.35, lower_t = yr < -0.72 && yr > -1.25;
    if ((upper_t || lower_t) && fabs(x) < 2.2) {
        double w = upper_t ? 0.42 : 0.34;
        double ph = fmod(fabs(x) + (upper_t ? 0.0 : 0.1), w) / w;
        double gap = sstep(0.0, 0.1, ph) * (1.0 - sstep(0.9, 1.0, ph));
        double t[3] = {tooth[0] * (0.75 + 0.25 * gap), tooth[1] * (0.75 + 0.25 * gap), tooth[2] * (0.75 + 0.25 * gap)};
        mix3(c, t, 1.0 - sstep(1.6, 2.2, fabs(x)));
    }
}

static int build_texture(const synth *s, fmf_face *f, const double *pos, uint32_t seed)
{
    paint_ctx pc;
    memset(&pc, 0, sizeof pc);
    pc.seed = hash32(seed ^ 0x5eedf00dU);
    pc.eye_in = fabs(s->corner_x[SLIT_EYE_L][0]);
    pc.eye_out = fabs(s->corner_x[SLIT_EYE_L][1]);
    /* seed tint */
    double t0 = hash_unit(pc.seed, 1, 0, 0) - 0.5, t1 = hash_unit(pc.seed, 2, 0, 0) - 0.5;
    pc.skin[0] = 206 + 20 * t0, pc.skin[1] = 158 + 22 * t0 + 8 * t1, pc.skin[2] = 132 + 18 * t0 + 12 * t1;
    pc.lip[0] = 172 + 16 * t1, pc.lip[1] = 78 + 8 * t0, pc.lip[2] = 82 + 8 * t0;
    pc.brow[0] = 58, pc.brow[1] = 42 + 6 * t1, pc.brow[2] = 32;
    pc.hair[0] = 62 + 30 * t1, pc.hair[1] = 44 + 18 * t1, pc.hair[2] = 30 + 8 * t1;
    {
        double ic = hash_unit(pc.seed, 3, 0, 0);
        if (ic < 0.6)
            pc.iris[0] = 92, pc.iris[1] = 60, pc.iris[2] = 38;
        else if (ic < 0.8)
            pc.iris[0] = 90, pc.iris[1] = 86, pc.iris[2] = 50;
        else
            pc.iris[0] = 70, pc.iris[1] = 96, pc.iris[2] = 118;
    }
    pc.n_spots = 48;
    for (int k = 0; k < pc.n_spots; k++) {
        double *sp = pc.spot[k];
        double u = hash_unit(pc.seed, 10, k, 0), v = hash_unit(pc.seed, 11, k, 0);
        double r = hash_unit(pc.seed, 12, k, 0);
        if (k < 3) { /* moles, on the cheeks */
            sp[0] = (u < 0.5 ? -1.0 : 1.0) * (2.2 + 3.0 * hash_unit(pc.seed, 14, k, 0));
            sp[1] = -1.5 - 5.0 * v, sp[2] = 0.12 + 0.08 * r, sp[3] = 0.7;
        } else if (k < 30) { /* freckles on the cheeks and nose */
            double sg = u < 0.5 ? -1.0 : 1.0;
            sp[0] = sg * (0.6 + 4.4 * hash_unit(pc.seed, 13, k, 0)), sp[1] = -0.9 - 3.6 * v;
            sp[2] = 0.05 + 0.07 * r, sp[3] = 0.35 + 0.2 * r;
        } else { /* forehead */
            sp[0] = (u - 0.5) * 10.0, sp[1] = 3.0 + 3.8 * v, sp[2] = 0.05 + 0.07 * r, sp[3] = 0.3 + 0.2 * r;
        }
        sp[4] = 3.5;
        if (fabs(sp[1]) < 0.9 || (fabs(fabs(sp[0]) - EYE_X) < 2.0 && sp[1] > -1.3 && sp[1] < 1.3))
            sp[3] = 0.0; /* not on the eyes */
    }

    f->tex_w = TEX_W, f->tex_h = TEX_H, f->tex_channels = 3;
    f->texture = malloc((size_t)TEX_W * TEX_H * 3);
    if (!f->texture)
        return 0;
    /* upper / lower lid margin y per column (eye row) */
    double margin_up[NU], margin_lo[NU];
    for (int j = 0; j < NU; j++) {
        margin_up[j] = pos[3 * gv(s, s->row_eye, j, 0) + 1];
        margin_lo[j] = pos[3 * gv(s, s->row_eye, j, 1) + 1];
    }
    for (int ty = 0; ty < TEX_H; ty++)
        for (int tx = 0; tx < TEX_W; tx++) {
            double c[3];
            double cx = tx + 0.5, cy = ty + 0.5;
            if (ty < TEX_HEAD_H) {
                double jf = cx / TEX_W * NU;
                double fi = (cy - 2.0) / (TEX_HEAD_H - 4.0) * (NR - 1);
                fi = clampd(fi, 0.0, NR - 1 - 1e-9);
                int i0 = (int)fi, j0 = (int)jf;
                double fr = fi - i0, fc = jf - j0;
                int v00 = gv(s, i0, j0, 1), v01 = gv(s, i0, j0 + 1, 1);
                int v10 = gv(s, i0 + 1, j0, 0), v11 = gv(s, i0 + 1, j0 + 1, 0);
                double p[3];
                for (int k = 0; k < 3; k++)
                    p[k] = (1 - fr) * ((1 - fc) * pos[3 * v00 + k] + fc * pos[3 * v01 + k]) +
                           fr * ((1 - fc) * pos[3 * v10 + k] + fc * pos[3 * v11 + k]);
                int upper = fi < s->row_eye ? 1 : 0;
                int jj = j0 % NU, jn = (j0 + 1) % NU;
                double my = upper ? (1 - fc) * margin_up[jj] + fc * margin_up[jn]
                                  : (1 - fc) * margin_lo[jj] + fc * margin_lo[jn];
                int near_eye = fabs(fi - s->row_eye) < 8.0;
                paint_skin(&pc, p, near_eye ? upper : -1, near_eye ? my : 100.0, c);
            } else if (tx < 64) {
                paint_eyeball(&pc, cx, cy, c);
            } else if (tx >= 128 && tx < 256) {
                paint_cavity(cx, cy, c);
            } else if (tx >= 256 && tx < 320) {
                c[0] = 150.0, c[1] = 72.0, c[2] = 74.0; /* insides of the lids */
            } else {
                c[0] = c[1] = c[2] = 40.0;
            }
            uint8_t *o = f->texture + 3 * ((size_t)ty * TEX_W + (size_t)tx);
            for (int k = 0; k < 3; k++)
                o[k] = (uint8_t)clampd(floor(c[k] + 0.5), 0.0, 255.0);
        }
    return 1;
}

/* ---- public entry ------------------------------------------------------------- */
static void seterr(char *err, size_t n, const char *msg)
{
    if (err && n > 0)
        snprintf(err, n, "%s", msg);
}

static void free_face_fields(fmf_face *f)
{
    free(f->neutral), free(f->id_basis), free(f->id_sigma), free(f->expr_names), free(f->expr_basis);
    free(f->landmarks), free(f->tris), free(f->tri_uv), free(f->vert_rgb), free(f->texture);
    memset(f, 0, sizeof *f);
}

fm_status fmf_face_synth(fmf_face *out, uint32_t seed, char *err, size_t err_size)
{
    if (!out) {
        seterr(err, err_size, "fmf_face_synth: no output model");
        return FM_E_ARG;
    }
    if (out->n_verts || out->neutral || out->tris || out->texture) {
        seterr(err, err_size, "fmf_face_synth: the output model is not empty (call fmf_face_init)");
        return FM_E_ARG;
    }
    synth s;
    memset(&s, 0, sizeof s);
    fmf_face f;
    memset(&f, 0, sizeof f);
    double *pos = NULL, *tmp = NULL;
    fm_status st = FM_E_NOMEM;
    if (!synth_topology(&s))
        goto fail;
    size_t n3 = 3 * (size_t)s.n_verts;
    pos = malloc(sizeof(double) * n3);
    tmp = malloc(sizeof(double) * n3);
    if (!pos || !tmp)
        goto fail;
    /* the mouth interior sits just behind the lips */
    {
        lid_state rest[2] = {{0, 0, 0}, {0, 0, 0}};
        s.cav_z = 0.0;
        place_skin(&s, rest, pos);
        s.mouth_z = pos[3 * (s.row_mouth * NU + NU / 2) + 2];
        s.cav_z = s.mouth_z - 0.45;
        place_all(&s, rest, pos);
    }
    f.n_verts = s.n_verts;
    f.neutral = malloc(sizeof(float) * n3);
    if (!f.neutral)
        goto fail;
    for (size_t k = 0; k < n3; k++)
        f.neutral[k] = (float)pos[k];
    if (!build_tris(&s, &f))
        goto fail;

    /* expressions */
    f.n_expr = N_EXPR;
    f.expr_names = calloc((size_t)N_EXPR, FMF_NAME_MAX);
    f.expr_basis = calloc((size_t)N_EXPR * n3, sizeof(float));
    if (!f.expr_names || !f.expr_basis)
        goto fail;
    for (int k = 0; k < N_EXPR; k++) {
        snprintf(f.expr_names[k], FMF_NAME_MAX, "%s", expr_names[k]);
        float *dst = f.expr_basis + (size_t)k * n3;
        const char *nm = expr_names[k];
        lid_state lid[2] = {{0, 0, 0}, {0, 0, 0}};
        int lid_expr = 1, e = nm[strlen(nm) - 1] == 'L' ? 1 : 0;
        if (!strncmp(nm, "eyeBlink", 8))
            lid[e].blink = 1.0;
        else if (!strncmp(nm, "eyeWide", 7))
            lid[e].wide_up = 0.22, lid[e].wide_lo = 0.05;
        else if (!strncmp(nm, "eyeSquint", 9))
            lid[e].wide_up = -0.1, lid[e].wide_lo = -0.2;
        else
            lid_expr = 0;
        if (lid_expr) {
            place_skin(&s, lid, tmp);
            for (size_t q = 0; q < 3 * (size_t)s.n_skin; q++)
                dst[q] = (float)(tmp[q] - pos[q]);
            continue;
        }
        for (int v = 0; v < s.n_verts; v++) {
            double d[3];
            expr_field(&s, k, v, pos + 3 * v, d);
            for (int q = 0; q < 3; q++)
                dst[3 * v + q] = (float)d[q];
        }
    }
    /* identity */
    f.n_id = N_ID;
    f.id_basis = calloc((size_t)N_ID * n3, sizeof(float));
    f.id_sigma = malloc(sizeof(float) * N_ID);
    if (!f.id_basis || !f.id_sigma)
        goto fail;
    for (int k = 0; k < N_ID; k++) {
        f.id_sigma[k] = 1.0f;
        float *dst = f.id_basis + (size_t)k * n3;
        for (int v = 0; v < s.n_verts; v++) {
            double d[3];
            id_field(&s, k, v, pos + 3 * v, d);
            for (int q = 0; q < 3; q++)
                dst[3 * v + q] = (float)d[q];
        }
    }
    {
        int r = build_landmarks(&s, &f, pos);
        if (r < 0) {
            st = FM_E_NUMERIC;
            seterr(err, err_size, "fmf_face_synth: could not place the landmarks");
            goto fail_msg;
        }
        if (!r)
            goto fail;
    }
    if (!build_texture(&s, &f, pos, seed))
        goto fail;
    free(pos), free(tmp);
    synth_free(&s);
    *out = f;
    return FM_OK;
fail:
    seterr(err, err_size, "fmf_face_synth: out of memory");
fail_msg:
    free(pos), free(tmp);
    synth_free(&s);
    free_face_fields(&f);
    return st;
}
