/* Check suite: the setup fit (Eq. 1-4) on synthetic setups projected exactly
 * from known identity, expressions, poses and focal: noise-free and with 1 px
 * landmark noise; sliding silhouettes against fixed ones; the box QP. */
#include <check.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "face/procedural.h"
#include "fit_testface.h"
#include "trainer/fit.h"
#include "trainer/fit_internal.h"

typedef struct fit_eval {
    double focal_err;  /* relative */
    double mean_res;   /* px, mean over points of |r| */
    double rms_res;    /* px, per coordinate */
    double rot_max;    /* degrees, worst shot */
    double rot_mean;   /* degrees, mean over shots */
    double expr_mae;   /* over every shot and coefficient */
    double sil_res;    /* mean residual over silhouette landmarks */
} fit_eval;

static void run_fit(const fmf_face *f, const tf_setup *s, const fmt_fit_params *p,
                    fmt_fit_result *r, fit_eval *ev)
{
    fmt_fit_shot *shots = calloc((size_t)s->n_shots, sizeof *shots);
    for (int i = 0; i < s->n_shots; i++) {
        shots[i].landmarks = s->lm + (size_t)i * s->n_lm * 2;
        shots[i].prior_known = s->known[i];
        shots[i].expr_prior = s->prior + (size_t)i * s->n_expr;
    }
    char err[256] = "";
    fm_status st = fmt_fit(f, s->n_shots, shots, s->w, s->h, 0, p, r, err, sizeof err);
    ck_assert_msg(st == FM_OK, "fit failed: %s", err);
    free(shots);
    const int ne = s->n_expr, dim = ne + 7;
    memset(ev, 0, sizeof *ev);
    ev->focal_err = fabs(r->focal - s->focal) / s->focal;
    ev->mean_res = r->mean_res;
    double ss = 0, sil = 0;
    int nsil = 0;
    for (int i = 0; i < s->n_shots; i++) {
        const float *xt = s->x + (size_t)i * dim, *xf = r->x + (size_t)i * dim;
        float qi[4], d[4];
        fm__quat_conj(xt + ne, qi);
        fm__quat_mul(xf + ne, qi, d);
        double ang = fm__quat_angle(d) * 180 / M_PI;
        if (ang > ev->rot_max)
            ev->rot_max = ang;
        ev->rot_mean += ang / s->n_shots;
        for (int j = 0; j < ne; j++)
            ev->expr_mae += fabs(xt[j] - xf[j]);
        for (int k = 0; k < s->n_lm; k++) {
            double rr = r->point_res[(size_t)i * s->n_lm + k];
            ss += rr * rr;
            if (f->landmarks[k].silhouette) {
                sil += rr;
                nsil++;
            }
        }
    }
    ev->expr_mae /= (double)s->n_shots * (ne > 0 ? ne : 1);
    ev->rms_res = sqrt(ss / (2.0 * s->n_shots * s->n_lm));
    ev->sil_res = nsil ? sil / nsil : 0;
    fprintf(stderr,
            "fit: focal %.2f (truth %.2f, %.2f%%), mean residual %.4f px (rms/coord %.4f), "
            "rotation error mean %.3f worst %.3f deg, expression MAE %.4f, silhouette residual %.3f px, %d "
            "iterations\n",
            (double)r->focal, (double)s->focal, 100 * ev->focal_err, ev->mean_res, ev->rms_res,
            ev->rot_mean, ev->rot_max, ev->expr_mae, ev->sil_res, r->iterations);
}

START_TEST(test_fit_noise_free)
{
    fmf_face f;
    tf_build_face(&f);
    tf_setup s;
    tf_make_setup(&f, &s, 25, 720.0f, 0.0, 0, 11);
    fmt_fit_result r;
    fmt_fit_result_init(&r);
    fit_eval ev;
    run_fit(&f, &s, NULL, &r, &ev);
    ck_assert_msg(ev.focal_err < 0.03, "focal error %.2f%%", 100 * ev.focal_err);
    ck_assert_msg(ev.mean_res < 0.1, "mean residual %.4f px", ev.mean_res);
    ck_assert_msg(ev.rot_max < 1.0, "rotation error %.3f deg", ev.rot_max);
    ck_assert_msg(ev.expr_mae < 0.05, "expression MAE %.4f", ev.expr_mae);
    /* Identity close to the truth, and Eq. 3 outputs consistent. */
    double idmax = 0;
    for (int k = 0; k < f.n_id; k++)
        idmax = fmax(idmax, fabs(r.w_id[k] - s.w_id[k]));
    ck_assert_msg(idmax < 0.1, "identity error %.4f", idmax);
    ck_assert_int_eq(r.n_verts, f.n_verts);
    for (int k = 0; k < f.n_landmarks; k++) {
        float p[3];
        fmf_face_landmark_point(&f, k, r.w_id, NULL, p);
        for (int d = 0; d < 3; d++) {
            /* lm_b0 = Eq. 3 at the landmark + its offset, which exact labels keep near 0 */
            ck_assert_float_eq_tol(r.lm_b0[3 * k + d] - r.lm_offset[3 * k + d], p[d], 1e-4f);
            ck_assert_float_eq_tol(r.lm_offset[3 * k + d], 0.0f, 0.01f);
        }
    }
    ck_assert_float_eq_tol(r.lm_deltas[(1 * f.n_landmarks + 33) * 3 + 1],
                           r.deltas[(size_t)1 * f.n_verts * 3 + (size_t)f.landmarks[33].v[0] * 3 + 1],
                           1e-6f);
    /* Unit quaternions with w >= 0. */
    for (int i = 0; i < s.n_shots; i++) {
        const float *q = r.x + (size_t)i * (f.n_expr + 7) + f.n_expr;
        ck_assert_float_eq_tol(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3], 1.0f, 1e-5f);
        ck_assert(q[0] >= 0);
    }
    fmt_fit_result_free(&r);
    tf_setup_free(&s);
    fmf_face_free(&f);
}
END_TEST

/* Landmark offsets (lm_offset_prior): the fit's landmark map is wrong for four
 * points (each moved to the next vertex along theta, a map error of a few mm,
 * as a generic map has for a real user). Without offsets the residual of those
 * points stays; with them it mostly goes, and lm_b0 (map point + offset) moves
 * most of the way to the true landmark at the fitted identity. The offsets are
 * fitted after the focal and identity, which have absorbed a little of the map
 * error by then, so the recovery is not exact. */
START_TEST(test_fit_landmark_offsets)
{
    fmf_face f, fmap;
    tf_build_face(&f);
    tf_build_face(&fmap);
    tf_setup s;
    tf_make_setup(&f, &s, 25, 720.0f, 0.0, 0, 11);
    const int moved[4] = {14, 20, 28, 35};
    for (int m = 0; m < 4; m++) {
        fmf_landmark *lm = &fmap.landmarks[moved[m]];
        ck_assert(!lm->silhouette);
        for (int t = 0; t < 3; t++)
            lm->v[t] += 1;
    }
    fmt_fit_params p;
    fmt_fit_params_default(&p);
    double res_moved[2];
    float err_xy = 0, err_z = 0, shift = 0;
    for (int pass = 0; pass < 2; pass++) {
        p.lm_offset_prior = pass ? 200.0 : 0.0;
        fmt_fit_result r;
        fmt_fit_result_init(&r);
        fit_eval ev;
        run_fit(&fmap, &s, &p, &r, &ev);
        res_moved[pass] = 0;
        for (int m = 0; m < 4; m++) {
            const int k = moved[m];
            for (int i = 0; i < s.n_shots; i++)
                res_moved[pass] += r.point_res[(size_t)i * s.n_lm + k] / (4.0 * s.n_shots);
            if (!pass)
                continue;
            float want[3], mapped[3];
            fmf_face_landmark_point(&f, k, r.w_id, NULL, want);
            fmf_face_landmark_point(&fmap, k, r.w_id, NULL, mapped);
            err_xy = fmaxf(err_xy, hypotf(r.lm_b0[3 * k] - want[0], r.lm_b0[3 * k + 1] - want[1]));
            err_z = fmaxf(err_z, fabsf(r.lm_b0[3 * k + 2] - want[2]));
            shift = fmaxf(shift, hypotf(mapped[0] - want[0], mapped[1] - want[1]));
        }
        fmt_fit_result_free(&r);
    }
    fprintf(stderr, "landmark offsets: residual of the 4 mismapped points %.3f px -> %.3f px; "
                    "map error up to %.3f cm, recovered within %.3f cm in x, y and %.3f cm in z\n",
            res_moved[0], res_moved[1], (double)shift, (double)err_xy, (double)err_z);
    ck_assert_msg(res_moved[0] > 1.0, "the map error should show without offsets (%.3f px)", res_moved[0]);
    ck_assert_msg(res_moved[1] < 0.3 * res_moved[0], "offsets: %.3f -> %.3f px", res_moved[0], res_moved[1]);
    ck_assert_msg(err_xy < 0.4f * shift, "recovered point %.3f cm from the truth (map error %.3f cm)",
                  (double)err_xy, (double)shift);
    tf_setup_free(&s);
    fmf_face_free(&f);
    fmf_face_free(&fmap);
}
END_TEST

START_TEST(test_fit_noise_1px)
{
    fmf_face f;
    tf_build_face(&f);
    tf_setup s;
    tf_make_setup(&f, &s, 45, 820.0f, 1.0, 0, 23);
    fmt_fit_result r;
    fmt_fit_result_init(&r);
    fit_eval ev;
    run_fit(&f, &s, NULL, &r, &ev);
    ck_assert_msg(ev.focal_err < 0.03, "focal error %.2f%%", 100 * ev.focal_err);
    /* At the noise level. The noise is sigma = 1 px per coordinate, so the
     * noise itself has rms 1 px per coordinate and a mean length of
     * sqrt(pi / 2) = 1.253 px; the fit absorbs a little of it (its dof). */
    ck_assert_msg(ev.rms_res < 1.0 && ev.rms_res > 0.8, "rms residual %.4f px", ev.rms_res);
    ck_assert_msg(ev.mean_res < 1.2, "mean residual %.4f px", ev.mean_res);
    /* Not a bound of the issue, but a sanity check of the noisy poses. */
    ck_assert_msg(ev.rot_mean < 1.0 && ev.rot_max < 5.0, "rotation error mean %.3f worst %.3f deg",
                  ev.rot_mean, ev.rot_max);
    ck_assert_msg(ev.expr_mae < 0.06, "expression MAE %.4f", ev.expr_mae);
    fmt_fit_result_free(&r);
    tf_setup_free(&s);
    fmf_face_free(&f);
}
END_TEST

START_TEST(test_fit_known_focal_and_outliers)
{
    fmf_face f;
    tf_build_face(&f);
    tf_setup s;
    tf_make_setup(&f, &s, 15, 650.0f, 0.3, 0, 5);
    /* Mislabel shot 7: shift its mouth points by 12 px. */
    float *bad = s.lm + (size_t)7 * s.n_lm * 2;
    for (int k = 32; k < 40; k++)
        bad[2 * k] += 12;
    fmt_fit_params p;
    fmt_fit_params_default(&p);
    p.fit_focal = 0;
    fmt_fit_shot *shots = calloc((size_t)s.n_shots, sizeof *shots);
    for (int i = 0; i < s.n_shots; i++) {
        shots[i].landmarks = s.lm + (size_t)i * s.n_lm * 2;
        shots[i].prior_known = 1;
        shots[i].expr_prior = s.prior + (size_t)i * s.n_expr;
    }
    fmt_fit_result r;
    fmt_fit_result_init(&r);
    char err[256];
    ck_assert_int_eq(fmt_fit(&f, s.n_shots, shots, s.w, s.h, 650.0f, &p, &r, err, sizeof err),
                     FM_OK);
    ck_assert_float_eq(r.focal, 650.0f);
    int out[64];
    int n = fmt_fit_outliers(&r, 3.0f, 2.0f, out);
    ck_assert_int_eq(n, 1);
    ck_assert_int_eq(out[0], 7);
    /* The text dump. */
    const char *tmp = getenv("FM_TMP");
    char path[512];
    snprintf(path, sizeof path, "%s/fit_dump.txt", tmp ? tmp : "/tmp");
    ck_assert_int_eq(fmt_fit_write_text(&r, &f, NULL, path, err, sizeof err), FM_OK);
    FILE *fp = fopen(path, "r");
    ck_assert_ptr_nonnull(fp);
    char line[4096];
    int nshot = 0, have_focal = 0;
    while (fgets(line, sizeof line, fp)) {
        if (strncmp(line, "shot ", 5) == 0)
            nshot++;
        if (strncmp(line, "focal 650.0000", 14) == 0)
            have_focal = 1;
    }
    fclose(fp);
    ck_assert_int_eq(nshot, s.n_shots);
    ck_assert(have_focal);
    ck_assert_int_eq(fmt_fit_write_text(&r, &f, NULL, "/nonexistent-dir/x.txt", err, sizeof err),
                     FM_E_IO);
    ck_assert(strstr(err, "/nonexistent-dir/x.txt") != NULL);
    free(shots);
    fmt_fit_result_free(&r);
    tf_setup_free(&s);
    fmf_face_free(&f);
}
END_TEST

START_TEST(test_fit_silhouette_sliding)
{
    /* Jaw landmarks observed on the true contour: sliding must do at least as
     * well as fixed vertices, overall and on the contour points. */
    fmf_face f;
    tf_build_face(&f);
    tf_setup s;
    tf_make_setup(&f, &s, 15, 760.0f, 0.0, 1, 31);
    fmt_fit_params p;
    fmt_fit_params_default(&p);
    fmt_fit_result rf, rs;
    fmt_fit_result_init(&rf);
    fmt_fit_result_init(&rs);
    fit_eval ef, es;
    p.silhouette = 0;
    run_fit(&f, &s, &p, &rf, &ef);
    p.silhouette = 1;
    run_fit(&f, &s, &p, &rs, &es);
    ck_assert_msg(es.sil_res <= ef.sil_res, "silhouette residual sliding %.3f > fixed %.3f",
                  es.sil_res, ef.sil_res);
    ck_assert_msg(es.mean_res <= ef.mean_res, "residual sliding %.3f > fixed %.3f", es.mean_res,
                  ef.mean_res);
    ck_assert_msg(es.rot_max <= ef.rot_max + 0.1, "rotation sliding %.3f, fixed %.3f", es.rot_max,
                  ef.rot_max);
    /* Some jaw landmark did slide. */
    int slid = 0;
    for (int i = 0; i < rs.n_shots; i++)
        for (int k = 0; k < rs.n_landmarks; k++)
            if (f.landmarks[k].silhouette &&
                rs.shot_lm[(size_t)i * rs.n_landmarks + k].v[0] != f.landmarks[k].v[0])
                slid++;
    ck_assert_int_gt(slid, 0);
    fmt_fit_result_free(&rf);
    fmt_fit_result_free(&rs);
    tf_setup_free(&s);
    fmf_face_free(&f);
}
END_TEST

START_TEST(test_fit_motion_eq4)
{
    fmf_face f;
    tf_build_face(&f);
    tf_setup s;
    tf_make_setup(&f, &s, 10, 700.0f, 0.0, 0, 3);
    const int L = f.n_landmarks, ne = f.n_expr, dim = ne + 7;
    float *b0 = calloc((size_t)L * 3, sizeof *b0), *dl = calloc((size_t)ne * L * 3, sizeof *dl);
    for (int k = 0; k < L; k++) {
        fmf_face_landmark_point(&f, k, s.w_id, NULL, b0 + 3 * k);
        for (int j = 0; j < ne; j++) {
            float w[8] = {0}, p[3];
            w[j] = 1;
            fmf_face_landmark_point(&f, k, s.w_id, w, p);
            for (int d = 0; d < 3; d++)
                dl[((size_t)j * L + k) * 3 + d] = p[d] - b0[3 * k + d];
        }
    }
    int i = 20;
    float x[15] = {0};
    float res = fmt_fit_motion(b0, dl, ne, L, s.lm + (size_t)i * L * 2, s.w, s.h, 700.0f, NULL, 0,
                               x);
    ck_assert_msg(res >= 0 && res < 0.05, "residual %g", (double)res);
    const float *xt = s.x + (size_t)i * dim;
    for (int j = 0; j < ne; j++)
        ck_assert_float_eq_tol(x[j], xt[j], 0.02f);
    for (int k = 0; k < 3; k++)
        ck_assert_float_eq_tol(x[ne + 4 + k], xt[ne + 4 + k], 0.2f);
    ck_assert_float_eq(fmt_fit_motion(NULL, dl, ne, L, s.lm, s.w, s.h, 700, NULL, 0, x), -1.0f);
    free(b0);
    free(dl);
    tf_setup_free(&s);
    fmf_face_free(&f);
}
END_TEST

START_TEST(test_fit_procedural_head)
{
    /* The procedural head (27 expressions, 8 identity modes, 68 landmarks),
     * 60 shots, truth expressions perturbed from the requests. */
    fmf_face f;
    fmf_face_init(&f);
    char err[256];
    ck_assert_msg(fmf_face_synth(&f, 1, err, sizeof err) == FM_OK, "%s", err);
    for (int noisy = 0; noisy < 2; noisy++) {
        tf_setup s;
        tf_make_setup(&f, &s, 45, 760.0f, noisy ? 1.0 : 0.0, 0, 23);
        fmt_fit_result r;
        fmt_fit_result_init(&r);
        fit_eval ev;
        run_fit(&f, &s, NULL, &r, &ev);
        ck_assert_msg(ev.focal_err < 0.03, "focal error %.2f%%", 100 * ev.focal_err);
        if (!noisy) {
            ck_assert_msg(ev.mean_res < 0.1, "mean residual %.4f px", ev.mean_res);
            ck_assert_msg(ev.rot_max < 1.0, "rotation error %.3f deg", ev.rot_max);
            ck_assert_msg(ev.expr_mae < 0.05, "expression MAE %.4f", ev.expr_mae);
        } else {
            ck_assert_msg(ev.rms_res < 1.0 && ev.rms_res > 0.8, "rms residual %.4f", ev.rms_res);
            ck_assert_msg(ev.mean_res < 1.2, "mean residual %.4f px", ev.mean_res);
        }
        fmt_fit_result_free(&r);
        tf_setup_free(&s);
    }
    fmf_face_free(&f);
}
END_TEST

/* The linear test head as a FaceWarehouse-style core tensor: identity 0 is
 * the neutral (and each expression's full shape), identities 1.. the linear
 * modes; tensor expression 0 the neutral, e + 1 expression e. With w =
 * (1, w_lin) it is the linear model exactly. */
static void tensor_from_linear(const fmf_face *lin, fmf_face *t)
{
    const int nv = lin->n_verts, cid = lin->n_id + 1, cex = lin->n_expr + 1, ne = lin->n_expr;
    const size_t nv3 = (size_t)nv * 3;
    tf_build_face(t);
    free(t->id_basis);
    free(t->id_sigma);
    t->id_basis = NULL;
    t->id_sigma = NULL;
    t->n_id = 0;
    t->core_n_id = cid;
    t->core_n_expr = cex;
    t->core = calloc(nv3 * cid * cex, sizeof(float));
    t->core_u_exp = calloc((size_t)cex * ne, sizeof(float));
    for (size_t c = 0; c < nv3; c++)
        for (int i = 0; i < cid; i++)
            for (int e = 0; e < cex; e++) {
                float v = i == 0 ? lin->neutral[c] : lin->id_basis[(i - 1) * nv3 + c];
                if (i == 0 && e > 0)
                    v += lin->expr_basis[(e - 1) * nv3 + c];
                t->core[(c * cid + i) * cex + e] = v;
            }
    for (int j = 0; j < ne; j++)
        t->core_u_exp[(size_t)(j + 1) * ne + j] = 1.0f;
}

START_TEST(test_fit_core_tensor)
{
    fmf_face lin, ten;
    tf_build_face(&lin);
    tensor_from_linear(&lin, &ten);
    tf_setup s;
    tf_make_setup(&lin, &s, 25, 720.0f, 0.0, 0, 11);
    fmt_fit_result r;
    fmt_fit_result_init(&r);
    fit_eval ev;
    run_fit(&ten, &s, NULL, &r, &ev);
    ck_assert_msg(ev.focal_err < 0.03, "focal error %.2f%%", 100 * ev.focal_err);
    ck_assert_msg(ev.mean_res < 0.1, "mean residual %.4f px", ev.mean_res);
    ck_assert_msg(ev.rot_max < 1.0, "rotation error %.3f deg", ev.rot_max);
    ck_assert_msg(ev.expr_mae < 0.05, "expression MAE %.4f", ev.expr_mae);
    ck_assert_int_eq(r.n_id, lin.n_id + 1);
    /* Eq. 3 as written: B0 = C x2 w x3 u0 = w0 N + sum_i w_i id_i, and the
     * deltas w0 expr_j, from the fitted w. */
    const float w0 = r.w_id[0];
    for (int k = 0; k < lin.n_landmarks; k += 7) {
        float p[3], n[3];
        fmf_face_landmark_point(&lin, k, r.w_id + 1, NULL, p);
        fmf_face_landmark_point(&lin, k, NULL, NULL, n);
        for (int d = 0; d < 3; d++)
            ck_assert_float_eq_tol(r.lm_b0[3 * k + d] - r.lm_offset[3 * k + d], p[d] + (w0 - 1) * n[d], 1e-3f);
    }
    int v38 = lin.landmarks[38].v[0];
    ck_assert_float_eq_tol(r.lm_deltas[(size_t)38 * 3 + 1],
                           w0 * lin.expr_basis[(size_t)v38 * 3 + 1], 1e-4f);
    /* The gauge: the fitted neutral has the size of the model's neutral. */
    double cm[3] = {0, 0, 0}, cn[3] = {0, 0, 0}, sm = 0, sn = 0;
    const int L = lin.n_landmarks;
    float *nl = malloc((size_t)L * 3 * sizeof *nl);
    for (int k = 0; k < L; k++) {
        fmf_face_landmark_point(&lin, k, NULL, NULL, nl + 3 * k);
        for (int d = 0; d < 3; d++) {
            cm[d] += r.lm_b0[3 * k + d] / L;
            cn[d] += nl[3 * k + d] / L;
        }
    }
    for (int k = 0; k < L; k++)
        for (int d = 0; d < 3; d++) {
            sm += pow(r.lm_b0[3 * k + d] - cm[d], 2);
            sn += pow(nl[3 * k + d] - cn[d], 2);
        }
    free(nl);
    ck_assert_msg(fabs(sqrt(sm / sn) - 1) < 1e-3, "size ratio %g", sqrt(sm / sn));
    fmt_fit_result_free(&r);
    tf_setup_free(&s);
    fmf_face_free(&ten);
    fmf_face_free(&lin);
}
END_TEST

START_TEST(test_fit_rigid_only)
{
    /* A model with no identity modes and no expressions: poses and focal. */
    fmf_face f;
    tf_build_face(&f);
    tf_setup s;
    tf_make_setup(&f, &s, 0, 700.0f, 0.0, 0, 9);
    free(f.id_basis);
    free(f.id_sigma);
    free(f.expr_basis);
    free(f.expr_names);
    f.id_basis = f.id_sigma = f.expr_basis = NULL;
    f.expr_names = NULL;
    f.n_id = f.n_expr = 0;
    /* The truth used the identity: regenerate the landmarks without it. */
    tf_setup_free(&s);
    tf_make_setup(&f, &s, 0, 700.0f, 0.0, 0, 9);
    fmt_fit_result r;
    fmt_fit_result_init(&r);
    fit_eval ev;
    run_fit(&f, &s, NULL, &r, &ev);
    ck_assert_int_eq(r.n_expr, 0);
    ck_assert_int_eq(r.n_id, 0);
    ck_assert_msg(ev.focal_err < 0.01, "focal error %.2f%%", 100 * ev.focal_err);
    ck_assert_msg(ev.mean_res < 0.01, "mean residual %.4f px", ev.mean_res);
    ck_assert_msg(ev.rot_max < 0.1, "rotation error %.3f deg", ev.rot_max);
    fmt_fit_result_free(&r);
    tf_setup_free(&s);
    fmf_face_free(&f);
}
END_TEST

START_TEST(test_fit_threads_same_result)
{
    /* The per-shot loops run on threads; the result must not depend on how
     * many, bit for bit. */
    fmf_face f;
    tf_build_face(&f);
    tf_setup s;
    tf_make_setup(&f, &s, 10, 740.0f, 0.5, 1, 17);
    fmt_fit_params p;
    fmt_fit_params_default(&p);
    fmt_fit_result r1, r3;
    fmt_fit_result_init(&r1);
    fmt_fit_result_init(&r3);
    fit_eval ev;
    p.threads = 1;
    run_fit(&f, &s, &p, &r1, &ev);
    p.threads = 3;
    run_fit(&f, &s, &p, &r3, &ev);
    ck_assert(r1.focal == r3.focal);
    ck_assert(r1.energy == r3.energy);
    ck_assert_int_eq(r1.iterations, r3.iterations);
    ck_assert(!memcmp(r1.w_id, r3.w_id, (size_t)r1.n_id * sizeof(float)));
    ck_assert(!memcmp(r1.x, r3.x, (size_t)r1.n_shots * (r1.n_expr + 7) * sizeof(float)));
    for (int i = 0; i < r1.n_shots * r1.n_landmarks; i++) {
        const fmf_landmark *a = &r1.shot_lm[i], *b = &r3.shot_lm[i];
        ck_assert(!memcmp(a->v, b->v, sizeof a->v) && !memcmp(a->w, b->w, sizeof a->w));
    }
    fmt_fit_result_free(&r1);
    fmt_fit_result_free(&r3);
    tf_setup_free(&s);
    fmf_face_free(&f);
}
END_TEST

START_TEST(test_fit_bad_args)
{
    fmf_face f;
    tf_build_face(&f);
    fmt_fit_result r;
    fmt_fit_result_init(&r);
    char err[256];
    float lm[80 * 2] = {0};
    fmt_fit_shot sh = {lm, 0, NULL};
    ck_assert_int_eq(fmt_fit(&f, 0, &sh, 640, 480, 0, NULL, &r, err, sizeof err), FM_E_ARG);
    ck_assert_int_eq(fmt_fit(&f, 1, &sh, 1, 480, 0, NULL, &r, err, sizeof err), FM_E_ARG);
    lm[5] = NAN;
    ck_assert_int_eq(fmt_fit(&f, 1, &sh, 640, 480, 0, NULL, &r, err, sizeof err), FM_E_ARG);
    ck_assert(strstr(err, "landmark 2") != NULL);
    lm[5] = 0;
    float pr[8] = {0, 2, 0, 0, 0, 0, 0, 0};
    fmt_fit_shot sh2 = {lm, 1, pr};
    ck_assert_int_eq(fmt_fit(&f, 1, &sh2, 640, 480, 0, NULL, &r, err, sizeof err), FM_E_ARG);
    f.landmarks[3].v[1] = f.n_verts;
    ck_assert_int_eq(fmt_fit(&f, 1, &sh, 640, 480, 0, NULL, &r, err, sizeof err), FM_E_ARG);
    ck_assert(strstr(err, "landmark 3") != NULL);
    fmf_face_free(&f);
    fmf_face empty;
    fmf_face_init(&empty);
    ck_assert_int_eq(fmt_fit(&empty, 1, &sh, 640, 480, 0, NULL, &r, err, sizeof err), FM_E_ARG);
    ck_assert_int_eq(fmt_fit(NULL, 1, &sh, 640, 480, 0, NULL, &r, err, sizeof err), FM_E_ARG);
    /* An incomplete core tensor. */
    tf_build_face(&f);
    f.core_n_id = 2;
    f.n_id = 0;
    ck_assert_int_eq(fmt_fit(&f, 1, &sh, 640, 480, 0, NULL, &r, err, sizeof err), FM_E_ARG);
    ck_assert(strstr(err, "core tensor") != NULL);
    f.core_n_id = 0;
    f.n_id = 6;
    /* Degenerate landmarks (all at one pixel) must not crash or loop. */
    ck_assert_int_eq(fmt_fit(&f, 1, &sh, 640, 480, 0, NULL, &r, err, sizeof err), FM_OK);
    fmt_fit_result_free(&r);
    fmf_face_free(&f);
}
END_TEST

START_TEST(test_boxqp)
{
    /* min 0.5 x'Hx + g'x, H = [[2, 0.5], [0.5, 1]], g = (-4, 1), x in [0, 1]^2:
     * unconstrained optimum has x1 < 0, so x1 = 0 and x0 = min(1, 2) = 1. */
    double H[4] = {2, 0.5, 0.5, 1}, g[2] = {-4, 1}, lo[2] = {0, 0}, hi[2] = {1, 1},
           x[2] = {0.5, 0.5}, work[16];
    ck_assert_int_eq(fmt__boxqp(2, H, g, lo, hi, x, work), 0);
    ck_assert_double_eq_tol(x[0], 1.0, 1e-12);
    ck_assert_double_eq_tol(x[1], 0.0, 1e-12);
    /* Interior optimum: g = (-1, -0.5) -> x = H^-1 (1, 0.5) = (3/7, 2/7). */
    double g2[2] = {-1, -0.5};
    x[0] = x[1] = 0;
    ck_assert_int_eq(fmt__boxqp(2, H, g2, lo, hi, x, work), 0);
    ck_assert_double_eq_tol(x[0], 3.0 / 7.0, 1e-12);
    ck_assert_double_eq_tol(x[1], 2.0 / 7.0, 1e-12);
}
END_TEST

static Suite *fit_suite(void)
{
    Suite *s = suite_create("fit");
    TCase *tc = tcase_create("fit");
    tcase_set_timeout(tc, 120);
    tcase_add_test(tc, test_boxqp);
    tcase_add_test(tc, test_fit_bad_args);
    tcase_add_test(tc, test_fit_motion_eq4);
    tcase_add_test(tc, test_fit_noise_free);
    tcase_add_test(tc, test_fit_landmark_offsets);
    tcase_add_test(tc, test_fit_noise_1px);
    tcase_add_test(tc, test_fit_known_focal_and_outliers);
    tcase_add_test(tc, test_fit_silhouette_sliding);
    tcase_add_test(tc, test_fit_procedural_head);
    tcase_add_test(tc, test_fit_core_tensor);
    tcase_add_test(tc, test_fit_rigid_only);
    tcase_add_test(tc, test_fit_threads_same_result);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(fit_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
