/*
 * fmeval - ground truth plus tracker output in, accuracy numbers out.
 *
 *   fmeval compare GT.csv TRACK.csv [options]
 *   fmeval plot OUT.svg [options] NAME=PERFRAME.csv ...   (plot.c)
 *   fmeval face OUT.fmf | fmeval pts-csv OUT.csv ...      (extra.c)
 *
 * GT.csv is fmsynth's ground truth (or any CSV with the same column names);
 * TRACK.csv is fmtrack's output with --landmarks. Rows are matched by the
 * `frame` column. Figures (paper Table 3 style):
 *   - landmark RMSE per frame, sqrt(mean_k |p_k - g_k|^2) in pixels, over the
 *     chosen points: mean, median, max, and the share of frames under 2, 3,
 *     4, 5, 6.5 and 8 px;
 *   - the same RMSE divided by the ground truth's inter-ocular distance;
 *   - expression-coefficient mean absolute error over the expression columns
 *     both files have; rotation error (degrees, angle of q_gt^-1 q) and
 *     translation error (cm) when both files have the pose columns;
 *   - jitter: on still segments (frames where the ground-truth landmarks move
 *     less than --still px per frame, before and after), the mean
 *     frame-to-frame acceleration |x[t+1] - 2 x[t] + x[t-1]| of the tracked
 *     landmarks, averaged over the points.
 */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmeval.h"
#include "io/motion_csv.h"
#include "io/number.h"
#include "io/outfile.h"
#include "io/version.h"

#define MAX_POINTS 4096

static const double DEFAULT_THRESHOLDS[] = {2.0, 3.0, 4.0, 5.0, 6.5, 8.0};
#define MAX_THRESHOLDS 16

typedef struct options {
    const char *gt_path, *track_path;
    int iod_a, iod_b;        /* landmark indices of the inter-ocular distance */
    char *point_mask;        /* 1: point used (NULL = all) */
    int tracked_only;        /* skip frames whose status is lost */
    double still_px;         /* still-segment threshold, px per frame */
    const char *format;      /* text, markdown or json */
    const char *label;       /* row label for markdown */
    const char *per_frame;   /* per-frame error CSV to write, or NULL */
    int brief;               /* markdown: shares and mean only */
    int n_thr;               /* thresholds of the shares */
    double thr[MAX_THRESHOLDS];
} options;

static void usage(FILE *f)
{
    fprintf(f,
            "usage: fmeval compare GT.csv TRACK.csv [options]\n"
            "\n"
            "Compares a tracker CSV (fmtrack --csv F --landmarks) with ground truth\n"
            "(fmsynth's --gt CSV, or any CSV with the columns frame, x0, y0, ...).\n"
            "\n"
            "options:\n"
            "  --points LIST     landmarks to score, e.g. 15-67 or 0-16,27,30 (default: all)\n"
            "  --exclude LIST    landmarks to leave out of --points (e.g. 31,36,66)\n"
            "  --iod A,B         landmarks whose ground-truth distance normalizes the error\n"
            "                    (default 36,45: iBUG outer eye corners)\n"
            "  --tracked-only    score only frames whose status is tracked\n"
            "  --still PX        still-segment threshold for jitter, px/frame (default 0.25)\n"
            "  --format F        text (default), markdown or json\n"
            "  --label NAME      the row label in markdown output\n"
            "  --thresholds LIST the shares' thresholds in px (default 2,3,4,5,6.5,8;\n"
            "                    the paper's Table 4: 3.5,5,6.5,8)\n"
            "  --brief           markdown: only the shares and the mean RMSE\n"
            "  --per-frame FILE  also write frame,rmse_px,rmse_iod per scored frame (CSV)\n"
            "\n"
            "other commands:\n"
            "  fmeval plot OUT.svg [--kind frames|cdf] NAME=PERFRAME.csv ...  SVG plots\n"
            "  fmeval face OUT.fmf [--seed S]           the procedural user (fmf_face_synth)\n"
            "  fmeval pts-csv OUT.csv --frames A-B [--start N] PAT  GT CSV from .pts files\n"
            "  fmeval --version                         the libfm version\n");
}

/* Parse "a-b,c,..." into mask[0..n) (value v). Returns 0 or -1. */
static int parse_list(const char *s, char *mask, int n, char v)
{
    const char *p = s;
    while (*p) {
        char *end;
        errno = 0;
        long a = strtol(p, &end, 10), b;
        if (end == p || errno)
            return -1;
        p = end;
        if (*p == '-') {
            p++;
            b = strtol(p, &end, 10);
            if (end == p)
                return -1;
            p = end;
        } else {
            b = a;
        }
        if (a < 0 || b < a || b >= n)
            return -1;
        for (long i = a; i <= b; i++)
            mask[i] = v;
        if (*p == ',')
            p++;
        else if (*p)
            return -1;
    }
    return 0;
}

static int count_landmarks(const fmio_csv_table *t)
{
    int n = 0;
    char name[32];
    for (;;) {
        snprintf(name, sizeof name, "x%d", n);
        int cx = fmio_csv_col(t, name);
        snprintf(name, sizeof name, "y%d", n);
        int cy = fmio_csv_col(t, name);
        if (cx < 0 || cy < 0)
            return n;
        n++;
    }
}

static int is_fixed_column(const char *name)
{
    static const char *fixed[] = {"frame", "time_s", "status", "confidence", "tx", "ty", "tz",
                                  "qw", "qx", "qy", "qz", "yaw_deg", "pitch_deg", "roll_deg"};
    for (size_t i = 0; i < sizeof fixed / sizeof fixed[0]; i++)
        if (strcmp(name, fixed[i]) == 0)
            return 1;
    if ((name[0] == 'x' || name[0] == 'y') && name[1] >= '0' && name[1] <= '9') {
        const char *p = name + 1;
        while (*p >= '0' && *p <= '9')
            p++;
        return *p == '\0';
    }
    return 0;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* Landmark columns of row r into xy (2n). Returns 1 if all are finite. */
static int row_points(const fmio_csv_table *t, const int *cols, int n, long r, double *xy)
{
    int ok = 1;
    for (int k = 0; k < 2 * n; k++) {
        xy[k] = fmio_csv_get(t, r, cols[k]);
        if (!isfinite(xy[k]))
            ok = 0;
    }
    return ok;
}

static int run_compare(const options *o, char *mask_storage)
{
    char err[512];
    fmio_csv_table gt, tr;
    fm_status st = fmio_csv_read(o->gt_path, &gt, err, sizeof err);
    if (st != FM_OK) {
        fprintf(stderr, "fmeval: %s\n", err);
        return 1;
    }
    st = fmio_csv_read(o->track_path, &tr, err, sizeof err);
    if (st != FM_OK) {
        fprintf(stderr, "fmeval: %s\n", err);
        fmio_csv_table_free(&gt);
        return 1;
    }
    int rc = 1;
    double *rmse = NULL, *nrmse = NULL, *trxy = NULL, *gtxy = NULL;
    long *gt_row_of = NULL, *frame_of = NULL;
    int gt_frame = fmio_csv_col(&gt, "frame"), tr_frame = fmio_csv_col(&tr, "frame");
    int n_gt = count_landmarks(&gt), n_tr = count_landmarks(&tr);
    if (gt_frame < 0 || tr_frame < 0) {
        fprintf(stderr, "fmeval: %s: no 'frame' column\n", gt_frame < 0 ? o->gt_path : o->track_path);
        goto done;
    }
    if (n_gt == 0 || n_tr == 0) {
        fprintf(stderr, "fmeval: %s: no landmark columns x0,y0,... (run fmtrack with --landmarks)\n",
                n_gt == 0 ? o->gt_path : o->track_path);
        goto done;
    }
    if (n_gt != n_tr) {
        fprintf(stderr, "fmeval: %s has %d landmarks but %s has %d\n", o->gt_path, n_gt,
                o->track_path, n_tr);
        goto done;
    }
    int n = n_gt;
    if (n > MAX_POINTS) {
        fprintf(stderr, "fmeval: %s: too many landmarks (%d)\n", o->gt_path, n);
        goto done;
    }
    if (o->iod_a >= n || o->iod_b >= n) {
        fprintf(stderr, "fmeval: --iod %d,%d: the files have only %d landmarks\n", o->iod_a, o->iod_b,
                n);
        goto done;
    }
    char *mask = mask_storage;
    int n_used = 0;
    for (int k = 0; k < n; k++)
        n_used += mask[k] != 0;
    if (n_used == 0) {
        fprintf(stderr, "fmeval: no landmark selected by --points/--exclude\n");
        goto done;
    }
    int gcols[2 * MAX_POINTS], tcols[2 * MAX_POINTS];
    for (int k = 0; k < n; k++) {
        char name[32];
        snprintf(name, sizeof name, "x%d", k);
        gcols[2 * k] = fmio_csv_col(&gt, name);
        tcols[2 * k] = fmio_csv_col(&tr, name);
        snprintf(name, sizeof name, "y%d", k);
        gcols[2 * k + 1] = fmio_csv_col(&gt, name);
        tcols[2 * k + 1] = fmio_csv_col(&tr, name);
    }

    /* ground-truth row of each frame number */
    long max_frame = -1;
    for (long r = 0; r < gt.n_rows; r++) {
        double f = fmio_csv_get(&gt, r, gt_frame);
        if (!(f >= 0 && f < 1e9) || f != floor(f)) {
            fprintf(stderr, "fmeval: %s: row %ld: bad frame number\n", o->gt_path, r + 2);
            goto done;
        }
        if ((long)f > max_frame)
            max_frame = (long)f;
    }
    gt_row_of = malloc(sizeof *gt_row_of * (size_t)(max_frame + 1));
    rmse = malloc(sizeof *rmse * (size_t)(tr.n_rows + 1));
    nrmse = malloc(sizeof *nrmse * (size_t)(tr.n_rows + 1));
    trxy = malloc(sizeof *trxy * (size_t)(2 * n) * (size_t)(tr.n_rows + 1));
    gtxy = malloc(sizeof *gtxy * (size_t)(2 * n) * (size_t)(tr.n_rows + 1));
    frame_of = malloc(sizeof *frame_of * (size_t)(tr.n_rows + 1));
    if (!gt_row_of || !rmse || !nrmse || !trxy || !gtxy || !frame_of) {
        fprintf(stderr, "fmeval: out of memory\n");
        goto done;
    }
    for (long f = 0; f <= max_frame; f++)
        gt_row_of[f] = -1;
    for (long r = 0; r < gt.n_rows; r++)
        gt_row_of[(long)fmio_csv_get(&gt, r, gt_frame)] = r;

    /* expression columns present in both, pose columns */
    int n_expr_common = 0;
    int expr_g[256], expr_t[256];
    for (int c = 0; c < gt.n_cols && n_expr_common < 256; c++) {
        if (is_fixed_column(gt.names[c]))
            continue;
        int tc = fmio_csv_col(&tr, gt.names[c]);
        if (tc >= 0) {
            expr_g[n_expr_common] = c;
            expr_t[n_expr_common] = tc;
            n_expr_common++;
        }
    }
    static const char *pose_names[7] = {"qw", "qx", "qy", "qz", "tx", "ty", "tz"};
    int pose_g[7], pose_t[7], have_pose = 1;
    for (int i = 0; i < 7; i++) {
        pose_g[i] = fmio_csv_col(&gt, pose_names[i]);
        pose_t[i] = fmio_csv_col(&tr, pose_names[i]);
        if (pose_g[i] < 0 || pose_t[i] < 0)
            have_pose = 0;
    }
    int tr_status = fmio_csv_col(&tr, "status");

    long n_frames = 0, n_lost = 0, n_unmatched = 0;
    double expr_sum = 0, rot_sum = 0, trans_sum = 0;
    long expr_count = 0, pose_count = 0;
    for (long r = 0; r < tr.n_rows; r++) {
        double f = fmio_csv_get(&tr, r, tr_frame);
        long g = (f >= 0 && f <= (double)max_frame && f == floor(f)) ? gt_row_of[(long)f] : -1;
        if (g < 0) {
            n_unmatched++;
            continue;
        }
        int lost = tr_status >= 0 && fmio_csv_get(&tr, r, tr_status) == 0.0;
        if (lost)
            n_lost++;
        if (lost && o->tracked_only)
            continue;
        double *pt = trxy + (size_t)(2 * n) * (size_t)n_frames;
        double *pg = gtxy + (size_t)(2 * n) * (size_t)n_frames;
        if (!row_points(&gt, gcols, n, g, pg)) {
            fprintf(stderr, "fmeval: %s: frame %ld: landmark cells are not numbers\n", o->gt_path,
                    (long)f);
            goto done;
        }
        if (!row_points(&tr, tcols, n, r, pt)) {
            /* a tracker may leave landmarks empty when lost: count it as lost, unscored */
            if (!lost)
                n_lost++;
            continue;
        }
        double ss = 0;
        for (int k = 0; k < n; k++) {
            if (!mask[k])
                continue;
            double dx = pt[2 * k] - pg[2 * k], dy = pt[2 * k + 1] - pg[2 * k + 1];
            ss += dx * dx + dy * dy;
        }
        rmse[n_frames] = sqrt(ss / n_used);
        frame_of[n_frames] = (long)f;
        double iod = hypot(pg[2 * o->iod_a] - pg[2 * o->iod_b], pg[2 * o->iod_a + 1] - pg[2 * o->iod_b + 1]);
        nrmse[n_frames] = iod > 0 ? rmse[n_frames] / iod : NAN;
        for (int e = 0; e < n_expr_common; e++) {
            double a = fmio_csv_get(&tr, r, expr_t[e]), b = fmio_csv_get(&gt, g, expr_g[e]);
            if (isfinite(a) && isfinite(b)) {
                expr_sum += fabs(a - b);
                expr_count++;
            }
        }
        if (have_pose) {
            double qt[4], qg[4], tt[3], tg[3];
            for (int i = 0; i < 4; i++) {
                qt[i] = fmio_csv_get(&tr, r, pose_t[i]);
                qg[i] = fmio_csv_get(&gt, g, pose_g[i]);
            }
            for (int i = 0; i < 3; i++) {
                tt[i] = fmio_csv_get(&tr, r, pose_t[4 + i]);
                tg[i] = fmio_csv_get(&gt, g, pose_g[4 + i]);
            }
            double nt = sqrt(qt[0] * qt[0] + qt[1] * qt[1] + qt[2] * qt[2] + qt[3] * qt[3]);
            double ng = sqrt(qg[0] * qg[0] + qg[1] * qg[1] + qg[2] * qg[2] + qg[3] * qg[3]);
            if (nt > 0 && ng > 0 && isfinite(nt) && isfinite(ng)) {
                double dot = fabs(qt[0] * qg[0] + qt[1] * qg[1] + qt[2] * qg[2] + qt[3] * qg[3]) / (nt * ng);
                if (dot > 1)
                    dot = 1;
                rot_sum += 2.0 * acos(dot) * 180.0 / M_PI;
                trans_sum += sqrt((tt[0] - tg[0]) * (tt[0] - tg[0]) + (tt[1] - tg[1]) * (tt[1] - tg[1]) +
                                  (tt[2] - tg[2]) * (tt[2] - tg[2]));
                pose_count++;
            }
        }
        n_frames++;
    }
    if (n_frames == 0) {
        fprintf(stderr, "fmeval: %s and %s share no scored frame\n", o->gt_path, o->track_path);
        goto done;
    }

    /* jitter on still segments: consecutive scored frames only */
    double jit_sum = 0, gt_jit_sum = 0;
    long jit_count = 0;
    for (long i = 1; i + 1 < n_frames; i++) {
        const double *g0 = gtxy + (size_t)(2 * n) * (size_t)(i - 1), *g1 = g0 + 2 * n, *g2 = g1 + 2 * n;
        const double *t0 = trxy + (size_t)(2 * n) * (size_t)(i - 1), *t1 = t0 + 2 * n, *t2 = t1 + 2 * n;
        double v_before = 0, v_after = 0, acc = 0, gacc = 0;
        for (int k = 0; k < n; k++) {
            if (!mask[k])
                continue;
            v_before += hypot(g1[2 * k] - g0[2 * k], g1[2 * k + 1] - g0[2 * k + 1]);
            v_after += hypot(g2[2 * k] - g1[2 * k], g2[2 * k + 1] - g1[2 * k + 1]);
            acc += hypot(t2[2 * k] - 2 * t1[2 * k] + t0[2 * k], t2[2 * k + 1] - 2 * t1[2 * k + 1] + t0[2 * k + 1]);
            gacc += hypot(g2[2 * k] - 2 * g1[2 * k] + g0[2 * k], g2[2 * k + 1] - 2 * g1[2 * k + 1] + g0[2 * k + 1]);
        }
        if (v_before / n_used < o->still_px && v_after / n_used < o->still_px) {
            jit_sum += acc / n_used;
            gt_jit_sum += gacc / n_used;
            jit_count++;
        }
    }

    double mean = 0, nmean = 0;
    long n_norm = 0;
    int under[MAX_THRESHOLDS] = {0};
    for (long i = 0; i < n_frames; i++) {
        mean += rmse[i];
        if (isfinite(nrmse[i])) {
            nmean += nrmse[i];
            n_norm++;
        }
        for (int k = 0; k < o->n_thr; k++)
            under[k] += rmse[i] < o->thr[k];
    }
    mean /= (double)n_frames;
    if (o->per_frame) {
        char oerr[512];
        fmio_out *po;
        if (fmio_out_open(o->per_frame, 0, &po, oerr, sizeof oerr) != FM_OK) {
            fprintf(stderr, "fmeval: %s\n", oerr);
            goto done;
        }
        FILE *pf = fmio_out_file(po);
        fprintf(pf, "frame,rmse_px,rmse_iod\n");
        for (long i = 0; i < n_frames; i++)
            if (isfinite(nrmse[i]))
                fprintf(pf, "%ld,%.6g,%.6g\n", frame_of[i], rmse[i], nrmse[i]);
            else
                fprintf(pf, "%ld,%.6g,\n", frame_of[i], rmse[i]);
        if (fmio_out_commit(po, oerr, sizeof oerr) != FM_OK) {
            fprintf(stderr, "fmeval: %s\n", oerr);
            goto done;
        }
    }
    nmean = n_norm ? nmean / (double)n_norm : NAN;
    qsort(rmse, (size_t)n_frames, sizeof *rmse, cmp_double);
    double median = n_frames % 2 ? rmse[n_frames / 2] : 0.5 * (rmse[n_frames / 2 - 1] + rmse[n_frames / 2]);
    double worst = rmse[n_frames - 1];
    double expr_mae = expr_count ? expr_sum / (double)expr_count : NAN;
    double rot_err = pose_count ? rot_sum / (double)pose_count : NAN;
    double trans_err = pose_count ? trans_sum / (double)pose_count : NAN;
    double jitter = jit_count ? jit_sum / (double)jit_count : NAN;
    double gt_jitter = jit_count ? gt_jit_sum / (double)jit_count : NAN;

    if (strcmp(o->format, "json") == 0) {
        printf("{\"frames\": %ld, \"lost\": %ld, \"unmatched\": %ld, \"points\": %d, "
               "\"rmse_mean_px\": %.6g, \"rmse_median_px\": %.6g, \"rmse_max_px\": %.6g, "
               "\"rmse_mean_iod\": %.6g",
               n_frames, n_lost, n_unmatched, n_used, mean, median, worst, nmean);
        for (int k = 0; k < o->n_thr; k++)
            printf(", \"under_%gpx\": %.6g", o->thr[k], (double)under[k] / (double)n_frames);
        printf(", \"expr_mae\": %.6g, \"expr_columns\": %d, \"rot_err_deg\": %.6g, \"trans_err_cm\": %.6g, "
               "\"jitter_px\": %.6g, \"gt_jitter_px\": %.6g, \"still_frames\": %ld}\n",
               expr_mae, n_expr_common, rot_err, trans_err, jitter, gt_jitter, jit_count);
    } else if (strcmp(o->format, "markdown") == 0) {
        printf("| %s |", o->label ? o->label : o->track_path);
        for (int k = 0; k < o->n_thr; k++)
            printf(" %.1f%% |", 100.0 * under[k] / (double)n_frames);
        if (o->brief)
            printf(" %.2f |\n", mean);
        else
            printf(" %.2f | %.2f%% | %.3f | %.2f | %.2f | %.3f |\n", mean, 100.0 * nmean, expr_mae, rot_err,
                   trans_err, jitter);
    } else {
        printf("frames scored      %ld (lost %ld, without ground truth %ld), %d landmarks\n", n_frames,
               n_lost, n_unmatched, n_used);
        printf("landmark RMSE      mean %.3f px, median %.3f px, max %.3f px\n", mean, median, worst);
        printf("share of frames   ");
        for (int k = 0; k < o->n_thr; k++)
            printf(" <%gpx %.1f%%", o->thr[k], 100.0 * under[k] / (double)n_frames);
        printf("\n");
        printf("normalized RMSE    %.2f%% of the inter-ocular distance (%d-%d)\n", 100.0 * nmean, o->iod_a,
               o->iod_b);
        printf("expression MAE     %.4f over %d columns\n", expr_mae, n_expr_common);
        printf("rotation error     %.3f deg mean\n", rot_err);
        printf("translation error  %.3f cm mean\n", trans_err);
        printf("jitter             %.4f px/frame^2 on %ld still frames (ground truth: %.4f)\n", jitter,
               jit_count, gt_jitter);
    }
    rc = 0;
done:
    free(gt_row_of);
    free(frame_of);
    free(rmse);
    free(nrmse);
    free(trxy);
    free(gtxy);
    fmio_csv_table_free(&gt);
    fmio_csv_table_free(&tr);
    return rc;
}

int main(int argc, char **argv)
{
    if (fmio_version_option(argc, argv, "fmeval"))
        return 0;
    if (argc < 2 || strcmp(argv[1], "--help") == 0 || strcmp(argv[1], "-h") == 0) {
        usage(argc < 2 ? stderr : stdout);
        return argc < 2 ? 2 : 0;
    }
    fmio_out_remove_on_signal(); /* ^C leaves no temporaries (outfile.h) */
    if (strcmp(argv[1], "plot") == 0)
        return fmeval_plot_main(argc - 1, argv + 1);
    if (strcmp(argv[1], "face") == 0)
        return fmeval_face_main(argc - 1, argv + 1);
    if (strcmp(argv[1], "pts-csv") == 0)
        return fmeval_pts_csv_main(argc - 1, argv + 1);
    if (strcmp(argv[1], "compare") != 0) {
        fprintf(stderr, "fmeval: unknown command '%s' (try fmeval --help)\n", argv[1]);
        return 2;
    }
    options o = {0};
    o.iod_a = 36;
    o.iod_b = 45;
    o.still_px = 0.25;
    o.format = "text";
    o.n_thr = (int)(sizeof DEFAULT_THRESHOLDS / sizeof DEFAULT_THRESHOLDS[0]);
    memcpy(o.thr, DEFAULT_THRESHOLDS, sizeof DEFAULT_THRESHOLDS);
    static char mask[MAX_POINTS];
    const char *points = NULL, *exclude = NULL;
    int npos = 0;
    for (int i = 2; i < argc; i++) {
        const char *a = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (strcmp(a, "--points") == 0 && v) {
            points = v;
            i++;
        } else if (strcmp(a, "--exclude") == 0 && v) {
            exclude = v;
            i++;
        } else if (strcmp(a, "--iod") == 0 && v) {
            if (sscanf(v, "%d,%d", &o.iod_a, &o.iod_b) != 2 || o.iod_a < 0 || o.iod_b < 0) {
                fprintf(stderr, "fmeval: --iod wants two landmark indices A,B, got '%s'\n", v);
                return 2;
            }
            i++;
        } else if (strcmp(a, "--still") == 0 && v) {
            if (!fmio_parse_double(v, &o.still_px) || !(o.still_px > 0)) {
                fprintf(stderr, "fmeval: --still wants a positive number of pixels, got '%s'\n", v);
                return 2;
            }
            i++;
        } else if (strcmp(a, "--format") == 0 && v) {
            o.format = v;
            if (strcmp(v, "text") && strcmp(v, "markdown") && strcmp(v, "json")) {
                fprintf(stderr, "fmeval: --format is text, markdown or json, not '%s'\n", v);
                return 2;
            }
            i++;
        } else if (strcmp(a, "--label") == 0 && v) {
            o.label = v;
            i++;
        } else if (strcmp(a, "--per-frame") == 0 && v) {
            o.per_frame = v;
            i++;
        } else if (strcmp(a, "--brief") == 0) {
            o.brief = 1;
        } else if (strcmp(a, "--thresholds") == 0 && v) {
            const char *p = v;
            o.n_thr = 0;
            for (;;) {
                char *end;
                double t = strtod(p, &end);
                if (end == p || !(t > 0) || !isfinite(t) || o.n_thr == MAX_THRESHOLDS ||
                    (*end && *end != ',')) {
                    fprintf(stderr, "fmeval: --thresholds wants up to %d positive numbers A,B,..., got '%s'\n",
                            MAX_THRESHOLDS, v);
                    return 2;
                }
                o.thr[o.n_thr++] = t;
                if (!*end)
                    break;
                p = end + 1;
            }
            i++;
        } else if (strcmp(a, "--tracked-only") == 0) {
            o.tracked_only = 1;
        } else if (a[0] == '-' && a[1]) {
            fprintf(stderr, "fmeval: unknown or incomplete option '%s' (try fmeval --help)\n", a);
            return 2;
        } else if (npos == 0) {
            o.gt_path = a;
            npos++;
        } else if (npos == 1) {
            o.track_path = a;
            npos++;
        } else {
            fprintf(stderr, "fmeval: unexpected argument '%s'\n", a);
            return 2;
        }
    }
    if (npos != 2) {
        usage(stderr);
        return 2;
    }
    memset(mask, points ? 0 : 1, sizeof mask);
    if (points && parse_list(points, mask, MAX_POINTS, 1) != 0) {
        fprintf(stderr, "fmeval: bad --points list '%s' (e.g. 15-67 or 0-16,27)\n", points);
        return 2;
    }
    if (exclude && parse_list(exclude, mask, MAX_POINTS, 0) != 0) {
        fprintf(stderr, "fmeval: bad --exclude list '%s'\n", exclude);
        return 2;
    }
    return run_compare(&o, mask);
}
