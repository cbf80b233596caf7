/* output.c - CSV, JSONL and VMC outputs of fmtrack (see output.h). */
#include "output.h"

#include <errno.h>
#include <math.h>
#include <string.h>

#include "io/number.h"

fm_status fmtk_outputs_open(fmtk_outputs *o, const fmtk_output_opts *opt, int n_expr,
                            const char *const *expr_names, int n_landmarks, char *err,
                            size_t err_size)
{
    memset(o, 0, sizeof *o);
    o->osc.fd = -1;
    o->n_expr = n_expr;
    o->expr_names = expr_names;
    o->n_landmarks = opt->landmarks ? n_landmarks : 0;
    o->flush_each = opt->flush_each;
    if (opt->osc) {
        if (fmo_sender_open(&o->osc, opt->osc, err, err_size) != 0)
            return FM_E_ARG;
        o->osc_on = 1;
        fmk_map_build(&o->map, expr_names, n_expr);
    }
    fm_status st = FM_OK;
    if (opt->csv_path)
        st = fmio_csv_writer_open(opt->csv_path, FMIO_CSV_TRACK, n_expr, expr_names,
                                  o->n_landmarks, &o->csv, err, err_size);
    if (!st && opt->jsonl_path)
        st = fmio_out_open(opt->jsonl_path, FMIO_OUT_STDOUT, &o->jsonl, err, err_size);
    if (st)
        fmtk_outputs_discard(o);
    return st;
}

/* A number as the CSV writes it (fmio_format_g9: "%.9g"); JSON has no NaN
 * nor infinity: null. */
static void fmtk_json_value(FILE *f, float v)
{
    char buf[FMIO_G9_SIZE];
    if (isfinite(v)) {
        fmio_format_g9(buf, v);
        fputs(buf, f);
    } else {
        fputs("null", f);
    }
}

static void fmtk_json_num(FILE *f, const char *key, float v)
{
    fputs(",\"", f);
    fputs(key, f);
    fputs("\":", f);
    fmtk_json_value(f, v);
}

static void fmtk_json_key(FILE *f, const char *s)
{
    fputs(",\"", f);
    for (; *s; s++) {
        unsigned char c = (unsigned char)*s;
        if (c == '"' || c == '\\')
            fprintf(f, "\\%c", c);
        else if (c < 0x20)
            fprintf(f, "\\u%04x", c);
        else
            fputc(c, f);
    }
    fputs("\":", f);
}

int fmtk_jsonl_row(FILE *f, int n_expr, const char *const *names, int n_landmarks, long frame,
                   double time_s, const fm_result *res)
{
    const fm_motion *m = &res->motion;
    float ypr[3];
    fmio_quat_to_ypr_deg(m->rot, ypr);
    fprintf(f, "{\"frame\":%ld,\"time_s\":%.6f,\"status\":\"%s\"", frame, time_s,
            res->state == FM_STATE_TRACKED ? "tracked" : "lost");
    fmtk_json_num(f, "confidence", res->confidence);
    static const char *const pose[] = {"tx", "ty", "tz", "qw", "qx", "qy", "qz",
                                       "yaw_deg", "pitch_deg", "roll_deg"};
    const float pv[] = {m->trans[0], m->trans[1], m->trans[2], m->rot[0], m->rot[1],
                        m->rot[2],   m->rot[3],   ypr[0],      ypr[1],    ypr[2]};
    for (int i = 0; i < 10; i++)
        fmtk_json_num(f, pose[i], pv[i]);
    for (int i = 0; i < n_expr; i++) {
        fmtk_json_key(f, names[i]);
        fmtk_json_value(f, i < m->n_expr ? m->expr[i] : NAN);
    }
    for (int k = 0; k < n_landmarks; k++) {
        char kx[16], ky[16];
        snprintf(kx, sizeof kx, "x%d", k);
        snprintf(ky, sizeof ky, "y%d", k);
        int have = k < res->n_landmarks;
        fmtk_json_num(f, kx, have ? res->landmarks[2 * k] : NAN);
        fmtk_json_num(f, ky, have ? res->landmarks[2 * k + 1] : NAN);
    }
    fputs("}\n", f);
    return ferror(f) ? -1 : 0;
}

static void fmtk_osc_frame(fmtk_outputs *o, double time_s, const fm_result *res)
{
    const char *names[FMK_N_ARKIT];
    float vals[FMK_N_ARKIT];
    fmo_vmc_frame vf;
    memset(&vf, 0, sizeof vf);
    vf.tracked = res->state == FM_STATE_TRACKED;
    vf.time_s = time_s;
    memcpy(vf.rot, res->motion.rot, sizeof vf.rot);
    memcpy(vf.trans, res->motion.trans, sizeof vf.trans);
    vf.n_blend = fmk_map_apply(&o->map, res->motion.expr, names, vals);
    vf.blend_names = names;
    vf.blend_values = vals;
    fmo_buf b;
    fmo_buf_init(&b, o->osc_buf, sizeof o->osc_buf);
    fmo_vmc_bundle(&b, &vf);
    if (!b.overflow && fmo_sender_send(&o->osc, b.data, b.len) != 0 && !o->osc_warned) {
        /* A receiver that is not running yet is normal: warn once, go on. */
        fprintf(stderr, "fmtrack: warning: --osc: send failed: %s (continuing)\n",
                strerror(errno));
        o->osc_warned = 1;
    }
}

fm_status fmtk_outputs_frame(fmtk_outputs *o, long frame, double time_s, const fm_result *res,
                             char *err, size_t err_size)
{
    int tracked = res->state == FM_STATE_TRACKED;
    if (o->csv) {
        /* No estimate yet (never started): empty landmark cells. */
        int have_xy = o->n_landmarks && isfinite(res->landmarks[0]);
        fm_status st = fmio_csv_writer_row(o->csv, frame, time_s, tracked, res->confidence,
                                           &res->motion, have_xy ? res->landmarks : NULL, err,
                                           err_size);
        if (st == FM_OK && o->flush_each)
            st = fmio_csv_writer_flush(o->csv, err, err_size);
        if (st)
            return st;
    }
    if (o->jsonl) {
        FILE *f = fmio_out_file(o->jsonl);
        int bad = fmtk_jsonl_row(f, o->n_expr, o->expr_names, o->n_landmarks, frame, time_s,
                                 res);
        if (!bad && o->flush_each)
            bad = fflush(f) != 0;
        if (bad) {
            snprintf(err, err_size, "%s: write error: %s", fmio_out_path(o->jsonl),
                     strerror(errno));
            return FM_E_IO;
        }
    }
    if (o->osc_on)
        fmtk_osc_frame(o, time_s, res);
    return FM_OK;
}

fm_status fmtk_outputs_close(fmtk_outputs *o, char *err, size_t err_size)
{
    fm_status first = FM_OK;
    char e2[512];
    if (o->csv) {
        fm_status st = fmio_csv_writer_close(o->csv, e2, sizeof e2);
        if (st && !first) {
            first = st;
            if (err_size)
                snprintf(err, err_size, "%s", e2);
        }
        o->csv = NULL;
    }
    if (o->jsonl) {
        fm_status st = fmio_out_commit(o->jsonl, e2, sizeof e2);
        if (st && !first) {
            first = st;
            if (err_size)
                snprintf(err, err_size, "%s", e2);
        }
        o->jsonl = NULL;
    }
    if (o->osc_on)
        fmo_sender_close(&o->osc);
    o->osc_on = 0;
    return first;
}

void fmtk_outputs_discard(fmtk_outputs *o)
{
    fmio_csv_writer_discard(o->csv);
    fmio_out_discard(o->jsonl);
    o->csv = NULL;
    o->jsonl = NULL;
    if (o->osc_on)
        fmo_sender_close(&o->osc);
    o->osc_on = 0;
}
