/*
 * track.c - the tracker: Algorithm 2 of the paper (§2.4) with fixed-point
 * ferns, plus a float reference path, start from landmarks or a box, and
 * the lost / confidence logic. Everything lives in caller memory; nothing
 * here allocates or does I/O.
 *
 * Per frame, from the previous motion x' = (a', R', T'):
 *   S' = RC(x') (Eq. 8); x_s = the setup shot with RC(x_s) nearest to S';
 *   R_b = R_s R'^-1; the L initial shapes (a_e, R_r) whose RC is nearest to
 *   R_b S' (over a 16-landmark subset, precomputed at load);
 *   M_l* = merge(R_s, T_l*), M_b = M' (M_l*)^-1, x_l = M_b x_l*, which works
 *   out to x_l = (a_e, R' R_s^-1 R_r, T'): the augmented translation cancels,
 *   which is why model.bin does not store it.
 *   Then T stages of: project the P points (Eq. 6), sample, hist-normalize,
 *   K ferns accumulated in int32, expression coefficients clamped to [0, 1]
 *   at every fern update (in the integer domain), and the per-dimension
 *   median of the L results with the quaternion renormalized.
 */
#include <math.h>
#include <string.h>

#include "../format/model_format.h"
#include "../format/model_internal.h"
#include "../geometry.h"
#include "../kernels/kernels.h"
#include "../refine2d.h"
#include "smooth.h"

#define FM__DIM_MAX (FM_MAX_EXPR + 8)
/* a refinement basis stage's coefficients go through basis_coef and basis_idx */
typedef char fm__refine2d_rank_fits[FM_MODEL_MAX_REFINE2D_RANK <= FM__DIM_MAX ? 1 : -1];
/* the blend's base for a refinement basis stage's moves (constant data) */
static const float zero_moves[2 * FM_MAX_LANDMARKS] __attribute__((aligned(16)));

#if defined(__GNUC__)
#define FM_PREFETCH(p) __builtin_prefetch((const void *)(p))
#else
#define FM_PREFETCH(p) ((void)(p))
#endif

struct fm_tracker {
    const fm_model *m;
    fm_tracker_config cfg;
    fm__kernels k;
    int kernel_level;              /* fm_kernels: the level k holds */
    char kernel_names[192];
    fm_track_state state;
    unsigned long frame;
    int xy_points;                 /* points in xy from the last result_contrast (0: none) */
    float x[FM__DIM_MAX];          /* the previous frame's motion x' */
    float face_cm;                 /* fm__face_size of the neutral landmarks (cfg.lost_jump) */
    /* work arrays, inside the tracker's memory */
    float *xl;                     /* L * dim_pad: the L regressed vectors */
    int32_t *xy;                   /* 2 * max_points fixed-point coordinates */
    uint8_t *v, *vn;               /* max_points samples, normalized samples (and a byte
                                      more: the fern_bins kernels' 16-bit loads) */
    const int8_t **rows;           /* max_ferns: the bin row each fern selects (bytes) */
    uint16_t *bins;                /* max_ferns (or verify_ferns): each fern's bin index */
    float lm3[FM_MAX_LANDMARKS * 3 + 4] __attribute__((aligned(16)));
    int32_t acc[FM__DIM_MAX], lo[FM__DIM_MAX], hi[FM__DIM_MAX];
    unsigned touch;                /* the sum of touch_face_region's loads */
    float facc[FM__DIM_MAX] __attribute__((aligned(16))); /* float sums; a basis stage's update */
    int32_t racc[2 * FM_MAX_LANDMARKS] __attribute__((aligned(16))); /* refine2d's sums */
    float r2d_base[2 * FM_MAX_LANDMARKS]; /* refine2d: the landmarks before it */
    float r2d_move[2 * FM_MAX_LANDMARKS]; /* refine2d: the moves of all its stages, frame units */
    float r2d_step[2 * FM_MAX_LANDMARKS] __attribute__((aligned(16))); /* refine2d: a stage's moves, frame units */
    fm__smooth smooth;             /* the temporal filter (cfg.smooth) */
    int verify_phase;              /* FM__VERIFY_*: when the verifier decides (track_pass) */
    /* cfg.footprint: the fixed-point extremes of every coordinate handed to
     * the sampler since the last public call began (fp_n: how many), and
     * that call's frame size (fm_tracker_footprint) */
    int32_t fp_x0, fp_y0, fp_x1, fp_y1;
    long fp_n;
    int fp_w, fp_h;
    /* scratch kept here rather than on the stack (the bound of fm.h,
     * FM_STACK_BYTES): track_pass's landmarks of each of the L results, and
     * the result of the passes of a start (or of fm_track without one) */
    float lm_l[2 * FM_MAX_LANDMARKS];
    fm_result scratch;
    /* a basis stage's expansion (basis_update): the component indices
     * 0, 1, ... (set at init) and the coefficient sums as floats */
    int basis_idx[FM__DIM_MAX];
    float basis_coef[FM__DIM_MAX];
};

/* When the face verifier decides in track_pass (with cfg.verify and a model
 * that has one): between starts, on frames whose confidence is below
 * cfg.verify_confidence; in start passes, always; while a start scores its
 * hypotheses, never (a start still converging scores low but may be the
 * best, and only the best one's refinement is judged). */
enum { FM__VERIFY_TRACKING = 0, FM__VERIFY_START = 1, FM__VERIFY_SCORING = 2 };

static size_t align16(size_t n)
{
    return (n + 15u) & ~(size_t)15u;
}

void fm_tracker_config_default(fm_tracker_config *cfg)
{
    if (!cfg)
        return;
    memset(cfg, 0, sizeof *cfg);
    cfg->n_init = 5;
    cfg->force_scalar = 0;
    cfg->float_reference = 0;
    cfg->lost_spread_px = 12.0f;
    cfg->lost_outside = 0.5f;
    cfg->start_passes = 2;
    cfg->lost_contrast = 3.0f;
    cfg->smooth = FM_SMOOTH_DEFAULT;
    cfg->refine_px = 10.0f;
    cfg->verify = 1;
    cfg->verify_bias = -3.0f;
    cfg->verify_confidence = 0.5f;
    cfg->start_hypotheses = 27;
    cfg->max_kernels = FM_KERNELS_BEST;
    cfg->refine2d = 1;
    cfg->refine2d_smooth = FM_REFINE2D_SMOOTH_DEFAULT;
    cfg->footprint = 0;
    cfg->lost_jump = FM_LOST_JUMP_DEFAULT;
}

static int config_ok(const fm_tracker_config *c)
{
    return c->n_init >= 1 && c->n_init <= FM_MAX_L && c->lost_spread_px > 0 &&
           c->lost_outside >= 0 && c->lost_outside <= 1 && c->start_passes >= 0 &&
           c->start_passes <= 100 && c->lost_contrast >= 0 && c->lost_contrast < 256 &&
           c->smooth >= 0 && c->smooth <= 1000 && c->refine_px >= 0 && c->refine_px < 1e6f &&
           (c->verify == 0 || c->verify == 1) && c->verify_bias > -1e6f && c->verify_bias < 1e6f &&
           c->verify_confidence >= 0 && c->verify_confidence <= 1.0f &&
           c->start_hypotheses >= 1 && c->start_hypotheses <= FM_START_HYPOTHESES &&
           c->max_kernels >= FM_KERNELS_BEST && c->max_kernels <= FM_KERNELS_NEON &&
           (c->refine2d == 0 || c->refine2d == 1) && c->refine2d_smooth >= 0 &&
           c->refine2d_smooth <= 1000 && (c->footprint == 0 || c->footprint == 1) && c->lost_jump >= 0 && c->lost_jump < 1e6f;
}

/* cfg, or the defaults (into *def) when cfg is NULL; NULL when it is out of
 * range. */
static const fm_tracker_config *resolve_config(const fm_tracker_config *cfg, fm_tracker_config *def)
{
    if (!cfg) {
        fm_tracker_config_default(def);
        cfg = def;
    }
    return config_ok(cfg) ? cfg : NULL;
}

/* The ferns of the largest fern loop: a stage's or the verifier's. */
static int bins_len(const fm_model *m)
{
    return m->verify_ferns > m->max_ferns ? m->verify_ferns : m->max_ferns;
}

static size_t tracker_bytes(const fm_model *m, const fm_tracker_config *c)
{
    size_t n = align16(sizeof(struct fm_tracker));
    n += align16((size_t)c->n_init * (size_t)m->dim_pad * sizeof(float));
    n += align16((size_t)m->max_points * 2 * sizeof(int32_t));
    n += 2 * align16((size_t)m->max_points + 1);
    n += align16((size_t)m->max_ferns * sizeof(const int8_t *));
    n += align16((size_t)bins_len(m) * sizeof(uint16_t));
    return n + 16;
}

fm_status fm_tracker_size(const fm_model *m, const fm_tracker_config *cfg, size_t *needed)
{
    fm_tracker_config def;
    if (!m || !needed || !(cfg = resolve_config(cfg, &def)))
        return FM_E_ARG;
    *needed = tracker_bytes(m, cfg);
    return FM_OK;
}

fm_status fm_tracker_init(void *mem, size_t mem_size, const fm_model *m,
                          const fm_tracker_config *cfg, unsigned version, fm_tracker **out)
{
    fm_tracker_config def;
    if (!out)
        return FM_E_ARG;
    *out = NULL;
    if (version != FM_VERSION_NUMBER)
        return FM_E_VERSION;
    if (!mem || !m || !(cfg = resolve_config(cfg, &def)))
        return FM_E_ARG;
    const int level = cfg->force_scalar ? 0 : fm__kernels_level_of(cfg->max_kernels);
    if (level < 0)
        return FM_E_UNSUPPORTED;
    if (mem_size < tracker_bytes(m, cfg))
        return FM_E_SMALL_BUFFER;
    uint8_t *p = (uint8_t *)mem;
    p += (16u - ((uintptr_t)p & 15u)) & 15u;
    fm_tracker *t = (fm_tracker *)(void *)p;
    memset(t, 0, sizeof *t);
    p += align16(sizeof *t);
    t->m = m;
    t->cfg = *cfg;
    t->xl = (float *)(void *)p;
    p += align16((size_t)cfg->n_init * (size_t)m->dim_pad * sizeof(float));
    t->xy = (int32_t *)(void *)p;
    p += align16((size_t)m->max_points * 2 * sizeof(int32_t));
    t->v = p;
    p += align16((size_t)m->max_points + 1);
    t->vn = p;
    p += align16((size_t)m->max_points + 1);
    t->rows = (const int8_t **)(void *)p;
    p += align16((size_t)m->max_ferns * sizeof(const int8_t *));
    t->bins = (uint16_t *)(void *)p;
    const int max = fm__kernels_max_level();
    fm__kernels_init_level(&t->k, level < max ? level : max);
    t->kernel_level = fm__kernels_public_level(level < max ? level : max);
    fm__smooth_init(&t->smooth, m->b0, m->deltas, m->n_expr, m->n_landmarks);
    t->face_cm = fm__face_size(m->b0, m->n_landmarks);
    for (int j = 0; j < FM__DIM_MAX; j++)
        t->basis_idx[j] = j;
    /* "sample=... hist=... accumulate=..." */
    char *s = t->kernel_names;
    const char *parts[22] = {"project=", t->k.project_name, " sample=", t->k.sample_name,
                             " hist=", t->k.hist_name, " bins=", t->k.bins_name,
                             " ferns8=", t->k.rows8_name,
                             " ferns16=", t->k.accumulate_name, " blend=", t->k.blend_name,
                             " sqdist=", t->k.sqdist_name, " nearest=", t->k.nearest_name,
                             " bounds=", t->k.bounds_name, " lmproj=", t->k.lmproj_name};
    size_t len = 0;
    for (int i = 0; i < 22; i++)
        for (const char *c = parts[i]; *c && len + 1 < sizeof t->kernel_names; c++)
            s[len++] = *c;
    s[len] = 0;
    if (cfg->float_reference) {
        const char *r = " (float reference)";
        for (const char *c = r; *c && len + 1 < sizeof t->kernel_names; c++)
            s[len++] = *c;
        s[len] = 0;
    }
    t->state = FM_STATE_NONE;
    *out = t;
    return FM_OK;
}

const char *fm_tracker_kernels(const fm_tracker *t)
{
    return t ? t->kernel_names : "";
}

int fm_tracker_kernel_level(const fm_tracker *t)
{
    return t ? t->kernel_level : 0;
}

fm_status fm_reset(fm_tracker *t)
{
    if (!t)
        return FM_E_ARG;
    t->state = FM_STATE_NONE;
    t->frame = 0;
    t->xy_points = 0; /* the last frame's sample points belong to another face */
    t->fp_n = 0;
    fm__smooth_reset(&t->smooth);
    return FM_OK;
}

/* ---- geometry helpers ---------------------------------------------------- */

static void frame_camera(const fm_model *m, int width, int height, fm__camera *cam)
{
    fm__camera_init(cam, m->focal * (float)width / (float)m->image_w, width, height);
}

/* Eq. 5: the landmarks at the rest pose for the coefficients of x, into out
 * (nl3_pad floats, 16-byte aligned); the same floats as fm__blend_points. */
static void blend(const fm_tracker *t, const float *x, float *out)
{
    const fm_model *m = t->m;
    int idx[FM_MAX_EXPR], n_nz = 0;
    float coef[FM_MAX_EXPR];
    for (int e = 0; e < m->n_expr; e++)
        if (x[e] != 0.0f) {
            idx[n_nz] = e;
            coef[n_nz++] = x[e];
        }
    t->k.blend(out, m->b0_pad, m->deltas_pad, m->nl3_pad, idx, coef, n_nz, m->nl3_pad);
}

/* Landmarks of x (dim layout) projected into xy (2 * nl) with the tracker's
 * SIMD blend (the floats of fm__blend_points; lm3 holds nl3_pad floats,
 * 16-byte aligned); returns the number of landmarks in front of the camera
 * and inside the frame. */
static int project_landmarks(const fm_model *m, const fm_tracker *t, const float *x,
                             const fm__camera *cam, int width, int height, float *lm3, float *xy)
{
    blend(t, x, lm3);
    fm__rigid r;
    memcpy(r.rot, x + m->n_expr, sizeof r.rot);
    memcpy(r.trans, x + m->n_expr + 4, sizeof r.trans);
    t->k.lmproj(&r, cam, lm3, m->n_landmarks, xy);
    /* NaN (behind the camera) fails every comparison */
    int inside = 0;
    for (int k = 0; k < m->n_landmarks; k++)
        inside += xy[2 * k] >= -0.5f && xy[2 * k + 1] >= -0.5f && xy[2 * k] <= (float)width - 0.5f &&
                  xy[2 * k + 1] <= (float)height - 0.5f;
    return inside;
}

/* A contour candidate blended for the expression coefficients (nonzero
 * indices idx[0..n_nz)). */
static void contour_cand(const fm_model *m, const float *x, const int *idx, int n_nz, int i, int j,
                         float p[3])
{
    const size_t nc3 = (size_t)m->n_contour * (size_t)m->n_cand * 3u;
    const size_t o = ((size_t)i * (size_t)m->n_cand + (size_t)j) * 3u;
    for (int c = 0; c < 3; c++) {
        float v = m->cand_b0[o + (size_t)c];
        for (int n = 0; n < n_nz; n++)
            v += x[idx[n]] * m->cand_deltas[(size_t)idx[n] * nc3 + o + (size_t)c];
        p[c] = v;
    }
}

/* Candidates j and j + 1 at once (their six coordinates are adjacent): the
 * same sums as two contour_cand calls, six independent chains. */
static void contour_cand2(const fm_model *m, const float *x, const int *idx, int n_nz, int i, int j,
                          float p[3], float q[3])
{
    const size_t nc3 = (size_t)m->n_contour * (size_t)m->n_cand * 3u;
    const size_t o = ((size_t)i * (size_t)m->n_cand + (size_t)j) * 3u;
    float v[6];
    for (int c = 0; c < 6; c++)
        v[c] = m->cand_b0[o + (size_t)c];
    for (int n = 0; n < n_nz; n++) {
        const float a = x[idx[n]], *d = m->cand_deltas + (size_t)idx[n] * nc3 + o;
        for (int c = 0; c < 6; c++)
            v[c] += a * d[c];
    }
    memcpy(p, v, 3 * sizeof(float));
    memcpy(q, v + 3, 3 * sizeof(float));
}

/* Silhouette landmarks (docs/runtime.md): each contour landmark is replaced
 * in xy by the model's contour candidate for this pose.
 *  FM_CONTOUR_YAW_MAP: the fractional candidate index c0 + c1 * yaw, where
 *   yaw = atan2(v.x, v.z) of v = R^-1 (-T), the direction of the camera seen
 *   from the head in model coordinates; clamped to the candidates, the two
 *   nearest interpolated (the point slides continuously).
 *  FM_CONTOUR_OUTERMOST: the candidate whose projection lies outermost along
 *   the image direction of the face's +X axis, on the landmark's side (the
 *   point of a section curve whose projection is extreme in a direction is
 *   where the view ray is tangent to the curve: the occluding contour).
 * Plain float, a few hundred flops; nothing for a model without the section. */
static void contour_select(const fm_model *m, const float *x, const fm__camera *cam, float *xy)
{
    if (m->n_contour == 0)
        return;
    const int ne = m->n_expr, nc = m->n_cand;
    int idx[FM_MAX_EXPR], n_nz = 0;
    for (int e = 0; e < ne; e++)
        if (x[e] != 0.0f)
            idx[n_nz++] = e;
    fm__rigid r;
    memcpy(r.rot, x + ne, sizeof r.rot);
    memcpy(r.trans, x + ne + 4, sizeof r.trans);
    if (m->contour_rule == FM_CONTOUR_YAW_MAP) {
        const float qc[4] = {r.rot[0], -r.rot[1], -r.rot[2], -r.rot[3]};
        const float mt[3] = {-r.trans[0], -r.trans[1], -r.trans[2]};
        float v[3];
        fm__quat_rotate(qc, mt, v);
        const float yaw = atan2f(v[0], v[2]);
        for (int i = 0; i < m->n_contour; i++) {
            float f = m->contour_map[2 * i] + m->contour_map[2 * i + 1] * yaw;
            f = f > 0.0f ? f : 0.0f; /* NaN too */
            f = f < (float)(nc - 1) ? f : (float)(nc - 1);
            int j0 = (int)f;
            j0 = j0 < nc - 1 ? j0 : (nc > 1 ? nc - 2 : 0);
            const float t = nc > 1 ? f - (float)j0 : 0.0f;
            float p0[3], p1[3], p[3], q[3], uv[2];
            if (nc > 1) {
                contour_cand2(m, x, idx, n_nz, i, j0, p0, p1);
            } else {
                contour_cand(m, x, idx, n_nz, i, j0, p0);
                memcpy(p1, p0, sizeof p1);
            }
            for (int c = 0; c < 3; c++)
                p[c] = p0[c] + t * (p1[c] - p0[c]);
            fm__rigid_apply(&r, p, q);
            if (fm__project(cam, q, uv)) {
                xy[2 * m->contour_lm[i]] = uv[0];
                xy[2 * m->contour_lm[i] + 1] = uv[1];
            }
        }
        return;
    }
    const float ex[3] = {1.0f, 0.0f, 0.0f};
    float ax[3];
    fm__quat_rotate(r.rot, ex, ax);
    const float du = ax[0], dv = -ax[1]; /* image v points down, camera Y up */
    for (int i = 0; i < m->n_contour; i++) {
        const float side = (float)m->contour_side[i];
        int found = 0;
        float best = 0, bu = 0, bv = 0;
        for (int j = 0; j < nc; j++) {
            float p[3], q[3], uv[2];
            contour_cand(m, x, idx, n_nz, i, j, p);
            fm__rigid_apply(&r, p, q);
            if (!fm__project(cam, q, uv))
                continue;
            float score = side * (uv[0] * du + uv[1] * dv);
            if (!found || score > best) {
                found = 1;
                best = score;
                bu = uv[0];
                bv = uv[1];
            }
        }
        if (found) {
            xy[2 * m->contour_lm[i]] = bu;
            xy[2 * m->contour_lm[i] + 1] = bv;
        }
    }
}

static fm_status model_project(const fm_model *m, const fm_motion *mo, int width, int height,
                               float *xy, int cap, int contour)
{
    if (!m || !mo || !xy || width < 1 || height < 1 || mo->n_expr != m->n_expr)
        return FM_E_ARG;
    if (cap < 2 * m->n_landmarks)
        return FM_E_SMALL_BUFFER;
    float x[FM__DIM_MAX];
    memcpy(x, mo->expr, (size_t)m->n_expr * sizeof(float));
    memcpy(x + m->n_expr, mo->rot, 4 * sizeof(float));
    memcpy(x + m->n_expr + 4, mo->trans, 3 * sizeof(float));
    fm__quat_normalize(x + m->n_expr);
    fm__camera cam;
    frame_camera(m, width, height, &cam);
    fm__rigid r;
    memcpy(r.rot, x + m->n_expr, sizeof r.rot);
    memcpy(r.trans, x + m->n_expr + 4, sizeof r.trans);
    /* one landmark at a time (no 1.5 KB array of them on the stack): per
     * coordinate the operations of fm__blend_points in its order, then
     * fm__lmproj_c's */
    const size_t n3 = 3 * (size_t)m->n_landmarks;
    for (int k = 0; k < m->n_landmarks; k++) {
        float p[3];
        for (int c = 0; c < 3; c++) {
            float v = m->b0[3 * k + c];
            for (int e = 0; e < m->n_expr; e++)
                if (x[e] != 0.0f)
                    v += x[e] * m->deltas[(size_t)e * n3 + (size_t)(3 * k + c)];
            p[c] = v;
        }
        fm__lmproj_c(&r, &cam, p, 1, xy + 2 * k);
    }
    if (contour)
        contour_select(m, x, &cam, xy);
    return FM_OK;
}

fm_status fm_model_project(const fm_model *m, const fm_motion *mo, int width, int height,
                           float *xy, int cap)
{
    return model_project(m, mo, width, height, xy, cap, 1);
}

fm_status fm_model_project_fixed(const fm_model *m, const fm_motion *mo, int width, int height,
                                 float *xy, int cap)
{
    return model_project(m, mo, width, height, xy, cap, 0);
}

/* ---- Algorithm 2 ------------------------------------------------------- */

/* The L initial vectors x_l for the previous motion x (Algorithm 2, lines 1-8). */
static void initial_vectors(fm_tracker *t, const float *x, int L)
{
    const fm_model *m = t->m;
    const int ne = m->n_expr, nl = m->n_landmarks, dim = m->dim;
    float *S = t->lm3;
    /* S' = RC(x'), padded with zeros like the setup shapes */
    blend(t, x, S);
    float R[9];
    fm__quat_to_mat(x + ne, R);
    for (int k = 0; k < nl; k++) {
        float *p = S + 3 * k, p0 = p[0], p1 = p[1], p2 = p[2];
        p[0] = R[0] * p0 + R[1] * p1 + R[2] * p2;
        p[1] = R[3] * p0 + R[4] * p1 + R[5] * p2;
        p[2] = R[6] * p0 + R[7] * p1 + R[8] * p2;
    }
    int s_best = 0;
    float d_best = INFINITY;
    for (int s = 0; s < m->n_setup; s++) {
        float d = t->k.sqdist(S, m->setup_rc + (size_t)s * (size_t)m->nl3_pad, m->nl3_pad);
        if (d < d_best) {
            d_best = d;
            s_best = s;
        }
    }
    const float *Rs = m->setup_x + (size_t)s_best * (size_t)dim + ne;
    float Rp_inv[4], Rb[4], Rs_inv[4], Rpre[4];
    fm__quat_conj(x + ne, Rp_inv);
    fm__quat_mul(Rs, Rp_inv, Rb);
    /* R_b S' on the search subset */
    float Sb[FM__SEARCH_LANDMARKS * 3 + 4] __attribute__((aligned(16)));
    memset(Sb, 0, sizeof Sb);
    for (int j = 0; j < m->n_search; j++)
        fm__quat_rotate(Rb, S + 3 * m->search_lm[j], Sb + 3 * j);
    /* the L nearest initial shapes, by insertion into a sorted list */
    int idx[FM_MAX_L];
    float dist[FM_MAX_L];
    const int ns3 = m->search_stride;
    const int cnt = t->k.nearest(Sb, m->init_rc, ns3, ns3, m->n_init, L, idx, dist);
    /* x_l = M_b x_l*: rotation R' R_s^-1 R_r, translation T' */
    fm__quat_conj(Rs, Rs_inv);
    fm__quat_mul(x + ne, Rs_inv, Rpre);
    for (int l = 0; l < L; l++) {
        int i = idx[l < cnt ? l : cnt - 1];
        const float *xe = m->setup_x + (size_t)m->init_pairs[2 * i] * (size_t)dim;
        const float *xr = m->setup_x + (size_t)m->init_pairs[2 * i + 1] * (size_t)dim;
        float *xl = t->xl + (size_t)l * (size_t)m->dim_pad;
        memcpy(xl, xe, (size_t)ne * sizeof(float));
        fm__quat_mul(Rpre, xr + ne, xl + ne);
        fm__quat_normalize(xl + ne);
        memcpy(xl + ne + 4, x + ne + 4, 3 * sizeof(float));
        for (int d = dim; d < m->dim_pad; d++)
            xl[d] = 0;
    }
}

/* The start of a public call on img: its footprint begins empty. */
static void footprint_reset(fm_tracker *t, const fm_image *img)
{
    t->fp_n = 0;
    t->fp_x0 = t->fp_y0 = INT32_MAX;
    t->fp_x1 = t->fp_y1 = INT32_MIN;
    t->fp_w = img->width;
    t->fp_h = img->height;
}

/* The sampler on the n points in t->xy into t->v, and with cfg.footprint
 * their extremes into the footprint. The raw coordinates suffice: the
 * sampler's clamp to the frame is monotonic, so the clamped extremes are
 * the extremes clamped (fm_tracker_footprint). Off by default: a compare
 * pair per coordinate is about 6 % of fm_track's instructions (85 k of
 * 1.55 M a frame in bench/bench_fmtrack.c). */
static void sample_points(fm_tracker *t, const fm_image *img, int n)
{
    t->k.sample(img, t->xy, n, t->v);
    if (!t->cfg.footprint)
        return;
    /* two points per step in four independent lanes (x, y, x, y), which the
     * compiler schedules better than one chain per axis: 87 k instructions
     * a frame against 148 k (bench/bench_fmtrack.c under callgrind) */
    int32_t lo[4] = {t->fp_x0, t->fp_y0, t->fp_x0, t->fp_y0};
    int32_t hi[4] = {t->fp_x1, t->fp_y1, t->fp_x1, t->fp_y1};
    const int32_t *xy = t->xy;
    int p = 0;
    for (; p + 2 <= n; p += 2)
        for (int j = 0; j < 4; j++) {
            const int32_t v = xy[2 * p + j];
            lo[j] = v < lo[j] ? v : lo[j];
            hi[j] = v > hi[j] ? v : hi[j];
        }
    for (; p < n; p++)
        for (int j = 0; j < 2; j++) {
            const int32_t v = xy[2 * p + j];
            lo[j] = v < lo[j] ? v : lo[j];
            hi[j] = v > hi[j] ? v : hi[j];
        }
    t->fp_x0 = lo[0] < lo[2] ? lo[0] : lo[2];
    t->fp_y0 = lo[1] < lo[3] ? lo[1] : lo[3];
    t->fp_x1 = hi[0] > hi[2] ? hi[0] : hi[2];
    t->fp_y1 = hi[1] > hi[3] ? hi[1] : hi[3];
    t->fp_n += n;
}

/* The pixel of the extremes lo..hi (fixed point) on an axis of size len:
 * the sampler's clamp, its integer part, and the next pixel it blends. */
static void footprint_axis(int32_t lo, int32_t hi, int len, int *a, int *b)
{
    const int32_t max = (int32_t)(len - 1) << FM_SAMPLE_FRAC_BITS;
    lo = lo < 0 ? 0 : (lo > max ? max : lo);
    hi = hi < 0 ? 0 : (hi > max ? max : hi);
    *a = (int)(lo >> FM_SAMPLE_FRAC_BITS);
    const int e = (int)(hi >> FM_SAMPLE_FRAC_BITS) + 1;
    *b = e < len - 1 ? e : len - 1;
}

fm_status fm_tracker_footprint(const fm_tracker *t, int box[4])
{
    if (!t || !box)
        return FM_E_ARG;
    if (!t->cfg.footprint)
        return FM_E_UNSUPPORTED;
    if (t->fp_n <= 0)
        return FM_E_NOT_STARTED;
    footprint_axis(t->fp_x0, t->fp_x1, t->fp_w, &box[0], &box[2]);
    footprint_axis(t->fp_y0, t->fp_y1, t->fp_h, &box[1], &box[3]);
    return FM_OK;
}

/* Eq. 6: the stage's P points for motion x, as fixed-point pixel
 * coordinates (the project kernel); points behind the camera go far off the
 * image (clamped to the border by the sampler). */
static void project_points(fm_tracker *t, const fm__stage *st, const float *x, const fm__camera *cam)
{
    const fm_model *m = t->m;
    const int ne = m->n_expr;
    blend(t, x, t->lm3);
    fm__proj pr;
    fm__quat_to_mat(x + ne, pr.R);
    memcpy(pr.T, x + ne + 4, sizeof pr.T);
    pr.focal = cam->focal;
    pr.cx = cam->cx;
    pr.cy = cam->cy;
    t->k.project(&pr, t->lm3, st->point_lm, st->point_off, st->n_points, t->xy);
}

/* The n samples in t->v as the fern features read them, in the model's
 * appearance mode (sample.h): t->v itself, or t->vn normalized from it. The
 * log modes are scalar: 300 lookups a stage are not worth a kernel. */
static const uint8_t *normalize_samples(fm_tracker *t, int n)
{
    switch (t->m->hist_norm) {
    case FM_APPEARANCE_RANK:
        t->k.hist(t->v, n, t->vn);
        return t->vn;
    case FM_APPEARANCE_LOG:
        fm__log_normalize_c(t->v, n, t->vn);
        return t->vn;
    case FM_APPEARANCE_LOGZ:
        fm__log_standardize_c(t->v, n, t->vn);
        return t->vn;
    default:
        return t->v;
    }
}

/* The bin row each fern selects (t->bins), into t->rows. The bin rows are a
 * random walk through the model's megabytes: find all K rows first,
 * prefetching each, so the misses overlap; then add them up. */
static const int8_t *const *find_rows(fm_tracker *t, const fm__stage *st)
{
    const size_t row_len = (size_t)st->row_len, fern_len = ((size_t)1 << t->m->depth) * row_len;
    const size_t vbytes = st->bins8 ? 1 : 2, row_bytes = row_len * vbytes;
    const int8_t *base = st->bins8 ? st->bins8 : (const int8_t *)(const void *)st->bins16;
    const int8_t **rows = t->rows;
    for (int k = 0; k < st->n_ferns; k++) {
        const int8_t *r = base + ((size_t)k * fern_len + (size_t)t->bins[k] * row_len) * vbytes;
        rows[k] = r;
        FM_PREFETCH(r);
        FM_PREFETCH(r + row_bytes - 1);
    }
    return rows;
}

/* The update of a basis stage (st->rank > 0) on xl: the K ferns'
 * coefficients summed (int32, no clamp: a clamp in motion space has no
 * counterpart among the coefficients), then expanded once,
 *   xl[d] + sum over j < rank, in order, of basis_n[j][d] * (float)c[j]
 * (the blend kernel: a multiply then an add per term), the expression
 * coefficients clamped to [0, 1] afterwards. The float reference sums the
 * coefficients' values (q unit[j]) in float and expands them on the file's
 * basis, in the same order. */
static void basis_update(fm_tracker *t, const fm__stage *st, float *xl)
{
    const fm_model *m = t->m;
    const int rank = st->rank, row_len = st->row_len, dim = m->dim, dim_pad = m->dim_pad;
    const int *idx = t->basis_idx;
    float *coef = t->basis_coef;
    if (t->cfg.float_reference) {
        const size_t fern_len = ((size_t)1 << m->depth) * (size_t)row_len;
        for (int j = 0; j < rank; j++)
            coef[j] = 0.0f;
        for (int k = 0; k < st->n_ferns; k++) {
            size_t o = (size_t)k * fern_len + (size_t)t->bins[k] * (size_t)row_len;
            for (int j = 0; j < rank; j++)
                coef[j] += (float)fm__stage_bin_value(st, (size_t)k, o + (size_t)j) * st->unit[j];
        }
        t->k.blend(t->facc, xl, st->basis, dim_pad, idx, coef, rank, dim_pad);
    } else {
        int32_t *acc = t->acc;
        for (int j = 0; j < row_len; j++)
            acc[j] = 0;
        const int8_t *const *rows = find_rows(t, st);
        if (st->bins8)
            t->k.accumulate_rows8(acc, rows, st->lshift, st->n_ferns, row_len, 0, t->lo, t->hi);
        else
            for (int k = 0; k < st->n_ferns; k++)
                t->k.accumulate(acc, (const int16_t *)(const void *)rows[k], row_len, 0, t->lo,
                                t->hi);
        for (int j = 0; j < rank; j++)
            coef[j] = (float)acc[j];
        t->k.blend(t->facc, xl, st->basis_n, dim_pad, idx, coef, rank, dim_pad);
    }
    for (int d = 0; d < dim; d++)
        xl[d] = t->facc[d];
    for (int d = 0; d < m->n_expr; d++)
        xl[d] = xl[d] < 0 ? 0 : (xl[d] > 1 ? 1 : xl[d]);
}

/* One stage on one vector xl (Algorithm 2, lines 10-17). */
static void run_stage(fm_tracker *t, const fm__stage *st, const fm_image *img, const fm__camera *cam,
                      float *xl)
{
    const fm_model *m = t->m;
    const int ne = m->n_expr, dim = m->dim, dim_pad = m->dim_pad, depth = m->depth;
    const size_t row_len = (size_t)dim_pad, fern_len = ((size_t)1 << depth) * row_len;
    project_points(t, st, xl, cam);
    /* Both paths sample with the integer specification the trainer used. */
    sample_points(t, img, st->n_points);
    const uint8_t *v = normalize_samples(t, st->n_points);
    /* every bin index depends only on V (the fern_bins kernel) */
    t->k.fern_bins(v, st->pairs, st->thresh, st->n_ferns, depth, t->bins);
    if (st->rank)
        basis_update(t, st, xl);
    else if (t->cfg.float_reference) {
        float *a = t->facc;
        for (int d = 0; d < dim; d++)
            a[d] = xl[d];
        for (int k = 0; k < st->n_ferns; k++) {
            size_t o = (size_t)k * fern_len + (size_t)t->bins[k] * row_len;
            for (int d = 0; d < dim; d++)
                a[d] += (float)fm__stage_bin_value(st, (size_t)k, o + (size_t)d) * st->unit[d];
            for (int d = 0; d < ne; d++)
                a[d] = a[d] < 0 ? 0 : (a[d] > 1 ? 1 : a[d]);
        }
        for (int d = 0; d < dim; d++)
            xl[d] = a[d];
    } else {
        int32_t *acc = t->acc;
        for (int d = 0; d < dim_pad; d++)
            acc[d] = 0;
        /* expression d stays in [0, 1]: acc in [-x/unit, (1 - x)/unit] */
        t->k.bounds(xl, st->unit, ne, t->lo, t->hi);
        const int8_t *const *rows = find_rows(t, st);
        if (st->bins8)
            t->k.accumulate_rows8(acc, rows, st->lshift, st->n_ferns, dim_pad, ne, t->lo, t->hi);
        else
            for (int k = 0; k < st->n_ferns; k++)
                t->k.accumulate(acc, (const int16_t *)(const void *)rows[k], dim_pad, ne, t->lo,
                                t->hi);
        for (int d = 0; d < dim; d++)
            xl[d] += (float)acc[d] * st->unit[d];
        for (int d = 0; d < ne; d++)
            xl[d] = xl[d] < 0 ? 0 : (xl[d] > 1 ? 1 : xl[d]);
    }
    fm__quat_normalize(xl + ne);
}

static float median_of(float *a, int n)
{
    for (int i = 1; i < n; i++) { /* insertion sort: n <= FM_MAX_L */
        float v = a[i];
        int j = i;
        while (j > 0 && a[j - 1] > v) {
            a[j] = a[j - 1];
            j--;
        }
        a[j] = v;
    }
    return n & 1 ? a[n / 2] : 0.5f * (a[n / 2 - 1] + a[n / 2]);
}

static void to_motion(const fm_model *m, const float *x, fm_motion *mo)
{
    memset(mo, 0, sizeof *mo);
    mo->n_expr = m->n_expr;
    memcpy(mo->expr, x, (size_t)m->n_expr * sizeof(float));
    memcpy(mo->rot, x + m->n_expr, 4 * sizeof(float));
    memcpy(mo->trans, x + m->n_expr + 4, 3 * sizeof(float));
}

static int finite_vec(const float *x, int n)
{
    for (int i = 0; i < n; i++)
        if (!(x[i] - x[i] == 0.0f))
            return 0;
    return 1;
}

/* The standard deviation of the raw samples of stage st at motion x: a
 * flat region (a wall, a gray fill where the face left) gives ferns a
 * constant input, so the L results agree and the spread alone does not
 * notice that there is no face. Integer sums, exact. */
static float result_contrast(fm_tracker *t, const fm__stage *st, const float *x, const fm_image *img,
                             const fm__camera *cam)
{
    project_points(t, st, x, cam);
    t->xy_points = st->n_points;
    sample_points(t, img, st->n_points);
    uint32_t s1 = 0, s2 = 0;
    for (int p = 0; p < st->n_points; p++) {
        s1 += t->v[p];
        s2 += (uint32_t)t->v[p] * t->v[p];
    }
    const double n = (double)st->n_points, mean = (double)s1 / n;
    double var = (double)s2 / n - mean * mean;
    return var > 0 ? (float)sqrt(var) : 0.0f;
}

/* The face verifier's margin at motion x (docs/runtime.md): its points
 * projected and sampled as a stage's, hist-normalized when the model is,
 * verify_ferns pixel-pair ferns each adding one int16 score; (sum -
 * threshold) in score units. Integer sums, exact; a few microseconds. */
static float verify_margin(fm_tracker *t, const float *x, const fm_image *img, const fm__camera *cam)
{
    const fm_model *m = t->m;
    const fm__stage *st = &m->verify_points;
    project_points(t, st, x, cam);
    sample_points(t, img, st->n_points);
    const uint8_t *v = normalize_samples(t, st->n_points);
    const int depth = m->verify_depth;
    const size_t nb = (size_t)1 << depth;
    int32_t sum = 0;
    t->k.fern_bins(v, m->verify_pairs, m->verify_thresh, m->verify_ferns, depth, t->bins);
    for (int k = 0; k < m->verify_ferns; k++)
        sum += m->verify_score[(size_t)k * nb + (size_t)t->bins[k]];
    return (float)((double)sum - (double)m->verify_threshold) * m->verify_unit;
}

/* A new frame's pixels come from memory, and the sampler's scattered loads
 * of them wait on one miss after another. The first stage's points at the
 * last result (t->xy, left by result_contrast) span the face: one load per
 * cache line of that box (an eighth wider each way), row by row, runs ahead
 * of the hardware prefetcher, and the samples then hit the cache (about
 * 0.01-0.02 ms of a 0.27 ms frame on the EPYC of docs/runtime.md; software
 * prefetches of the same lines gained nothing there). Reads only; the
 * results do not depend on it. */
static void touch_face_region(fm_tracker *t, const fm_image *img)
{
    if (t->xy_points <= 0)
        return;
    int32_t x0 = INT32_MAX, x1 = INT32_MIN, y0 = INT32_MAX, y1 = INT32_MIN;
    for (int p = 0; p < t->xy_points; p++) {
        const int32_t x = t->xy[2 * p] >> FM_SAMPLE_FRAC_BITS, y = t->xy[2 * p + 1] >> FM_SAMPLE_FRAC_BITS;
        x0 = x < x0 ? x : x0;
        x1 = x > x1 ? x : x1;
        y0 = y < y0 ? y : y0;
        y1 = y > y1 ? y : y1;
    }
    /* the box with a margin, clamped on both sides: the last result may lie
     * partly or wholly off the frame (a face leaving it, a diverged pass) */
    const int64_t mx = ((int64_t)x1 - x0) / 8 + 2, my = ((int64_t)y1 - y0) / 8 + 2;
    const int64_t w1 = img->width - 1, h1 = img->height - 1;
    const int64_t bx0 = (int64_t)x0 - mx, by0 = (int64_t)y0 - my, bx1 = (int64_t)x1 + mx,
                  by1 = (int64_t)y1 + my;
    if (bx1 < 0 || by1 < 0 || bx0 > w1 || by0 > h1)
        return; /* nothing of the frame near the face */
    x0 = (int32_t)(bx0 < 0 ? 0 : bx0);
    y0 = (int32_t)(by0 < 0 ? 0 : by0);
    x1 = (int32_t)(bx1 > w1 ? w1 : bx1);
    y1 = (int32_t)(by1 > h1 ? h1 : by1);
    const ptrdiff_t b0 = (ptrdiff_t)x0 * img->pixel_step, b1 = (ptrdiff_t)x1 * img->pixel_step;
    unsigned sum = 0;
    for (int32_t y = y0; y <= y1; y++) {
        const uint8_t *row = img->data + (ptrdiff_t)y * img->stride;
        for (ptrdiff_t b = b0; b < b1; b += 64)
            sum += row[b];
        sum += row[b1];
    }
    t->touch = sum; /* kept, so the loads are */
}

/* One regression pass on img from t->x; updates t->x and fills r. */
static fm_status track_pass(fm_tracker *t, const fm_image *img, fm_result *r)
{
    const fm_model *m = t->m;
    const int L = t->cfg.n_init, dim = m->dim, ne = m->n_expr, nl = m->n_landmarks;
    fm__camera cam;
    frame_camera(m, img->width, img->height, &cam);
    touch_face_region(t, img);
    initial_vectors(t, t->x, L);
    /* stages outer: the L vectors are independent, and the L passes through
     * one stage mostly select the same bin rows (similar shapes, same
     * features), which then come from L1/L2 instead of the whole model's
     * megabytes once per vector */
    for (int s = 0; s < m->n_stages; s++)
        for (int l = 0; l < L; l++)
            run_stage(t, &m->stages[s], img, &cam, t->xl + (size_t)l * (size_t)m->dim_pad);
    float xm[FM__DIM_MAX], col[FM_MAX_L];
    for (int d = 0; d < dim; d++) {
        for (int l = 0; l < L; l++)
            col[l] = t->xl[(size_t)l * (size_t)m->dim_pad + (size_t)d];
        xm[d] = median_of(col, L);
    }
    fm__quat_normalize(xm + ne);

    /* landmarks of the median, and the spread of the L results around them */
    int inside = project_landmarks(m, t, xm, &cam, img->width, img->height, t->lm3, r->landmarks);
    double ss = 0;
    int cnt = 0;
    for (int l = 0; l < L && L > 1; l++) {
        project_landmarks(m, t, t->xl + (size_t)l * (size_t)m->dim_pad, &cam, img->width, img->height,
                          t->lm3, t->lm_l);
        for (int k = 0; k < 2 * nl; k++) {
            float d = t->lm_l[k] - r->landmarks[k];
            if (d == d) {
                ss += (double)d * d;
                cnt++;
            }
        }
    }
    float spread = cnt ? (float)sqrt(2.0 * ss / cnt) : 0.0f;
    /* the spread and the inside count use the fixed points (as the L results
     * do); the reported contour landmarks follow the silhouette */
    contour_select(m, xm, &cam, r->landmarks);
    r->n_landmarks = nl;
    r->spread_px = spread;
    float rel = spread / (0.25f * t->cfg.lost_spread_px);
    r->confidence = 1.0f / (1.0f + rel * rel);
    to_motion(m, xm, &r->motion);
    const int finite = finite_vec(xm, dim);
    /* before result_contrast: that leaves stage 0's points in t->xy for
     * touch_face_region */
    r->verify = m->verify_ferns > 0 && finite ? verify_margin(t, xm, img, &cam) : 0.0f;
    r->contrast = m->n_stages > 0 ? result_contrast(t, &m->stages[0], xm, img, &cam) : 0.0f;
    /* a finite motion can still put landmarks behind the camera or at
     * infinity (a model whose finite values overflow in the projection):
     * such a result is no face, whatever the spread says */
    int lost = !finite || !finite_vec(r->landmarks, 2 * nl) || !(xm[ne + 6] < -1.0f) ||
               spread > t->cfg.lost_spread_px ||
               (float)(nl - inside) > t->cfg.lost_outside * (float)nl ||
               (m->n_stages > 0 && r->contrast < t->cfg.lost_contrast) ||
               (m->verify_ferns > 0 && t->cfg.verify && t->verify_phase != FM__VERIFY_SCORING &&
                (t->verify_phase == FM__VERIFY_START || !(r->confidence >= t->cfg.verify_confidence)) &&
                !(r->verify >= t->cfg.verify_bias));
    if (lost) {
        r->state = FM_STATE_LOST;
        t->state = FM_STATE_LOST;
        return FM_E_LOST;
    }
    memcpy(t->x, xm, (size_t)dim * sizeof(float));
    r->state = FM_STATE_TRACKED;
    t->state = FM_STATE_TRACKED;
    return FM_OK;
}

/* The temporal filter (track/smooth.h) on a tracked result r: r->motion
 * and r->landmarks become those of the filtered motion (the spread,
 * confidence, contrast and loss stay those of the raw result: they judge the
 * regression). The filter only reports: the next frame regresses from the
 * raw motion t->x, as without it. Feeding the filtered motion back instead
 * was measured worse on the cross-validated Talking Face benchmark on both
 * counts (more jitter on still frames and more error on moving ones,
 * docs/runtime.md): the regression is trained to start from a previous
 * result of its own, not from a lagging average. */
static void smooth_result(fm_tracker *t, const fm_image *img, fm_result *r)
{
    const fm_model *m = t->m;
    fm__camera cam;
    frame_camera(m, img->width, img->height, &cam);
    float xf[FM__DIM_MAX];
    r->smooth_weight = fm__smooth_apply(&t->smooth, t->cfg.smooth, cam.focal, m->n_expr, t->x, xf);
    project_landmarks(m, t, xf, &cam, img->width, img->height, t->lm3, r->landmarks);
    contour_select(m, xf, &cam, r->landmarks);
    to_motion(m, xf, &r->motion);
}

/* The model's 2D landmark refinement (refine2d.h) of a tracked result's
 * landmarks, in the frame of its (reported) motion: per stage, the points
 * around the current landmarks sampled and normalized as a regression
 * stage's, its ferns' bin rows summed as integers, the sums (one native step
 * is unit[d]) moving the landmarks. With cfg.refine2d_smooth, the reported landmarks
 * take the moves of all stages filtered over time (the stages themselves
 * work on this frame's). The float reference path sums the same integers:
 * they are exact. */
static void refine2d_landmarks(fm_tracker *t, const fm_image *img, fm_result *r)
{
    const fm_model *m = t->m;
    fm__camera cam;
    frame_camera(m, img->width, img->height, &cam);
    fm__refine2d_frame fr;
    if (!fm__refine2d_frame_init(&fr, r->motion.rot, r->motion.trans, cam.focal))
        return;
    const int nl = m->n_landmarks, depth = m->refine2d_depth, dim_pad = m->refine2d_dim_pad;
    float *move = t->r2d_move, *step = t->r2d_step;
    memcpy(t->r2d_base, r->landmarks, (size_t)(2 * nl) * sizeof(float));
    for (int i = 0; i < 2 * nl; i++)
        move[i] = 0.0f;
    for (int s = 0; s < m->n_refine2d; s++) {
        const fm__stage *st = &m->refine2d[s];
        fm__refine2d_points(&fr, r->landmarks, st->point_lm, st->point_off, st->n_points, t->xy);
        sample_points(t, img, st->n_points);
        const uint8_t *v = normalize_samples(t, st->n_points);
        t->k.fern_bins(v, st->pairs, st->thresh, st->n_ferns, depth, t->bins);
        /* a row is the stage's 2N moves, or in a basis stage its rank
         * coefficients (row_len of either) */
        const int row_len = st->row_len;
        const size_t fern_len = ((size_t)1 << depth) * (size_t)row_len;
        int32_t *acc = t->racc;
        for (int i = 0; i < row_len; i++)
            acc[i] = 0;
        const size_t vbytes = st->bins8 ? 1 : 2;
        const int8_t *base = st->bins8 ? st->bins8 : (const int8_t *)(const void *)st->bins16;
        const int8_t **rows = t->rows;
        for (int k = 0; k < st->n_ferns; k++)
            rows[k] = base + ((size_t)k * fern_len + (size_t)t->bins[k] * (size_t)row_len) * vbytes;
        if (st->bins8) {
            /* in slices of at most 64 outputs, the width the SIMD row kernels
             * keep in registers (wider rows take their slower fallback);
             * every output is independent, so the sums are the same */
            for (int d0 = 0; d0 < row_len; d0 += 64) {
                if (d0 > 0)
                    for (int k = 0; k < st->n_ferns; k++)
                        rows[k] += 64;
                const int w = row_len - d0 < 64 ? row_len - d0 : 64;
                t->k.accumulate_rows8(acc + d0, rows, st->lshift, st->n_ferns, w, 0, t->lo, t->hi);
            }
        } else {
            for (int k = 0; k < st->n_ferns; k++)
                t->k.accumulate(acc, (const int16_t *)(const void *)rows[k], row_len, 0, t->lo, t->hi);
        }
        /* the integer sums are exact; the moves are their values, or the
         * coefficients expanded once on the basis scaled by their units */
        if (st->rank) {
            float *coef = t->basis_coef;
            for (int j = 0; j < st->rank; j++)
                coef[j] = (float)acc[j];
            t->k.blend(step, zero_moves, st->basis_n, dim_pad, t->basis_idx, coef, st->rank, dim_pad);
        } else {
            for (int i = 0; i < 2 * nl; i++)
                step[i] = (float)acc[i] * st->unit[i];
        }
        for (int k = 0; k < nl; k++) {
            fm__refine2d_move(&fr, step + 2 * k, 1, r->landmarks + 2 * k);
            move[2 * k] += step[2 * k];
            move[2 * k + 1] += step[2 * k + 1];
        }
        /* these points span the face too: touch_face_region's box */
        t->xy_points = st->n_points;
    }
    if (t->cfg.refine2d_smooth > 0) {
        fm__smooth_moves(&t->smooth, t->cfg.refine2d_smooth, fr.s, 2 * nl, move, move);
        memcpy(r->landmarks, t->r2d_base, (size_t)(2 * nl) * sizeof(float));
        fm__refine2d_move(&fr, move, nl, r->landmarks);
    }
}

/* st, or FM_E_LOST (r and the tracker then lost) when st is FM_OK and the
 * motion t->x jumped from the translation T0 (cfg.lost_jump = J > 0):
 * across the view by more than J face sizes, or in depth by more than J / 2
 * of the distance (the face's image grew or shrank by that share: 25 % at
 * the default, where an absolute depth would be too tight far from the
 * camera and too loose near it). */
static fm_status lost_if_jumped(fm_tracker *t, fm_result *r, const float T0[3], fm_status st)
{
    const float J = t->cfg.lost_jump, *T = t->x + t->m->n_expr + 4;
    const float dx = T[0] - T0[0], dy = T[1] - T0[1], dz = T[2] - T0[2];
    if (st != FM_OK || !(J > 0) ||
        (sqrtf(dx * dx + dy * dy) <= J * t->face_cm && fabsf(dz) <= 0.5f * J * fabsf(T0[2])))
        return st;
    r->state = FM_STATE_LOST;
    t->state = FM_STATE_LOST;
    return FM_E_LOST;
}

fm_status fm_track(fm_tracker *t, const fm_image *img, fm_result *result)
{
    if (!t)
        return FM_E_ARG;
    fm_result *r = result ? result : &t->scratch;
    if (fm_image_check(img) != FM_OK)
        return FM_E_IMAGE;
    footprint_reset(t, img);
    if (t->state != FM_STATE_TRACKED) {
        memset(r, 0, sizeof *r);
        r->state = t->state;
        r->frame = t->frame;
        r->smooth_weight = 1.0f;
        return t->state == FM_STATE_LOST ? FM_E_LOST : FM_E_NOT_STARTED;
    }
    /* A fast motion (the face jumped between frames) is followed only part
     * of the way by one pass, and that partial result may still look like a
     * face to the verifier: when the result moved more than cfg.refine_px
     * across the image, the regression runs once more from it, and the
     * second pass decides. */
    const fm_model *m = t->m;
    const int ne = m->n_expr;
    float T0[3]; /* the previous frame's translation */
    memcpy(T0, t->x + ne + 4, sizeof T0);
    fm_status st = track_pass(t, img, r);
    if (st == FM_OK && t->cfg.refine_px > 0) {
        fm__camera cam;
        frame_camera(m, img->width, img->height, &cam);
        const float dx = t->x[ne + 4] - T0[0], dy = t->x[ne + 5] - T0[1], depth = -t->x[ne + 6];
        const float moved_px = cam.focal * sqrtf(dx * dx + dy * dy) / depth;
        if (moved_px > t->cfg.refine_px)
            st = track_pass(t, img, r);
    }
    st = lost_if_jumped(t, r, T0, st); /* the regression left the face */
    r->frame = ++t->frame;
    r->raw_motion = r->motion;
    r->smooth_weight = 1.0f;
    if (st != FM_OK) {
        fm__smooth_reset(&t->smooth); /* a start follows: a new stream */
        return st;
    }
    if (t->cfg.smooth > 0)
        smooth_result(t, img, r);
    if (t->cfg.refine2d && m->n_refine2d > 0)
        refine2d_landmarks(t, img, r);
    return st;
}

/* ---- start ---------------------------------------------------------------- */

/* The regression passes of a start, the verifier deciding (phase
 * FM__VERIFY_START) or only scoring (FM__VERIFY_SCORING); *margin gets its
 * margin of the last pass (0 without passes or a verifier). A start from
 * landmarks or a motion (near: 1) knows where the face is, so a result that
 * jumped from it (cfg.lost_jump) is lost, as in fm_track; a box or a search
 * may be far off. */
static fm_status start_passes(fm_tracker *t, const fm_image *img, int phase, float *margin, int near)
{
    float T0[3];
    memcpy(T0, t->x + t->m->n_expr + 4, sizeof T0);
    fm__smooth_reset(&t->smooth);
    t->state = FM_STATE_TRACKED;
    t->xy_points = 0; /* a new start: the old sample points may lie off this frame */
    fm_result *r = &t->scratch;
    r->verify = 0.0f;
    fm_status st = FM_OK;
    t->verify_phase = phase;
    for (int i = 0; i < t->cfg.start_passes && st == FM_OK; i++)
        st = track_pass(t, img, r);
    if (near)
        st = lost_if_jumped(t, r, T0, st);
    t->verify_phase = FM__VERIFY_TRACKING;
    t->frame = 0;
    if (margin)
        *margin = r->verify;
    return st;
}

/* Solve the n x n system A z = b in place (Gaussian elimination with partial
 * pivoting); returns 0 when singular. */
static int solve_small(double *A, double *b, int n)
{
    for (int c = 0; c < n; c++) {
        int piv = c;
        for (int r = c + 1; r < n; r++)
            if (fabs(A[r * n + c]) > fabs(A[piv * n + c]))
                piv = r;
        if (!(fabs(A[piv * n + c]) > 1e-12))
            return 0;
        if (piv != c) {
            for (int k = 0; k < n; k++) {
                double tmp = A[c * n + k];
                A[c * n + k] = A[piv * n + k];
                A[piv * n + k] = tmp;
            }
            double tb = b[c];
            b[c] = b[piv];
            b[piv] = tb;
        }
        for (int r = c + 1; r < n; r++) {
            double f = A[r * n + c] / A[c * n + c];
            for (int k = c; k < n; k++)
                A[r * n + k] -= f * A[c * n + k];
            b[r] -= f * b[c];
        }
    }
    for (int c = n - 1; c >= 0; c--) {
        double s = b[c];
        for (int k = c + 1; k < n; k++)
            s -= A[c * n + k] * b[k];
        b[c] = s / A[c * n + c];
    }
    return 1;
}

/* The residual of landmark k for the rigid pose rg at neutral expression
 * against xy: 0, 0 for a missing landmark, 1e4, 1e4 behind the camera. */
static void pose_residual_k(const fm_model *m, const fm__camera *cam, const fm__rigid *rg,
                            const float *xy, int k, double res[2])
{
    float p[3], uv[2] = {0, 0};
    res[0] = res[1] = 0;
    if (xy[2 * k] == xy[2 * k] && xy[2 * k + 1] == xy[2 * k + 1]) {
        fm__rigid_apply(rg, m->b0 + 3 * k, p);
        if (fm__project(cam, p, uv)) {
            res[0] = (double)uv[0] - xy[2 * k];
            res[1] = (double)uv[1] - xy[2 * k + 1];
        } else {
            res[0] = res[1] = 1e4;
        }
    }
}

/* The squared error of the pose rg (the residuals of every landmark). */
static double pose_error(const fm_model *m, const fm__camera *cam, const fm__rigid *rg, const float *xy)
{
    double e = 0;
    for (int k = 0; k < m->n_landmarks; k++) {
        double r[2];
        pose_residual_k(m, cam, rg, xy, k, r);
        e += r[0] * r[0] + r[1] * r[1];
    }
    return e;
}

/* rg = (q, T) moved by dz (an axis-angle rotation, a translation). */
static void apply_delta(const fm__rigid *in, const double *dz, fm__rigid *out)
{
    float ax[3] = {(float)dz[0], (float)dz[1], (float)dz[2]};
    float ang = sqrtf(ax[0] * ax[0] + ax[1] * ax[1] + ax[2] * ax[2]), dq[4];
    fm__quat_from_axis_angle(ax, ang, dq);
    fm__quat_mul(dq, in->rot, out->rot);
    fm__quat_normalize(out->rot);
    for (int c = 0; c < 3; c++)
        out->trans[c] = in->trans[c] + (float)dz[3 + c];
}

#if defined(__GNUC__)
#define FM_NOINLINE __attribute__((noinline))
#else
#define FM_NOINLINE
#endif
static FM_NOINLINE int fit_pose(const fm_model *m, const fm__camera *cam, const float *xy, fm__rigid *pose);

fm_status fm_tracker_start_landmarks(fm_tracker *t, const fm_image *img, const float *xy, int n)
{
    if (!t || !xy)
        return FM_E_ARG;
    const fm_model *m = t->m;
    if (n != m->n_landmarks)
        return FM_E_ARG;
    if (fm_image_check(img) != FM_OK)
        return FM_E_IMAGE;
    footprint_reset(t, img);
    int valid = 0;
    double cu = 0, cv = 0, cx3 = 0, cy3 = 0;
    for (int k = 0; k < n; k++)
        if (xy[2 * k] == xy[2 * k] && xy[2 * k + 1] == xy[2 * k + 1]) {
            if (!(fabsf(xy[2 * k]) < 1e6f && fabsf(xy[2 * k + 1]) < 1e6f))
                return FM_E_ARG;
            valid++;
            cu += xy[2 * k];
            cv += xy[2 * k + 1];
            cx3 += m->b0[3 * k];
            cy3 += m->b0[3 * k + 1];
        }
    if (valid < 6)
        return FM_E_ARG;
    cu /= valid;
    cv /= valid;
    cx3 /= valid;
    cy3 /= valid;
    double s2 = 0, s3 = 0;
    for (int k = 0; k < n; k++)
        if (xy[2 * k] == xy[2 * k] && xy[2 * k + 1] == xy[2 * k + 1]) {
            s2 += hypot(xy[2 * k] - cu, xy[2 * k + 1] - cv);
            s3 += hypot(m->b0[3 * k] - cx3, m->b0[3 * k + 1] - cy3);
        }
    if (!(s2 > 1e-3 && s3 > 1e-6))
        return FM_E_NUMERIC;
    fm__camera cam;
    frame_camera(m, img->width, img->height, &cam);
    fm__rigid pose = {{1, 0, 0, 0}, {0, 0, 0}};
    float Z = (float)(-(double)cam.focal * s3 / s2);
    pose.trans[2] = Z;
    pose.trans[0] = (float)((cu - cam.cx) * -Z / cam.focal - cx3);
    pose.trans[1] = (float)(-(cv - cam.cy) * -Z / cam.focal - cy3);
    if (!fit_pose(m, &cam, xy, &pose))
        return FM_E_NUMERIC;
    memset(t->x, 0, sizeof t->x);
    memcpy(t->x + m->n_expr, pose.rot, sizeof pose.rot);
    memcpy(t->x + m->n_expr + 4, pose.trans, sizeof pose.trans);
    return start_passes(t, img, FM__VERIFY_START, NULL, 1);
}

/* Gauss-Newton / Levenberg-Marquardt on the 6 rigid parameters of *pose
 * against the landmarks xy, the normal equations summed landmark by landmark
 * (the Jacobian's two rows of each from forward differences; no 2 n x 6
 * arrays on the stack: the same sums in the same order as over whole
 * columns). Not inlined, so its frame is off the stack during the passes
 * (FM_STACK_BYTES). 0 when the fit is not finite or not in front. */
static FM_NOINLINE int fit_pose(const fm_model *m, const fm__camera *cam, const float *xy, fm__rigid *pose_io)
{
    const int n = m->n_landmarks;
    fm__rigid pose = *pose_io;
    double e = pose_error(m, cam, &pose, xy), lambda = 1e-3;
    for (int it = 0; it < 30; it++) {
        fm__rigid moved[6];
        for (int j = 0; j < 6; j++) {
            double dz[6] = {0, 0, 0, 0, 0, 0};
            dz[j] = j < 3 ? 1e-3 : 1e-2;
            apply_delta(&pose, dz, &moved[j]);
        }
        double A[36] = {0}, g[6] = {0};
        for (int k = 0; k < n; k++) {
            double res[2], J[6][2];
            pose_residual_k(m, cam, &pose, xy, k, res);
            for (int j = 0; j < 6; j++) {
                const double h = j < 3 ? 1e-3 : 1e-2;
                double res2[2];
                pose_residual_k(m, cam, &moved[j], xy, k, res2);
                J[j][0] = (res2[0] - res[0]) / h;
                J[j][1] = (res2[1] - res[1]) / h;
            }
            for (int a = 0; a < 6; a++)
                for (int i = 0; i < 2; i++) {
                    g[a] -= J[a][i] * res[i];
                    for (int b = 0; b < 6; b++)
                        A[a * 6 + b] += J[a][i] * J[b][i];
                }
        }
        for (int a = 0; a < 6; a++)
            A[a * 6 + a] *= 1.0 + lambda;
        if (!solve_small(A, g, 6))
            break;
        fm__rigid next;
        apply_delta(&pose, g, &next);
        double e2 = pose_error(m, cam, &next, xy);
        if (e2 < e) {
            pose = next;
            double rel = (e - e2) / (e + 1e-12);
            e = e2;
            lambda *= 0.3;
            if (rel < 1e-7)
                break;
        } else {
            lambda *= 10;
            if (lambda > 1e8)
                break;
        }
    }
    if (!(e == e) || !(pose.trans[2] < -1.0f))
        return 0;
    *pose_io = pose;
    return 1;
}

/* The end of a start that chose among hypotheses: from the best one (found:
 * 0 when none tracked), cfg.start_passes more passes with the verifier on
 * decide TRACKED or LOST. */
static fm_status refine_best(fm_tracker *t, const fm_image *img, const float *best_x, int found)
{
    t->frame = 0;
    if (!found) {
        t->state = FM_STATE_LOST;
        return FM_E_LOST;
    }
    memcpy(t->x, best_x, (size_t)t->m->dim * sizeof(float));
    return start_passes(t, img, FM__VERIFY_START, NULL, 0);
}

/* t->x = a frontal neutral face filling the box (the model's landmark width
 * spans w). FM_OK or FM_E_NUMERIC. */
static fm_status box_motion(fm_tracker *t, const fm_image *img, float x, float y, float w, float h)
{
    const fm_model *m = t->m;
    float mn[2] = {INFINITY, INFINITY}, mx[2] = {-INFINITY, -INFINITY};
    for (int k = 0; k < m->n_landmarks; k++)
        for (int c = 0; c < 2; c++) {
            float v = m->b0[3 * k + c];
            mn[c] = v < mn[c] ? v : mn[c];
            mx[c] = v > mx[c] ? v : mx[c];
        }
    float width_cm = mx[0] - mn[0];
    if (!(width_cm > 1e-3f))
        return FM_E_NUMERIC;
    fm__camera cam;
    frame_camera(m, img->width, img->height, &cam);
    float Z = -cam.focal * width_cm / w;
    float bu = x + 0.5f * w, bv = y + 0.5f * h;
    memset(t->x, 0, sizeof t->x);
    float *q = t->x + m->n_expr, *T = q + 4;
    q[0] = 1;
    T[2] = Z;
    T[0] = (bu - cam.cx) * -Z / cam.focal - 0.5f * (mn[0] + mx[0]);
    T[1] = -(bv - cam.cy) * -Z / cam.focal - 0.5f * (mn[1] + mx[1]);
    return FM_OK;
}

fm_status fm_tracker_start_box(fm_tracker *t, const fm_image *img, float x, float y, float w, float h)
{
    if (!t)
        return FM_E_ARG;
    if (fm_image_check(img) != FM_OK)
        return FM_E_IMAGE;
    footprint_reset(t, img);
    if (!(w > 1 && h > 1 && w < 1e6f && h < 1e6f && fabsf(x) < 1e6f && fabsf(y) < 1e6f))
        return FM_E_ARG;
    const int n_hyp = t->m->verify_ferns > 0 && t->cfg.verify ? t->cfg.start_hypotheses : 1;
    if (n_hyp == 1) {
        fm_status st = box_motion(t, img, x, y, w, h);
        return st != FM_OK ? st : start_passes(t, img, FM__VERIFY_START, NULL, 0);
    }
    /* Hypotheses around a rough box: sizes 1, 0.7, 1.4 times the box, each
     * at the box centre and shifted by 0.22 of that size in x, y or both;
     * the most likely first (cfg.start_hypotheses takes a prefix). The
     * regression pulls a start in from boxes about 0.8-1.15x the face and
     * shifted by up to a fifth of it (test_verify); these cover boxes
     * 0.7-1.5x the face shifted by a quarter. */
    static const float sizes[3] = {1.0f, 0.7f, 1.4f};
    static const signed char pos[9][2] = {{0, 0},  {-1, 0}, {1, 0},  {0, -1}, {0, 1},
                                          {-1, -1}, {1, -1}, {-1, 1}, {1, 1}};
    const int dim = t->m->dim;
    float best_x[FM__DIM_MAX], best = -INFINITY;
    /* every hypothesis scored after its passes, the verifier not yet
     * deciding (FM__VERIFY_SCORING) */
    for (int i = 0; i < n_hyp; i++) {
        const float k = sizes[i / 9], cx = x + 0.5f * w + 0.22f * k * w * (float)pos[i % 9][0],
                    cy = y + 0.5f * h + 0.22f * k * h * (float)pos[i % 9][1];
        fm_status st = box_motion(t, img, cx - 0.5f * k * w, cy - 0.5f * k * h, k * w, k * h);
        if (st != FM_OK)
            return st;
        float margin;
        if (start_passes(t, img, FM__VERIFY_SCORING, &margin, 0) == FM_OK && margin > best) {
            best = margin;
            memcpy(best_x, t->x, (size_t)dim * sizeof(float));
        }
    }
    return refine_best(t, img, best_x, best > -INFINITY);
}

fm_status fm_tracker_start_search(fm_tracker *t, const fm_image *img)
{
    if (!t)
        return FM_E_ARG;
    if (fm_image_check(img) != FM_OK)
        return FM_E_IMAGE;
    footprint_reset(t, img);
    const int dim = t->m->dim, passes = (t->cfg.start_passes > 0 ? t->cfg.start_passes : 1) + 1;
    float best_x[FM__DIM_MAX], best = INFINITY;
    fm__smooth_reset(&t->smooth);
    fm_result *r = &t->scratch;
    /* with a verifier: every box scored by it, undecided until the best one's
     * refinement (as fm_tracker_start_box); without: the smallest spread */
    const int use_v = t->m->verify_ferns > 0 && t->cfg.verify;
    t->verify_phase = FM__VERIFY_SCORING;
    for (int si = 0; si < 4; si++) {
        const float w = (float)img->width * (0.2f + 0.12f * (float)si), step = w / 3.0f;
        for (float y = 0; y + w <= (float)img->height + 1.0f; y += step)
            for (float x = 0; x + w <= (float)img->width + 1.0f; x += step) {
                if (box_motion(t, img, x, y, w, w) != FM_OK) {
                    t->verify_phase = FM__VERIFY_TRACKING;
                    return FM_E_NUMERIC;
                }
                t->state = FM_STATE_TRACKED;
                fm_status st = FM_OK;
                for (int i = 0; i < passes && st == FM_OK; i++)
                    st = track_pass(t, img, r);
                const float bad = use_v ? -r->verify : r->spread_px;
                if (st == FM_OK && bad < best) {
                    best = bad;
                    memcpy(best_x, t->x, (size_t)dim * sizeof(float));
                }
            }
    }
    t->verify_phase = FM__VERIFY_TRACKING;
    if (use_v)
        return refine_best(t, img, best_x, best < INFINITY);
    t->frame = 0;
    if (!(best < INFINITY)) {
        t->state = FM_STATE_LOST;
        return FM_E_LOST;
    }
    memcpy(t->x, best_x, (size_t)dim * sizeof(float));
    t->state = FM_STATE_TRACKED;
    return FM_OK;
}

fm_status fm_tracker_start_motion(fm_tracker *t, const fm_image *img, const fm_motion *mo)
{
    if (!t || !mo || mo->n_expr != t->m->n_expr)
        return FM_E_ARG;
    if (fm_image_check(img) != FM_OK)
        return FM_E_IMAGE;
    footprint_reset(t, img);
    const int ne = t->m->n_expr;
    float x[FM__DIM_MAX];
    memcpy(x, mo->expr, (size_t)ne * sizeof(float));
    memcpy(x + ne, mo->rot, 4 * sizeof(float));
    memcpy(x + ne + 4, mo->trans, 3 * sizeof(float));
    if (!finite_vec(x, ne + 7) || !(x[ne + 6] < -1.0f))
        return FM_E_ARG;
    for (int e = 0; e < ne; e++)
        x[e] = x[e] < 0 ? 0 : (x[e] > 1 ? 1 : x[e]);
    fm__quat_normalize(x + ne);
    memset(t->x, 0, sizeof t->x);
    memcpy(t->x, x, (size_t)(ne + 7) * sizeof(float));
    return start_passes(t, img, FM__VERIFY_START, NULL, 1);
}
