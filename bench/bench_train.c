/* bench_train: the regressor trainer at the paper's parameters (T=7, P=300,
 * K=200, F=5, beta=150, augmentation 27/32/10), 2 threads:
 *  1. in process, on 60 synthetic 640x480 "blob face" setup images (68
 *     landmarks, 46 expressions, 3 lightings);
 *  2. when the tools are built ($FM_BUILD/bin): the whole tool chain on
 *     fmsynth renders of the procedural head: fmsynth setup (60 shots,
 *     640x480) -> fmtrain -> fmsynth video (held out) -> fmtrack -> fmeval.
 * Targets: < 60 s wall, < 2 GB peak memory, model < 3 MB.
 * Usage: bench_train [threads] [n_shots] */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include "face/procedural.h"
#include "fm.h"
#include "io/machine.h"
#include "runtime/geometry.h"
#include "trainer/model.h"
#include "trainer/train.h"

#define W 640
#define H 480
#define NL 68
#define NE 46
#define FOCAL 620.0f

static uint32_t rng_state = 99;

static float frand(float lo, float hi)
{
    rng_state = rng_state * 1664525u + 1013904223u;
    return lo + (hi - lo) * (float)((rng_state >> 8) & 0xffff) / 65535.0f;
}

static double cpu_seconds(void)
{
    struct rusage ru;
    if (getrusage(RUSAGE_SELF, &ru) != 0)
        return 0;
    return (double)ru.ru_utime.tv_sec + 1e-6 * (double)ru.ru_utime.tv_usec +
           (double)ru.ru_stime.tv_sec + 1e-6 * (double)ru.ru_stime.tv_usec;
}

static void load_average(char *buf, size_t n)
{
    snprintf(buf, n, "?");
    FILE *f = fopen("/proc/loadavg", "r");
    if (f) {
        if (fgets(buf, (int)n, f))
            buf[strcspn(buf, "\n")] = 0;
        fclose(f);
    }
}

static void progress(void *user, int stage, int n_stages, int fern, int n_ferns, double el,
                     double eta)
{
    (void)user;
    if (fern == n_ferns || fern % 50 == 0)
        fprintf(stderr, "  stage %d/%d fern %d/%d  elapsed %.1f s  ETA %.1f s\n", stage + 1,
                n_stages, fern, n_ferns, el, eta);
}

/* Run a shell command, echoing the lines of its stdout that start with one of
 * the prefixes (NULL-terminated). Returns the exit status. */
static int run_show(const char *cmd, const char *const *prefixes)
{
    FILE *p = popen(cmd, "r");
    if (!p)
        return -1;
    char line[1024];
    while (fgets(line, sizeof line, p))
        for (int k = 0; prefixes[k]; k++)
            if (!strncmp(line, prefixes[k], strlen(prefixes[k]))) {
                printf("bench_train:   %s", line);
                break;
            }
    int rc = pclose(p);
    return rc;
}

static void bench_fmsynth(int threads)
{
    const char *b = getenv("FM_BUILD");
    char bin[512], cmd[4096], path[600];
    snprintf(bin, sizeof bin, "%s/bin", b && *b ? b : "build");
    snprintf(path, sizeof path, "%s/fmsynth", bin);
    if (access(path, X_OK) != 0) {
        printf("bench_train: fmsynth part skipped (%s not built)\n", path);
        return;
    }
    char dir[] = "/tmp/bench_train.XXXXXX";
    if (!mkdtemp(dir))
        return;
    fmf_face head;
    fmf_face_init(&head);
    char err[256];
    snprintf(path, sizeof path, "%s/head.fmf", dir);
    if (fmf_face_synth(&head, 1, err, sizeof err) != FM_OK ||
        fmf_face_write(&head, path, err, sizeof err) != FM_OK) {
        printf("bench_train: fmsynth part skipped: %s\n", err);
        fmf_face_free(&head);
        return;
    }
    fmf_face_free(&head);
    printf("bench_train: fmsynth: procedural head, 60 setup shots 640x480 (office), fmtrain "
           "--threads %d (paper parameters), held-out 90-frame talk video (plain background)\n",
           threads);
    static const char *const show[] = {"fit:", "train:", "landmark RMSE", "frames scored",
                                       "normalized RMSE", NULL};
    snprintf(cmd, sizeof cmd,
             "%s/fmsynth setup --model %s --out %s/setup --gray --seed 1 >/dev/null 2>&1 && "
             "%s/fmtrain -q --threads %d %s/setup %s/model.bin",
             bin, path, dir, bin, threads, dir, dir);
    if (run_show(cmd, show) != 0) {
        printf("bench_train: fmsynth setup or fmtrain failed (%s)\n", dir);
        return;
    }
    snprintf(cmd, sizeof cmd,
             "%s/fmsynth video --model %s --out %s/talk.y4m --gt %s/talk.csv --frames 90 --seed 1 "
             "--background plain >/dev/null 2>&1 && "
             "awk -F, 'NR==1{for(i=1;i<=NF;i++)c[$i]=i} NR==2{print \"version: 1\\nn_points: 68\\n{\"; "
             "for(k=0;k<68;k++) print $c[\"x\" k], $c[\"y\" k]; print \"}\"}' %s/talk.csv > %s/init.pts && "
             "%s/fmtrack --quiet --model %s/model.bin --init-pts %s/init.pts --csv %s/track.csv "
             "--landmarks %s/talk.y4m && %s/fmeval compare %s/talk.csv %s/track.csv",
             bin, path, dir, dir, dir, dir, bin, dir, dir, dir, dir, bin, dir, dir);
    if (run_show(cmd, show) != 0)
        printf("bench_train: fmsynth video / fmtrack / fmeval failed (%s)\n", dir);
    snprintf(cmd, sizeof cmd, "rm -rf %s", dir);
    if (system(cmd) != 0)
        printf("bench_train: could not remove %s\n", dir);
}

int main(int argc, char **argv)
{
    const int threads = argc > 1 ? atoi(argv[1]) : 2;
    const int ns = argc > 2 ? atoi(argv[2]) : 60;
    if (threads < 1 || ns < 2) {
        fprintf(stderr, "usage: bench_train [threads >= 1] [n_shots >= 2]\n");
        return 2;
    }
    char cpu_name[256];
    fmio_cpu_model(cpu_name, sizeof cpu_name);
    printf("bench_train: CPU %s, %d thread(s)\n", cpu_name, threads);
    printf("bench_train: %d blob-face setup images %dx%d, %d landmarks, %d expressions, 3 lightings\n",
           ns, W, H, NL, NE);

    fmt__blob_face face;
    if (fmt__blob_face_make(&face, NL, NE, 7) != FM_OK)
        return 1;
    const int dim = fmt_dim(NE);
    uint8_t *pix = malloc((size_t)ns * W * H);
    fm_image *img = malloc((size_t)ns * sizeof *img);
    float *x = calloc((size_t)ns * dim, sizeof *x);
    int *light = malloc((size_t)ns * sizeof *light);
    if (!pix || !img || !x || !light)
        return 1;
    for (int i = 0; i < ns; i++) {
        float *xi = x + (size_t)i * dim;
        /* A setup sequence: each shot shows a few expressions. */
        for (int k = 0; k < 3; k++)
            xi[(i * 7 + k * 13) % NE] = frand(0.3f, 1.0f);
        float axis[3] = {frand(-1, 1), frand(-1, 1), frand(-0.3f, 0.3f)};
        fm__quat_from_axis_angle(axis, frand(0, 25) * 3.14159265f / 180.0f, xi + NE);
        fm__quat_normalize(xi + NE);
        xi[NE + 4] = frand(-3, 3);
        xi[NE + 5] = frand(-3, 3);
        xi[NE + 6] = frand(-65, -55);
        light[i] = i % 3;
        const float gain[3] = {1.0f, 0.6f, 1.3f}, off[3] = {0, 10, -30};
        fmt__blob_render(&face, xi, FOCAL, W, H, gain[i % 3], off[i % 3], pix + (size_t)i * W * H);
        img[i] = (fm_image){pix + (size_t)i * W * H, W, H, W, 1};
    }
    fmt_train_input in = {0};
    in.n_shots = ns;
    in.images = img;
    in.setup_x = x;
    in.lighting = light;
    in.n_expr = NE;
    in.n_landmarks = NL;
    in.b0 = face.b0;
    in.deltas = face.deltas;
    in.focal = FOCAL;
    in.image_w = W;
    in.image_h = H;
    fmt_train_params p;
    fmt_train_params_default(&p);
    p.threads = threads;
    p.progress = progress;
    fmt_model m;
    fmt_model_init(&m);
    fmt_train_summary sum;
    char err[256];
    char load[128];
    load_average(load, sizeof load);
    const double cpu0 = cpu_seconds();
    fm_status st = fmt_train(&in, &p, &m, &sum, err, sizeof err);
    const double cpu = cpu_seconds() - cpu0;
    if (st != FM_OK) {
        fprintf(stderr, "bench_train: %s\n", err);
        return 1;
    }
    printf("bench_train: %d samples, training %.1f s wall (target < 60 s), peak memory %.0f MB "
           "(target < 2048 MB)\n",
           sum.n_samples, sum.seconds, (double)sum.peak_rss_kb / 1024.0);
    printf("bench_train: CPU time %.1f s (user + sys, all threads); load average before: %s\n",
           cpu, load);
    printf("bench_train: training error per stage (mean landmark px):");
    for (int t = 0; t <= sum.n_stages; t++)
        printf(" %.2f", (double)sum.err_px[t]);
    printf("\nbench_train: scaled |dx'| per stage:");
    for (int t = 0; t <= sum.n_stages; t++)
        printf(" %.3f", (double)sum.err_dx[t]);
    printf("\n");
    uint8_t *blob = NULL;
    size_t size = 0;
    if (fmt_model_serialize(&m, &blob, &size) == FM_OK) {
        uint64_t h = 1469598103934665603ULL; /* FNV-1a: equal for any thread count */
        for (size_t k = 0; k < size; k++)
            h = (h ^ blob[k]) * 1099511628211ULL;
        printf("bench_train: model.bin %.2f MB (target < 3 MB), FNV-1a %016llx\n",
               (double)size / (1024.0 * 1024.0), (unsigned long long)h);
    }
    else
        printf("bench_train: model serialization failed\n");
    free(blob);
    fmt_model_free(&m);
    fmt__blob_face_free(&face);
    free(pix);
    free(img);
    free(x);
    free(light);
    bench_fmsynth(threads);
    return 0;
}
