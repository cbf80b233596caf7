/*
 * bench_fit_talking - the setup fit (Eq. 1-4) on real data: 60 frames of the
 * FGNet Talking Face video (franck_00000, _00005, .., _00295) as a setup with
 * unknown expressions ('-'), against the ICT FaceKit model imported with the
 * Talking Face landmark map (as `fmface import ict DIR OUT --landmarks
 * tf68_to_ict_barycentric.txt --silhouette 0-14` does). Reports the focal,
 * the mean and per-point residual in pixels and the time, with sliding and
 * with fixed silhouette points, and the residual at a few fixed focals (the
 * data README warns the focal is barely determined by this sequence).
 *
 * Data: $FM_DATA (default ../shared/data, relative to the repository root).
 * Prints "skipped: ..." and succeeds when it is absent.
 * FIT_PICTURE=PATH also draws the fitted landmarks over frame 0 (PNG), as
 * docs/img/fit_talking.png was made. For experiments: FIT_ITERS (alternation
 * rounds), FIT_SIL_RADIUS (cm), FIT_VERBOSE (fit progress on stderr).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#include "face/face_import.h"
#include "io/image.h"
#include "io/machine.h"
#include "io/pts.h"
#include "runtime/geometry.h"
#include "trainer/fit.h"

#define N_FRAMES 60

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

/* CPU time of the process (all threads): the wall time on a shared, loaded
 * machine says little. */
static double cpu_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

static int exists(const char *p)
{
    struct stat st;
    return stat(p, &st) == 0;
}

/* Mean residual over the landmark range [k0, k1]. */
static double range_res(const fmt_fit_result *r, int k0, int k1)
{
    double s = 0;
    for (int k = k0; k <= k1; k++)
        s += r->point_mean[k];
    return s / (k1 - k0 + 1);
}

static void put(fmio_image *im, int x, int y, const unsigned char rgb[3])
{
    if (x < 0 || y < 0 || x >= im->width || y >= im->height)
        return;
    memcpy(im->data + ((size_t)y * im->width + x) * 3, rgb, 3);
}

static void line(fmio_image *im, double x0, double y0, double x1, double y1,
                 const unsigned char rgb[3])
{
    int n = (int)(fmax(fabs(x1 - x0), fabs(y1 - y0)) + 1);
    for (int i = 0; i <= n; i++) {
        double t = (double)i / n;
        put(im, (int)lround(x0 + t * (x1 - x0)), (int)lround(y0 + t * (y1 - y0)), rgb);
    }
}

/* Fitted (red dots) and labelled (green crosses) landmarks over a crop of
 * frame 0, the crop's gray levels quantized so the PNG stays small. */
static void draw_picture(const char *path, const char *jpg, const fmf_face *face,
                         const fmt_fit_result *r, const float *lm, int width, int height)
{
    char err[512];
    fmio_image src;
    if (fmio_image_load(jpg, FMIO_GRAY, &src, err, sizeof err) != FM_OK) {
        fprintf(stderr, "picture: %s\n", err);
        return;
    }
    const int x0 = 200, y0 = 170, cw = 360, ch = 400;
    fmio_image im;
    if (fmio_image_alloc(&im, cw, ch, 3, err, sizeof err) != FM_OK) {
        fmio_image_free(&src);
        return;
    }
    for (int y = 0; y < ch; y++)
        for (int x = 0; x < cw; x++) {
            int sx = x + x0, sy = y + y0;
            unsigned char g = 0;
            if (sx < src.width && sy < src.height)
                g = src.data[(size_t)sy * src.width + sx];
            g = (unsigned char)((g / 12) * 12 * 3 / 4 + 30);
            unsigned char c[3] = {g, g, g};
            put(&im, x, y, c);
        }
    /* Project the fitted landmarks of shot 0 with its own surface points. */
    const int ne = r->n_expr, L = r->n_landmarks;
    const float *x = r->x;
    float *mesh = malloc((size_t)face->n_verts * 3 * sizeof *mesh);
    fmf_face_eval(face, r->w_id, x, mesh);
    fm__camera cam;
    fm__camera_init(&cam, r->focal, width, height);
    fm__rigid rg;
    memcpy(rg.rot, x + ne, sizeof rg.rot);
    memcpy(rg.trans, x + ne + 4, sizeof rg.trans);
    const unsigned char red[3] = {255, 40, 40}, green[3] = {40, 255, 40}, yel[3] = {255, 220, 0};
    for (int k = 0; k < L; k++) {
        const fmf_landmark *sl = &r->shot_lm[k];
        float p[3] = {0, 0, 0}, c[3], uv[2];
        for (int t = 0; t < 3; t++)
            for (int d = 0; d < 3; d++)
                p[d] += sl->w[t] * mesh[(size_t)sl->v[t] * 3 + d];
        fm__rigid_apply(&rg, p, c);
        if (!fm__project(&cam, c, uv))
            continue;
        double ox = lm[2 * k] - x0, oy = lm[2 * k + 1] - y0;
        double fx = uv[0] - x0, fy = uv[1] - y0;
        line(&im, ox, oy, fx, fy, yel);
        line(&im, ox - 3, oy, ox + 3, oy, green);
        line(&im, ox, oy - 3, ox, oy + 3, green);
        for (int dy = -1; dy <= 1; dy++)
            for (int dx = -1; dx <= 1; dx++)
                put(&im, (int)lround(fx) + dx, (int)lround(fy) + dy, red);
    }
    free(mesh);
    if (fmio_image_save_png(path, &im, err, sizeof err) != FM_OK)
        fprintf(stderr, "picture: %s\n", err);
    else
        printf("picture: %s (frame 0 crop x %d..%d, y %d..%d; green = labels, red = fit)\n", path,
               x0, x0 + cw - 1, y0, y0 + ch - 1);
    fmio_image_free(&im);
    fmio_image_free(&src);
}

static int run_fit(const fmf_face *face, const fmt_fit_shot *shots, int w, int h, float focal,
                   int fit_focal, int sil, fmt_fit_result *r, double *secs, double *cpu)
{
    fmt_fit_params p;
    fmt_fit_params_default(&p);
    p.silhouette = sil;
    p.fit_focal = fit_focal;
    if (getenv("FIT_ITERS"))
        p.max_iter = atoi(getenv("FIT_ITERS"));
    p.verbose = getenv("FIT_VERBOSE") != NULL;
    if (getenv("FIT_SIL_RADIUS"))
        p.sil_radius = (float)atof(getenv("FIT_SIL_RADIUS"));
    char err[512];
    double t0 = now_s(), c0 = cpu_s();
    fm_status st = fmt_fit(face, N_FRAMES, shots, w, h, focal, &p, r, err, sizeof err);
    *secs = now_s() - t0;
    *cpu = cpu_s() - c0;
    if (st != FM_OK) {
        fprintf(stderr, "bench_fit_talking: %s\n", err);
        return 0;
    }
    return 1;
}

int main(void)
{
    const char *data = getenv("FM_DATA") ? getenv("FM_DATA") : "../shared/data";
    char tf[1024], ict[1024], map[1200], path[1400];
    snprintf(tf, sizeof tf, "%s/talking-face", data);
    snprintf(ict, sizeof ict, "%s/ict-facekit-lite", data);
    snprintf(map, sizeof map, "%s/tf68_to_ict_barycentric.txt", tf);
    if (!exists(tf) || !exists(map)) {
        printf("skipped: %s not found\n", tf);
        return 0;
    }
    if (!exists(ict)) {
        printf("skipped: %s not found\n", ict);
        return 0;
    }
    fmio_print_machine(stdout);
    char err[512];
    fmf_face face;
    fmf_face_init(&face);
    fmf_import_opts io;
    memset(&io, 0, sizeof io);
    io.landmarks = map;
    io.silhouette = "0-14";
    double t0 = now_s();
    if (fmf_import_ict(ict, &io, &face, err, sizeof err) != FM_OK) {
        fprintf(stderr, "bench_fit_talking: %s\n", err);
        return 1;
    }
    printf("model: ICT FaceKit lite, %d vertices, %d identity modes, %d expressions, %d "
           "landmarks (import %.2f s)\n",
           (int)face.n_verts, (int)face.n_id, (int)face.n_expr, (int)face.n_landmarks,
           now_s() - t0);
    float *lm = malloc((size_t)N_FRAMES * face.n_landmarks * 2 * sizeof *lm);
    fmt_fit_shot shots[N_FRAMES];
    for (int i = 0; i < N_FRAMES; i++) {
        float *xy = NULL;
        int n = 0;
        snprintf(path, sizeof path, "%s/points/franck_%05d.pts", tf, 5 * i);
        if (fmio_pts_read(path, face.n_landmarks, &xy, &n, err, sizeof err) != FM_OK) {
            fprintf(stderr, "bench_fit_talking: %s\n", err);
            return 1;
        }
        memcpy(lm + (size_t)i * face.n_landmarks * 2, xy, (size_t)n * 2 * sizeof *xy);
        free(xy);
        shots[i].landmarks = lm + (size_t)i * face.n_landmarks * 2;
        shots[i].prior_known = 0; /* '-' */
        shots[i].expr_prior = NULL;
    }
    char jpg[1400];
    snprintf(jpg, sizeof jpg, "%s/images/franck_00000.jpg", tf);
    int w = 720, h = 576;
    fmio_image im0;
    if (fmio_image_load(jpg, FMIO_GRAY, &im0, err, sizeof err) == FM_OK) {
        w = im0.width;
        h = im0.height;
        fmio_image_free(&im0);
    }
    printf("setup: %d frames franck_00000..franck_%05d (every 5th), %dx%d, expression '-'\n",
           N_FRAMES, 5 * (N_FRAMES - 1), w, h);

    fmt_fit_result rs, rf;
    fmt_fit_result_init(&rs);
    fmt_fit_result_init(&rf);
    double ts, tfix, cs, cfix;
    if (!run_fit(&face, shots, w, h, 0, 1, 1, &rs, &ts, &cs) ||
        !run_fit(&face, shots, w, h, 0, 1, 0, &rf, &tfix, &cfix))
        return 1;
    const fmt_fit_result *both[2] = {&rs, &rf};
    const char *label[2] = {"sliding silhouette", "fixed silhouette"};
    double secs[2] = {ts, tfix}, cpus[2] = {cs, cfix};
    for (int v = 0; v < 2; v++) {
        const fmt_fit_result *r = both[v];
        printf("fit (%s): focal %.1f px, mean residual %.3f px (jaw 0-14 %.3f, others 15-67 %.3f), "
               "energy %.0f, %d iterations, %.2f s wall (%.2f s CPU) for %d images\n",
               label[v], (double)r->focal, (double)r->mean_res, range_res(r, 0, 14),
               range_res(r, 15, 67), r->energy, r->iterations, secs[v], cpus[v], N_FRAMES);
    }
    printf("per-point mean residual (px), sliding silhouette:\n");
    for (int k = 0; k < rs.n_landmarks; k++)
        printf("%s%2d:%5.2f%s", k % 10 ? " " : "  ", k, (double)rs.point_mean[k],
               k % 10 == 9 || k + 1 == rs.n_landmarks ? "\n" : "");
    float worst = 0;
    int wi = 0;
    for (int i = 0; i < N_FRAMES; i++)
        if (rs.shot_res[i] > worst) {
            worst = rs.shot_res[i];
            wi = i;
        }
    printf("worst frame: franck_%05d, %.3f px\n", 5 * wi, (double)worst);
    /* How flat the energy is in the focal. */
    static const float fixed_focals[] = {650, 1000, 2000, 3300};
    printf("residual at a fixed focal (sliding silhouette):");
    for (int i = 0; i < 4; i++) {
        fmt_fit_result r;
        fmt_fit_result_init(&r);
        double t, ct;
        if (run_fit(&face, shots, w, h, fixed_focals[i], 0, 1, &r, &t, &ct))
            printf(" f=%.0f: %.3f px (energy %.0f);", (double)fixed_focals[i], (double)r.mean_res,
                   r.energy);
        fmt_fit_result_free(&r);
    }
    printf("\n");
    const char *pic = getenv("FIT_PICTURE");
    if (pic && *pic)
        draw_picture(pic, jpg, &face, &rs, lm, w, h);
    fmt_fit_result_free(&rs);
    fmt_fit_result_free(&rf);
    free(lm);
    fmf_face_free(&face);
    return 0;
}
