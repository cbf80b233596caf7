/*
 * bench_autolabel_talking - the whole automatic path on a real face (issue
 * 14): from the Talking Face video's setup frames to a tracked video with no
 * hand label anywhere, beside the same path on the hand labels.
 *
 *   auto: the ICT FaceKit with its own 68 iBUG landmarks; the 60 setup
 *         frames 5*i (i < 60, 0..295) labelled by fmsetup label (dlib);
 *         fmtrain; fmtrack with no start option on frames 300..499.
 *   hand: the ICT FaceKit with the Talking Face barycentric map and the jaw
 *         as silhouette (0-14), as bench_cv_talking sets it up; the same 60
 *         frames with their hand labels; fmtrain; fmtrack on 300..499 from
 *         frame 300's true landmarks (--init-pts), and with no start option.
 *
 * The two layouts share 35 points (talking-face/tf68_to_ibug68_common_subset
 * .txt: a Talking Face point is an iBUG point or the midpoint of two); both
 * are scored there, against the hand labels: the automatic labels of the
 * setup frames (mean distance per point group: eyes, brows, nose, mouth,
 * jaw) and each tracked frame (RMSE over the shared points, and per group),
 * every frame counted (lost ones with the landmarks they returned); and on
 * the subset's "exact" points alone (eye and mouth corners, lip centres,
 * subnasale, chin), where the two markups define the point alike, so that
 * what remains is the automatic labels' error rather than the markups'.
 *
 * AL_FOLDS=0,1,2,3,4 runs the cross-validated folds of bench_cv_talking
 * instead (each fold's 100 frames tracked by models trained on its 60
 * setup frames, fmtrain --seed 1) and prints their mean.
 *
 * Environment: FM_DATA (default ../shared/data; absent: "skipped"),
 * FM_BUILD (default build: bin/fmface, fmsetup, fmtrain, fmtrack), FM_TMP
 * (default /tmp; work in $FM_TMP/autolabel_talking), AL_TRAIN_OPTS (extra
 * fmtrain options), AL_LABEL_OPTS (extra fmsetup label options, e.g.
 * --calibration CAL.txt of `fmsetup calibrate ict_ibug.fmf`: the ICT model
 * as imported here, $FM_TMP/autolabel_talking/ict_ibug.fmf), AL_REUSE=1 (keep the models already trained there),
 * AL_FOLDS (above), AL_HAND_MODELS=DIR (the folds' hand-label models:
 * DIR/foldF/model_s1.bin of bench_cv_talking, e.g. /tmp/cv_talking/ship,
 * used read-only; default: trained here).
 * Needs a build with dlib (the fmsetup step fails otherwise).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "bench_model.h"
#include "io/machine.h"
#include "io/motion_csv.h"
#include "io/pts.h"

#define NL 68
#define N_SETUP 60
#define TEST_FIRST 300
#define TEST_LAST 499
#define N_TEST (TEST_LAST - TEST_FIRST + 1)
#define MAX_COMMON 68

enum { G_EYES, G_BROWS, G_NOSE, G_MOUTH, G_JAW, N_GROUPS };
static const char *const g_group_name[N_GROUPS] = {"eyes", "brows", "nose", "mouth", "jaw"};

/* The shared points: Talking Face index, iBUG a (and b >= 0: the midpoint). */
static int g_n_common, g_tf[MAX_COMMON], g_ia[MAX_COMMON], g_ib[MAX_COMMON], g_grp[MAX_COMMON];
static int g_exact[MAX_COMMON], g_n_exact; /* quality "exact": the same definition in both */
static char g_root[1024], g_tfdir[1200];
static const char *g_build;

static int sh(const char *cmd)
{
    fprintf(stderr, "bench_autolabel_talking: %s\n", cmd);
    return system(cmd);
}

static int group_of_tf(int tf)
{
    if (tf >= 27 && tf <= 36)
        return G_EYES;
    if (tf >= 15 && tf <= 26)
        return G_BROWS;
    if ((tf >= 37 && tf <= 47) || tf == 67)
        return G_NOSE;
    if (tf >= 48 && tf <= 66)
        return G_MOUTH;
    return G_JAW;
}

static int read_common(const char *path)
{
    FILE *f = fopen(path, "r");
    if (!f) {
        perror(path);
        return -1;
    }
    char line[512];
    while (fgets(line, sizeof line, f) && g_n_common < MAX_COMMON) {
        int tf, a, b;
        char quality[32] = "";
        if (line[0] == '#' || sscanf(line, "%d %d %d %31s", &tf, &a, &b, quality) < 3)
            continue;
        if (tf < 0 || tf >= NL || a < 0 || a >= NL || b < -1 || b >= NL)
            continue;
        g_tf[g_n_common] = tf;
        g_ia[g_n_common] = a;
        g_ib[g_n_common] = b;
        g_grp[g_n_common] = group_of_tf(tf);
        g_exact[g_n_common] = strcmp(quality, "exact") == 0;
        g_n_exact += g_exact[g_n_common];
        g_n_common++;
    }
    fclose(f);
    return g_n_common > 0 ? 0 : -1;
}

/* Shared point c of a set of landmarks in layout ibug (1) or Talking Face (0). */
static void common_point(const float *xy, int ibug, int c, double *x, double *y)
{
    if (!ibug) {
        *x = xy[2 * g_tf[c]];
        *y = xy[2 * g_tf[c] + 1];
    } else if (g_ib[c] < 0) {
        *x = xy[2 * g_ia[c]];
        *y = xy[2 * g_ia[c] + 1];
    } else {
        *x = 0.5 * (xy[2 * g_ia[c]] + xy[2 * g_ib[c]]);
        *y = 0.5 * (xy[2 * g_ia[c] + 1] + xy[2 * g_ib[c] + 1]);
    }
}

static float *truth_of(int frame)
{
    char path[1400], err[512];
    float *xy = NULL;
    int n = 0;
    snprintf(path, sizeof path, "%s/points/franck_%05d.pts", g_tfdir, frame);
    if (fmio_pts_read(path, NL, &xy, &n, err, sizeof err) != FM_OK) {
        fprintf(stderr, "bench_autolabel_talking: %s\n", err);
        return NULL;
    }
    return xy;
}

/* A setup directory of n frames (bench_model.h); with_pts: the hand labels
 * too. */
static int make_setup(const char *dir, const char *face, const int *frames, int n, int with_pts)
{
    float **labels = with_pts ? calloc((size_t)n, sizeof *labels) : NULL;
    int rc = with_pts && !labels ? -1 : 0;
    for (int i = 0; rc == 0 && with_pts && i < n; i++)
        rc = (labels[i] = truth_of(frames[i])) ? 0 : -1;
    if (rc == 0)
        rc = bench_tf_setup("bench_autolabel_talking", dir, face, g_tfdir, frames, n,
                            (const float *const *)labels, NL);
    for (int i = 0; labels && i < n; i++)
        free(labels[i]);
    free(labels);
    return rc;
}

/* What is printed per setup and per tracked run, means over points and frames. */
typedef struct {
    double all, exact, group[N_GROUPS];
    int lost, first_tracked;
} result;

static void add_result(result *sum, const result *r)
{
    sum->all += r->all;
    sum->exact += r->exact;
    for (int g = 0; g < N_GROUPS; g++)
        sum->group[g] += r->group[g];
    sum->lost += r->lost;
}

static void print_groups(const result *r, double scale)
{
    for (int g = 0; g < N_GROUPS; g++)
        printf(" %s %.2f", g_group_name[g], r->group[g] * scale);
    printf("\n");
}

/* Mean distance of the automatic labels from the hand labels per group. */
static int score_labels(const char *dir, const int *frames, int n_frames, result *res)
{
    double sum[N_GROUPS] = {0}, all = 0, ex = 0;
    long cnt[N_GROUPS] = {0}, n_all = 0, n_ex = 0;
    for (int i = 0; i < n_frames; i++) {
        char path[2048], err[512];
        float *xy = NULL, *gt = truth_of(frames[i]);
        int n = 0;
        snprintf(path, sizeof path, "%s/franck_%05d.pts", dir, frames[i]);
        if (!gt || fmio_pts_read(path, NL, &xy, &n, err, sizeof err) != FM_OK) {
            fprintf(stderr, "bench_autolabel_talking: %s has no automatic labels\n", path);
            free(gt);
            continue;
        }
        for (int c = 0; c < g_n_common; c++) {
            double ax, ay, tx, ty;
            common_point(xy, 1, c, &ax, &ay);
            common_point(gt, 0, c, &tx, &ty);
            double d = hypot(ax - tx, ay - ty);
            sum[g_grp[c]] += d;
            cnt[g_grp[c]]++;
            all += d;
            n_all++;
            ex += g_exact[c] ? d : 0;
            n_ex += g_exact[c];
        }
        free(xy);
        free(gt);
    }
    memset(res, 0, sizeof *res);
    res->all = all / (double)(n_all ? n_all : 1);
    res->exact = ex / (double)(n_ex ? n_ex : 1);
    for (int g = 0; g < N_GROUPS; g++)
        res->group[g] = sum[g] / (double)(cnt[g] ? cnt[g] : 1);
    printf("automatic labels of %d setup frames against the hand labels (mean px): all %d shared "
           "%.2f, %d exact %.2f;",
           n_frames, g_n_common, res->all, g_n_exact, res->exact);
    print_groups(res, 1);
    return n_all ? 0 : -1;
}

/* A tracked CSV (frames first..first + n_test - 1 in order) scored on the
 * shared points. */
static int score_track(const char *label, const char *csv, int ibug, int first, int n_test,
                       result *res)
{
    fmio_csv_table t;
    char err[512];
    if (fmio_csv_read(csv, &t, err, sizeof err) != FM_OK) {
        fprintf(stderr, "bench_autolabel_talking: %s\n", err);
        return -1;
    }
    int cx = fmio_csv_col(&t, "x0"), cs = fmio_csv_col(&t, "status");
    if (cx < 0 || cs < 0 || t.n_rows != n_test) {
        fprintf(stderr, "bench_autolabel_talking: %s: %ld rows (want %d) with landmarks\n", csv,
                t.n_rows, n_test);
        fmio_csv_table_free(&t);
        return -1;
    }
    double rmse = 0, gsum[N_GROUPS] = {0}, under3 = 0, ex_rmse = 0;
    long gcnt[N_GROUPS] = {0};
    int lost = 0, first_tracked = -1;
    for (long r = 0; r < t.n_rows; r++) {
        float xy[2 * NL], *gt = truth_of(first + (int)r);
        if (!gt) {
            fmio_csv_table_free(&t);
            return -1;
        }
        for (int k = 0; k < 2 * NL; k++)
            xy[k] = (float)fmio_csv_get(&t, r, cx + k);
        int tracked = fmio_csv_get(&t, r, cs) == 1;
        lost += !tracked;
        if (tracked && first_tracked < 0)
            first_tracked = (int)r;
        double se = 0, se_ex = 0;
        for (int c = 0; c < g_n_common; c++) {
            double ax, ay, tx, ty;
            common_point(xy, ibug, c, &ax, &ay);
            common_point(gt, 0, c, &tx, &ty);
            double d2 = (ax - tx) * (ax - tx) + (ay - ty) * (ay - ty);
            if (!(d2 == d2))
                d2 = 1e4; /* a frame with no landmarks yet: 100 px */
            se += d2;
            se_ex += g_exact[c] ? d2 : 0;
            gsum[g_grp[c]] += sqrt(d2);
            gcnt[g_grp[c]]++;
        }
        double e = sqrt(se / g_n_common);
        rmse += e;
        ex_rmse += sqrt(se_ex / (g_n_exact ? g_n_exact : 1));
        under3 += e < 3;
        free(gt);
    }
    fmio_csv_table_free(&t);
    memset(res, 0, sizeof *res);
    res->all = rmse / n_test;
    res->exact = ex_rmse / n_test;
    for (int g = 0; g < N_GROUPS; g++)
        res->group[g] = gsum[g] / (double)(gcnt[g] ? gcnt[g] : 1);
    res->lost = lost;
    res->first_tracked = first + first_tracked;
    printf("%-30s RMSE %.2f px (exact points %.2f), <3px %.1f%%, lost %d, first tracked %d;",
           label, res->all, res->exact, 100.0 * under3 / n_test, lost, res->first_tracked);
    print_groups(res, 1);
    return 0;
}

static int exists(const char *path)
{
    struct stat sb;
    return stat(path, &sb) == 0;
}

static const char *g_face_i, *g_face_t, *g_topts, *g_lopts;
static int g_reuse;

/* A folder of links to frames first..first + n - 1 (fmtrack's source). */
static int make_test_dir(const char *dir, int first, int n)
{
    char cmd[4096];
    snprintf(cmd, sizeof cmd, "rm -rf '%s' && mkdir -p '%s'", dir, dir);
    if (sh(cmd))
        return -1;
    for (int i = first; i < first + n; i++) {
        char src[2048], dst[2048];
        snprintf(src, sizeof src, "%s/images/franck_%05d.jpg", g_tfdir, i);
        snprintf(dst, sizeof dst, "%s/franck_%05d.jpg", dir, i);
        if (symlink(src, dst))
            return -1;
    }
    return 0;
}

static int train(const char *setup, const char *model, const char *extra)
{
    char cmd[8192];
    if (g_reuse && exists(model))
        return 0;
    snprintf(cmd, sizeof cmd, "%s/bin/fmtrain -q %s %s '%s' '%s' > '%s.log' 2>&1", g_build,
             g_topts, extra, setup, model, model);
    if (sh(cmd)) {
        fprintf(stderr, "bench_autolabel_talking: fmtrain failed, see %s.log\n", model);
        return -1;
    }
    return 0;
}

/* One split: the setup frames (n_setup), labelled automatically and by
 * hand, two models (hand_model: an existing one to reuse, or NULL to train
 * it here), the frames first..first + n_test - 1 tracked by each. Results:
 * lab (the labels), run[0] auto labels + automatic start, run[1] hand labels
 * from the first frame's truth, run[2] hand labels + automatic start. */
static int split(const char *tag, const int *frames, int n_setup, int first, int n_test,
                 const char *hand_model, const char *seed_opt, result *lab, result run[3])
{
    char dir[1400], auto_dir[1500], hand_dir[1500], test_dir[1500], cmd[8192];
    char model_a[1600], model_h[1600];
    snprintf(dir, sizeof dir, "%s/%s", g_root, tag);
    snprintf(cmd, sizeof cmd, "mkdir -p '%s'", dir);
    if (sh(cmd))
        return -1;
    snprintf(auto_dir, sizeof auto_dir, "%s/setup_auto", dir);
    snprintf(hand_dir, sizeof hand_dir, "%s/setup_hand", dir);
    snprintf(test_dir, sizeof test_dir, "%s/test", dir);
    snprintf(model_a, sizeof model_a, "%s/auto.bin", dir);
    snprintf(model_h, sizeof model_h, "%s", hand_model ? hand_model : "");
    if (!hand_model)
        snprintf(model_h, sizeof model_h, "%s/hand.bin", dir);
    /* The automatic labels are always redone (seconds); the models only
     * without AL_REUSE=1. */
    if (make_setup(auto_dir, g_face_i, frames, n_setup, 0) ||
        make_setup(hand_dir, g_face_t, frames, n_setup, 1))
        return -1;
    snprintf(cmd, sizeof cmd, "%s/bin/fmsetup label %s '%s' > '%s/label.txt'", g_build,
             g_lopts, auto_dir, dir);
    int rc = sh(cmd);
    if (rc != 0 && !(WIFEXITED(rc) && WEXITSTATUS(rc) == 3)) {
        fprintf(stderr, "bench_autolabel_talking: fmsetup failed (a build without dlib?)\n");
        return -1;
    }
    snprintf(cmd, sizeof cmd, "tail -n 2 '%s/label.txt'", dir);
    fflush(stdout);
    if (system(cmd) != 0 || score_labels(auto_dir, frames, n_setup, lab))
        return -1;
    if (train(auto_dir, model_a, seed_opt) || (!hand_model && train(hand_dir, model_h, seed_opt)) ||
        make_test_dir(test_dir, first, n_test))
        return -1;
    static const struct {
        const char *label, *tag;
        int hand, init_pts;
    } runs[3] = {
        {"auto labels, automatic start", "auto", 0, 0},
        {"hand labels, start from truth", "hand_pts", 1, 1},
        {"hand labels, automatic start", "hand_auto", 1, 0},
    };
    for (int r = 0; r < 3; r++) {
        char csv[1600], init[1600] = "";
        snprintf(csv, sizeof csv, "%s/%s.csv", dir, runs[r].tag);
        if (runs[r].init_pts)
            snprintf(init, sizeof init, "--init-pts '%s/points/franck_%05d.pts'", g_tfdir, first);
        snprintf(cmd, sizeof cmd,
                 "%s/bin/fmtrack --model '%s' %s --landmarks --csv '%s' '%s' 2> '%s/%s.log'",
                 g_build, runs[r].hand ? model_h : model_a, init, csv, test_dir, dir, runs[r].tag);
        if (sh(cmd) || score_track(runs[r].label, csv, !runs[r].hand, first, n_test, &run[r]))
            return -1;
    }
    return 0;
}

int main(void)
{
    const char *data = getenv("FM_DATA") ? getenv("FM_DATA") : "../shared/data";
    const char *tmp = getenv("FM_TMP") ? getenv("FM_TMP") : "/tmp";
    const char *folds = getenv("AL_FOLDS");
    const char *ship = getenv("AL_HAND_MODELS");
    g_topts = getenv("AL_TRAIN_OPTS") ? getenv("AL_TRAIN_OPTS") : "";
    g_lopts = getenv("AL_LABEL_OPTS") ? getenv("AL_LABEL_OPTS") : "";
    g_reuse = getenv("AL_REUSE") && atoi(getenv("AL_REUSE"));
    g_build = getenv("FM_BUILD") ? getenv("FM_BUILD") : "build";
    snprintf(g_tfdir, sizeof g_tfdir, "%s/talking-face", data);
    char path[2048], cmd[8192];
    snprintf(path, sizeof path, "%s/tf68_to_ibug68_common_subset.txt", g_tfdir);
    if (!exists(path)) {
        printf("bench_autolabel_talking: skipped (no %s; set FM_DATA)\n", path);
        return 0;
    }
    if (read_common(path))
        return 1;
    fmio_print_machine(stdout);
    snprintf(g_root, sizeof g_root, "%s/autolabel_talking", tmp);
    char face_i[1200], face_t[1200];
    snprintf(face_i, sizeof face_i, "%s/ict_ibug.fmf", g_root);
    snprintf(face_t, sizeof face_t, "%s/ict_tf.fmf", g_root);
    g_face_i = face_i;
    g_face_t = face_t;
    snprintf(cmd, sizeof cmd,
             "mkdir -p '%s' && %s/bin/fmface import ict '%s/ict-facekit-lite' '%s' >/dev/null && "
             "%s/bin/fmface import ict '%s/ict-facekit-lite' --landmarks "
             "'%s/tf68_to_ict_barycentric.txt' --silhouette 0-14 '%s' >/dev/null",
             g_root, g_build, data, face_i, g_build, data, g_tfdir, face_t);
    if (sh(cmd))
        return 1;
    result lab, run[3];
    if (!folds) {
        /* The single split: setup 5*i (0..295), frames 300..499. */
        int frames[N_SETUP];
        for (int i = 0; i < N_SETUP; i++)
            frames[i] = 5 * i;
        printf("== setup frames 0..295 (every 5th), tracking %d..%d\n", TEST_FIRST, TEST_LAST);
        return split("split300", frames, N_SETUP, TEST_FIRST, N_TEST, NULL, "", &lab, run) ? 1 : 0;
    }
    /* The folds of bench_cv_talking (one seed, 1); hand models reused from
     * AL_HAND_MODELS/foldF/model_s1.bin when there (bench_cv_talking's
     * own, e.g. /tmp/cv_talking/ship), else trained here. */
    result lab_sum, run_sum[3];
    memset(&lab_sum, 0, sizeof lab_sum);
    memset(run_sum, 0, sizeof run_sum);
    int n_folds = 0;
    for (const char *p = folds; *p;) {
        char *end;
        long f = strtol(p, &end, 10);
        if (end == p || f < 0 || f >= BENCH_CV_FRAMES / BENCH_CV_FOLD_LEN) {
            fprintf(stderr, "bench_autolabel_talking: AL_FOLDS=%s: folds are 0-4\n", folds);
            return 1;
        }
        p = *end == ',' ? end + 1 : end;
        int frames[BENCH_CV_SETUP];
        int n = bench_cv_fold_setup((int)f, frames);
        char tag[64], hand[2048];
        snprintf(tag, sizeof tag, "fold%ld", f);
        snprintf(hand, sizeof hand, "%s/fold%ld/model_s1.bin", ship ? ship : "", f);
        printf("== fold %ld: frames %ld..%ld\n", f, f * BENCH_CV_FOLD_LEN,
               f * BENCH_CV_FOLD_LEN + BENCH_CV_FOLD_LEN - 1);
        if (split(tag, frames, n, (int)f * BENCH_CV_FOLD_LEN, BENCH_CV_FOLD_LEN,
                  ship && exists(hand) ? hand : NULL, "--seed 1", &lab, run))
            return 1;
        add_result(&lab_sum, &lab);
        for (int r = 0; r < 3; r++)
            add_result(&run_sum[r], &run[r]);
        n_folds++;
    }
    static const char *const names[3] = {"auto labels, automatic start",
                                         "hand labels, start from truth",
                                         "hand labels, automatic start"};
    printf("== MEAN over %d folds\nlabels: all %.2f, exact %.2f;", n_folds, lab_sum.all / n_folds,
           lab_sum.exact / n_folds);
    print_groups(&lab_sum, 1.0 / n_folds);
    for (int r = 0; r < 3; r++) {
        printf("%-30s RMSE %.2f px (exact points %.2f), lost %d;", names[r],
               run_sum[r].all / n_folds, run_sum[r].exact / n_folds, run_sum[r].lost);
        print_groups(&run_sum[r], 1.0 / n_folds);
    }
    return 0;
}
