/* motion_csv.c - the motion CSV shared by fmsynth's ground truth and
 * fmtrack's output: writer, reader by column name, head angles. */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "io_internal.h"
#include "motion_csv.h"
#include "number.h"
#include "outfile.h"
#include "runtime/geometry.h"

#define RAD2DEG (180.0 / 3.14159265358979323846)

void fmio_quat_to_ypr_deg(const float q[4], float ypr_deg[3])
{
    float qn[4] = {q[0], q[1], q[2], q[3]}, m[9];
    fm__quat_normalize(qn);
    fm__quat_to_mat(qn, m);
    /* R = Ry(a) Rx(b) Rz(c): m[5] = -sin b, m[2] = sin a cos b, m[8] = cos a cos b,
     * m[3] = cos b sin c, m[4] = cos b cos c. */
    double sb = -(double)m[5];
    if (sb > 1.0)
        sb = 1.0;
    if (sb < -1.0)
        sb = -1.0;
    double yaw, pitch = asin(sb), roll;
    if (fabs(sb) < 0.9999995) {
        yaw = atan2((double)m[2], (double)m[8]);
        roll = atan2((double)m[3], (double)m[4]);
    } else { /* gimbal lock: put it all in yaw (m[0] = cos a, m[1] = sin a sin b) */
        roll = 0.0;
        yaw = atan2((double)m[1] * (sb > 0 ? 1.0 : -1.0), (double)m[0]);
    }
    ypr_deg[0] = (float)(yaw * RAD2DEG);
    ypr_deg[1] = (float)(pitch * RAD2DEG);
    ypr_deg[2] = (float)(roll * RAD2DEG);
}

void fmio_ypr_deg_to_quat(const float ypr_deg[3], float q[4])
{
    static const float ax[3][3] = {{0, 1, 0}, {1, 0, 0}, {0, 0, 1}};
    float qa[4], qb[4], qc[4], t[4];
    fm__quat_from_axis_angle(ax[0], (float)(ypr_deg[0] / RAD2DEG), qa);
    fm__quat_from_axis_angle(ax[1], (float)(ypr_deg[1] / RAD2DEG), qb);
    fm__quat_from_axis_angle(ax[2], (float)(ypr_deg[2] / RAD2DEG), qc);
    fm__quat_mul(qb, qc, t);
    fm__quat_mul(qa, t, q);
    fm__quat_normalize(q);
}

/* --- writer ------------------------------------------------------------------ */

/* A row's frame, time and status: "%ld,%.6f" of any long and double (a
 * double's %.6f has at most 309 integer digits) and ",tracked". */
#define CSV_ROW_HEAD_SIZE 352

struct fmio_csv_writer {
    fmio_out *out; /* a temporary renamed at the close (outfile.h), or stdout */
    FILE *f;
    fmio_csv_kind kind;
    int n_expr, n_landmarks;
    char path[512];
    size_t row_size; /* row[]'s bytes: the longest row, its newline and a NUL */
    char row[];      /* the row being written, one fwrite per row */
};

static const char *const k_gt_cols[] = {"frame", "time_s", "tx", "ty", "tz",
                                        "qw",    "qx",     "qy", "qz"};
static const char *const k_track_cols[] = {"frame", "time_s", "status", "confidence",
                                           "tx",    "ty",     "tz",     "qw",
                                           "qx",    "qy",     "qz",     "yaw_deg",
                                           "pitch_deg", "roll_deg"};

static int bad_name(const char *s)
{
    if (!s || !*s)
        return 1;
    for (; *s; s++)
        if (*s == ',' || *s == '"' || *s == '\n' || *s == '\r')
            return 1;
    return 0;
}

fm_status fmio_csv_writer_open(const char *path, fmio_csv_kind kind, int n_expr,
                               const char *const *expr_names, int n_landmarks,
                               fmio_csv_writer **out, char *err, size_t err_size)
{
    *out = NULL;
    if (!path || (kind != FMIO_CSV_GT && kind != FMIO_CSV_TRACK) || n_expr < 0 ||
        n_expr > FM_MAX_EXPR || (n_expr > 0 && !expr_names) || n_landmarks < 0 ||
        n_landmarks > 100000)
        return fmio__err(FM_E_ARG, err, err_size, "%s: bad CSV writer arguments",
                         path ? path : "(null)");
    const char *const *fixed = kind == FMIO_CSV_GT ? k_gt_cols : k_track_cols;
    int n_fixed = kind == FMIO_CSV_GT ? 9 : 14;
    for (int i = 0; i < n_expr; i++) {
        if (bad_name(expr_names[i]))
            return fmio__err(FM_E_ARG, err, err_size,
                             "%s: expression name %d is empty or holds ',', '\"' or a newline",
                             path, i);
        for (int j = 0; j < n_fixed; j++)
            if (strcmp(expr_names[i], fixed[j]) == 0)
                return fmio__err(FM_E_ARG, err, err_size,
                                 "%s: expression name '%s' clashes with a CSV column", path,
                                 expr_names[i]);
        for (int j = 0; j < i; j++)
            if (strcmp(expr_names[i], expr_names[j]) == 0)
                return fmio__err(FM_E_ARG, err, err_size, "%s: expression name '%s' repeats",
                                 path, expr_names[i]);
        const char *e = expr_names[i];
        if ((e[0] == 'x' || e[0] == 'y') && e[1] >= '0' && e[1] <= '9')
            return fmio__err(FM_E_ARG, err, err_size,
                             "%s: expression name '%s' looks like a landmark column", path, e);
    }
    /* each number with its comma in FMIO_G9_SIZE bytes, the NUL after the
     * last in the next FMIO_G9_SIZE */
    size_t n_num = 1 + 7 + 3 + (size_t)n_expr + 2 * (size_t)n_landmarks;
    size_t row_size = CSV_ROW_HEAD_SIZE + (n_num + 1) * FMIO_G9_SIZE;
    fmio_csv_writer *w = calloc(1, sizeof *w + row_size);
    if (!w)
        return fmio__err(FM_E_NOMEM, err, err_size, "%s: out of memory", path);
    snprintf(w->path, sizeof w->path, "%s", path);
    fm_status st = fmio_out_open(path, FMIO_OUT_STDOUT, &w->out, err, err_size);
    if (st) {
        free(w);
        return st;
    }
    w->f = fmio_out_file(w->out);
    w->row_size = row_size;
    w->kind = kind;
    w->n_expr = n_expr;
    w->n_landmarks = n_landmarks;
    for (int j = 0; j < n_fixed; j++)
        fprintf(w->f, "%s%s", j ? "," : "", fixed[j]);
    for (int i = 0; i < n_expr; i++)
        fprintf(w->f, ",%s", expr_names[i]);
    for (int i = 0; i < n_landmarks; i++)
        fprintf(w->f, ",x%d,y%d", i, i);
    fputc('\n', w->f);
    if (ferror(w->f)) {
        fmio_csv_writer_discard(w);
        return fmio__err(FM_E_IO, err, err_size, "%s: write error", path);
    }
    *out = w;
    return FM_OK;
}

/* ",%.9g" of v at p; returns the end (FMIO_G9_SIZE bytes may be written). */
static char *csv_put_g9(char *p, float v)
{
    *p++ = ',';
    return p + fmio_format_g9(p, v);
}

fm_status fmio_csv_writer_row(fmio_csv_writer *w, long frame, double time_s, int tracked,
                              float confidence, const fm_motion *m, const float *landmarks,
                              char *err, size_t err_size)
{
    if (!w || !m || m->n_expr != w->n_expr)
        return fmio__err(FM_E_ARG, err, err_size, "%s: motion has %d expressions, header %d",
                         w ? w->path : "(null)", m ? m->n_expr : -1, w ? w->n_expr : -1);
    /* The row is built whole in row[] with fmio_format_g9 (the bytes of
     * "%.9g", a tenth of printf's instructions: docs/results.md, "Full
     * frame") and written with one fwrite. */
    char *p = w->row;
    int n_head = snprintf(p, CSV_ROW_HEAD_SIZE - 8, "%ld,%.6f", frame, time_s);
    if (n_head < 0 || n_head >= CSV_ROW_HEAD_SIZE - 8)
        return fmio__err(FM_E_ARG, err, err_size, "%s: time %g does not fit a row", w->path,
                         time_s);
    p += n_head;
    if (w->kind == FMIO_CSV_TRACK) {
        const char *status = tracked ? ",tracked" : ",lost";
        size_t n_status = strlen(status);
        memcpy(p, status, n_status);
        p += n_status;
        p = csv_put_g9(p, confidence);
    }
    for (int i = 0; i < 3; i++)
        p = csv_put_g9(p, m->trans[i]);
    for (int i = 0; i < 4; i++)
        p = csv_put_g9(p, m->rot[i]);
    if (w->kind == FMIO_CSV_TRACK) {
        float ypr[3];
        fmio_quat_to_ypr_deg(m->rot, ypr);
        for (int i = 0; i < 3; i++)
            p = csv_put_g9(p, ypr[i]);
    }
    for (int i = 0; i < m->n_expr; i++)
        p = csv_put_g9(p, m->expr[i]);
    for (int i = 0; i < w->n_landmarks; i++) {
        if (landmarks) {
            p = csv_put_g9(p, landmarks[2 * i]);
            p = csv_put_g9(p, landmarks[2 * i + 1]);
        } else {
            *p++ = ',';
            *p++ = ',';
        }
    }
    *p++ = '\n';
    FILE *f = w->f;
    fwrite(w->row, 1, (size_t)(p - w->row), f);
    if (ferror(f))
        return fmio__err(FM_E_IO, err, err_size, "%s: write error", w->path);
    return FM_OK;
}

fm_status fmio_csv_writer_flush(fmio_csv_writer *w, char *err, size_t err_size)
{
    if (w && fflush(w->f) != 0)
        return fmio__err(FM_E_IO, err, err_size, "%s: write error: %s", w->path,
                         strerror(errno));
    return FM_OK;
}

fm_status fmio_csv_writer_close(fmio_csv_writer *w, char *err, size_t err_size)
{
    if (!w)
        return FM_OK;
    fm_status st = fmio_out_commit(w->out, err, err_size);
    free(w);
    return st;
}

void fmio_csv_writer_discard(fmio_csv_writer *w)
{
    if (!w)
        return;
    fmio_out_discard(w->out);
    free(w);
}

/* --- reader ------------------------------------------------------------------ */

void fmio_csv_table_free(fmio_csv_table *t)
{
    if (!t)
        return;
    for (int i = 0; i < t->n_cols; i++)
        free(t->names[i]);
    free(t->names);
    free(t->values);
    memset(t, 0, sizeof *t);
}

int fmio_csv_col(const fmio_csv_table *t, const char *name)
{
    for (int i = 0; i < t->n_cols; i++)
        if (strcmp(t->names[i], name) == 0)
            return i;
    return -1;
}

double fmio_csv_get(const fmio_csv_table *t, long row, int col)
{
    if (row < 0 || row >= t->n_rows || col < 0 || col >= t->n_cols)
        return NAN;
    return t->values[row * (long)t->n_cols + col];
}

static fm_status parse_header(fmio_csv_table *t, char *line, const char *path, char *err,
                              size_t err_size)
{
    int n = 1;
    for (const char *p = line; *p; p++)
        n += *p == ',';
    t->names = calloc((size_t)n, sizeof *t->names);
    if (!t->names)
        return fmio__err(FM_E_NOMEM, err, err_size, "%s: out of memory", path);
    char *p = line;
    for (int i = 0; i < n; i++) {
        char *comma = strchr(p, ',');
        if (comma)
            *comma = '\0';
        char *name = fmio__trim(p);
        if (!*name)
            return fmio__err(FM_E_PARSE, err, err_size, "%s:1: column %d has no name", path,
                             i + 1);
        for (int j = 0; j < t->n_cols; j++)
            if (strcmp(t->names[j], name) == 0)
                return fmio__err(FM_E_PARSE, err, err_size, "%s:1: column '%s' appears twice",
                                 path, name);
        if (!(t->names[i] = fmio__strdup(name)))
            return fmio__err(FM_E_NOMEM, err, err_size, "%s: out of memory", path);
        t->n_cols = i + 1;
        p = comma ? comma + 1 : p;
    }
    return FM_OK;
}

static fm_status parse_rows(fmio_csv_table *t, char *cur, const char *path, char *err,
                            size_t err_size)
{
    long cap = 0;
    int ln = 1;
    char *line;
    while ((line = fmio__next_line(&cur)) != NULL) {
        ln++;
        if (*fmio__trim(line) == '\0')
            continue;
        if (t->n_rows == cap) {
            cap = cap ? cap * 2 : 256;
            double *nv = fmio__alloc2((size_t)cap, (size_t)t->n_cols * sizeof *nv);
            if (!nv)
                return fmio__err(FM_E_NOMEM, err, err_size, "%s: out of memory", path);
            if (t->values)
                memcpy(nv, t->values, (size_t)t->n_rows * (size_t)t->n_cols * sizeof *nv);
            free(t->values);
            t->values = nv;
        }
        double *row = t->values + t->n_rows * (long)t->n_cols;
        char *p = line;
        int i = 0;
        for (;;) {
            char *comma = strchr(p, ',');
            if (comma)
                *comma = '\0';
            if (i >= t->n_cols)
                return fmio__err(FM_E_PARSE, err, err_size,
                                 "%s:%d: more than the header's %d fields", path, ln, t->n_cols);
            char *cell = fmio__trim(p);
            if (*cell == '\0')
                row[i] = NAN;
            else if (strcmp(cell, "tracked") == 0)
                row[i] = 1.0;
            else if (strcmp(cell, "lost") == 0)
                row[i] = 0.0;
            else if (!fmio_parse_double(cell, &row[i]))
                return fmio__err(FM_E_PARSE, err, err_size,
                                 "%s:%d: column '%s': '%s' is not a number", path, ln,
                                 t->names[i], cell);
            i++;
            if (!comma)
                break;
            p = comma + 1;
        }
        if (i != t->n_cols)
            return fmio__err(FM_E_PARSE, err, err_size, "%s:%d: %d fields, the header has %d",
                             path, ln, i, t->n_cols);
        t->n_rows++;
    }
    return FM_OK;
}

fm_status fmio_csv_read(const char *path, fmio_csv_table *t, char *err, size_t err_size)
{
    memset(t, 0, sizeof *t);
    uint8_t *buf;
    char *text;
    fm_status st = fmio__read_text(path, (size_t)1 << 30, &buf, &text, err, err_size);
    if (st)
        return st;
    char *cur = text;
    char *header = fmio__next_line(&cur);
    if (!header || *fmio__trim(header) == '\0')
        st = fmio__err(FM_E_PARSE, err, err_size, "%s:1: empty file (no header line)", path);
    if (st == FM_OK)
        st = parse_header(t, header, path, err, err_size);
    if (st == FM_OK)
        st = parse_rows(t, cur, path, err, err_size);
    free(buf);
    if (st)
        fmio_csv_table_free(t);
    return st;
}
