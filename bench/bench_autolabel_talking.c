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
 * Environment: FM_DATA (default ../shared/data; absent: "skipped"),
 * FM_BUILD (default build: bin/fmface, fmsetup, fmtrain, fmtrack), FM_TMP
 * (default /tmp; work in $FM_TMP/autolabel_talking), AL_TRAIN_OPTS (extra
 * fmtrain options), AL_REUSE=1 (keep the models already trained there).
 * Needs a build with dlib (the fmsetup step fails otherwise).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "machine.h"
#include "motion_csv.h"
#include "pts.h"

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

/* A setup directory of the frames 5*i: image links, manifest, setup.ini
 * naming face; with_pts: the hand labels too. */
static int make_setup(const char *dir, const char *face, int with_pts)
{
    char cmd[4096], path[2048];
    snprintf(cmd, sizeof cmd, "rm -rf '%s' && mkdir -p '%s'", dir, dir);
    if (sh(cmd) != 0)
        return -1;
    snprintf(path, sizeof path, "%s/setup.ini", dir);
    FILE *f = fopen(path, "w");
    if (!f)
        return -1;
    fprintf(f, "model = %s\n", face);
    fclose(f);
    snprintf(path, sizeof path, "%s/manifest.tsv", dir);
    if (!(f = fopen(path, "w")))
        return -1;
    fprintf(f, "image\texpression\tlighting\n");
    int rc = 0;
    for (int i = 0; i < N_SETUP && rc == 0; i++) {
        char src[2048], dst[2048];
        snprintf(src, sizeof src, "%s/images/franck_%05d.jpg", g_tfdir, 5 * i);
        snprintf(dst, sizeof dst, "%s/franck_%05d.jpg", dir, 5 * i);
        rc = symlink(src, dst);
        if (rc == 0 && with_pts) {
            snprintf(src, sizeof src, "%s/points/franck_%05d.pts", g_tfdir, 5 * i);
            snprintf(cmd, sizeof cmd, "cp '%s' '%s'", src, dir);
            rc = system(cmd);
        }
        fprintf(f, "franck_%05d.jpg\t-\ttf\n", 5 * i);
    }
    fclose(f);
    return rc;
}

/* Mean distance of the automatic labels from the hand labels per group. */
static int score_labels(const char *dir)
{
    double sum[N_GROUPS] = {0}, all = 0, ex = 0;
    long cnt[N_GROUPS] = {0}, n_all = 0, n_ex = 0;
    for (int i = 0; i < N_SETUP; i++) {
        char path[1400], err[512];
        float *xy = NULL, *gt = truth_of(5 * i);
        int n = 0;
        snprintf(path, sizeof path, "%s/franck_%05d.pts", dir, 5 * i);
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
    printf("automatic labels of the %d setup frames against the hand labels (mean px, %d shared "
           "points):\n  all %.2f",
           N_SETUP, g_n_common, all / (double)(n_all ? n_all : 1));
    for (int g = 0; g < N_GROUPS; g++)
        printf("  %s %.2f", g_group_name[g], sum[g] / (double)(cnt[g] ? cnt[g] : 1));
    printf("  exact %.2f (the %d points defined alike)\n", ex / (double)(n_ex ? n_ex : 1),
           g_n_exact);
    return n_all ? 0 : -1;
}

/* A tracked CSV (frames TEST_FIRST.. in order) scored on the shared points. */
static int score_track(const char *label, const char *csv, int ibug)
{
    fmio_csv_table t;
    char err[512];
    if (fmio_csv_read(csv, &t, err, sizeof err) != FM_OK) {
        fprintf(stderr, "bench_autolabel_talking: %s\n", err);
        return -1;
    }
    int cx = fmio_csv_col(&t, "x0"), cs = fmio_csv_col(&t, "status");
    if (cx < 0 || cs < 0 || t.n_rows != N_TEST) {
        fprintf(stderr, "bench_autolabel_talking: %s: %ld rows (want %d) with landmarks\n", csv,
                t.n_rows, N_TEST);
        fmio_csv_table_free(&t);
        return -1;
    }
    double rmse = 0, gsum[N_GROUPS] = {0}, under3 = 0, ex_rmse = 0;
    long gcnt[N_GROUPS] = {0};
    int lost = 0, first_tracked = -1;
    for (long r = 0; r < t.n_rows; r++) {
        float xy[2 * NL], *gt = truth_of(TEST_FIRST + (int)r);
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
    printf("%-30s RMSE %.2f px (exact points %.2f), <3px %.1f%%, lost %d, first tracked %d;",
           label, rmse / N_TEST, ex_rmse / N_TEST, 100.0 * under3 / N_TEST, lost,
           TEST_FIRST + first_tracked);
    for (int g = 0; g < N_GROUPS; g++)
        printf(" %s %.2f", g_group_name[g], gsum[g] / (double)(gcnt[g] ? gcnt[g] : 1));
    printf("\n");
    return 0;
}

static int exists(const char *path)
{
    struct stat sb;
    return stat(path, &sb) == 0;
}

int main(void)
{
    const char *data = getenv("FM_DATA") ? getenv("FM_DATA") : "../shared/data";
    const char *tmp = getenv("FM_TMP") ? getenv("FM_TMP") : "/tmp";
    const char *topts = getenv("AL_TRAIN_OPTS") ? getenv("AL_TRAIN_OPTS") : "";
    int reuse = getenv("AL_REUSE") && atoi(getenv("AL_REUSE"));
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
    snprintf(cmd, sizeof cmd, "mkdir -p '%s'", g_root);
    if (sh(cmd))
        return 1;
    char face_i[1200], face_t[1200], auto_dir[1200], hand_dir[1200], test_dir[1200];
    snprintf(face_i, sizeof face_i, "%s/ict_ibug.fmf", g_root);
    snprintf(face_t, sizeof face_t, "%s/ict_tf.fmf", g_root);
    snprintf(auto_dir, sizeof auto_dir, "%s/setup_auto", g_root);
    snprintf(hand_dir, sizeof hand_dir, "%s/setup_hand", g_root);
    snprintf(test_dir, sizeof test_dir, "%s/test", g_root);
    snprintf(cmd, sizeof cmd,
             "%s/bin/fmface import ict '%s/ict-facekit-lite' '%s' >/dev/null && "
             "%s/bin/fmface import ict '%s/ict-facekit-lite' --landmarks "
             "'%s/tf68_to_ict_barycentric.txt' --silhouette 0-14 '%s' >/dev/null",
             g_build, data, face_i, g_build, data, g_tfdir, face_t);
    if (sh(cmd))
        return 1;
    char model_a[1300], model_h[1300];
    snprintf(model_a, sizeof model_a, "%s/auto.bin", g_root);
    snprintf(model_h, sizeof model_h, "%s/hand.bin", g_root);
    /* The automatic labels (always redone: seconds), and the models. */
    if (make_setup(auto_dir, face_i, 0) || make_setup(hand_dir, face_t, 1))
        return 1;
    snprintf(cmd, sizeof cmd, "%s/bin/fmsetup label '%s' > '%s/label.txt'", g_build, auto_dir,
             g_root);
    int rc = sh(cmd);
    if (rc != 0 && !(WIFEXITED(rc) && WEXITSTATUS(rc) == 3)) {
        fprintf(stderr, "bench_autolabel_talking: fmsetup failed (a build without dlib?)\n");
        return 1;
    }
    snprintf(cmd, sizeof cmd, "tail -n 3 '%s/label.txt'", g_root);
    fflush(stdout);
    system(cmd);
    if (score_labels(auto_dir))
        return 1;
    const char *models[2] = {model_a, model_h}, *setups[2] = {auto_dir, hand_dir};
    for (int m = 0; m < 2; m++) {
        if (reuse && exists(models[m]))
            continue;
        snprintf(cmd, sizeof cmd, "%s/bin/fmtrain -q %s '%s' '%s' > '%s.log' 2>&1", g_build, topts,
                 setups[m], models[m], models[m]);
        if (sh(cmd)) {
            fprintf(stderr, "bench_autolabel_talking: fmtrain failed, see %s.log\n", models[m]);
            return 1;
        }
    }
    snprintf(cmd, sizeof cmd, "rm -rf '%s' && mkdir -p '%s'", test_dir, test_dir);
    if (sh(cmd))
        return 1;
    for (int i = TEST_FIRST; i <= TEST_LAST; i++) {
        char src[2048], dst[2048];
        snprintf(src, sizeof src, "%s/images/franck_%05d.jpg", g_tfdir, i);
        snprintf(dst, sizeof dst, "%s/franck_%05d.jpg", test_dir, i);
        if (symlink(src, dst))
            return 1;
    }
    static const struct {
        const char *label, *tag;
        int model, ibug, init_pts;
    } runs[] = {
        {"auto labels, automatic start", "auto", 0, 1, 0},
        {"hand labels, start from truth", "hand_pts", 1, 0, 1},
        {"hand labels, automatic start", "hand_auto", 1, 0, 0},
    };
    for (size_t r = 0; r < sizeof runs / sizeof runs[0]; r++) {
        char csv[1400], init[1600] = "";
        snprintf(csv, sizeof csv, "%s/%s.csv", g_root, runs[r].tag);
        if (runs[r].init_pts)
            snprintf(init, sizeof init, "--init-pts '%s/points/franck_%05d.pts'", g_tfdir,
                     TEST_FIRST);
        snprintf(cmd, sizeof cmd,
                 "%s/bin/fmtrack --model '%s' %s --landmarks --csv '%s' '%s' 2> '%s/%s.log'",
                 g_build, models[runs[r].model], init, csv, test_dir, g_root, runs[r].tag);
        if (sh(cmd) || score_track(runs[r].label, csv, runs[r].ibug))
            return 1;
    }
    return 0;
}
